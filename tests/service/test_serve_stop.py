"""Nothing that reached the host before a stop is lost: the rest of a datagram whose frames
were being processed when the stop came, and what the kernel still held for the socket."""

from __future__ import annotations

import asyncio
import contextlib
import io
import socket
from typing import Any

from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec
from mavtrack.service.serve import YIELD_EVERY, TrackerService, _receive, run_service
from mavtrack.service.udp import UdpLink
from tests.service.conftest import measurement_frame, ownship_frame
from tests.service.test_serve_batch import In, Out


def _datagrams(count: int) -> list[bytes]:
    """``count`` datagrams of two frames each: an ownship fix and a measurement."""
    uav = Codec(1, 1)
    return [
        ownship_frame(uav, 1.0 + 0.2 * k) + measurement_frame(uav, 1.0 + 0.2 * k, None)
        for k in range(count)
    ]


def test_a_stop_at_the_yield_inside_a_datagram_processes_the_rest_of_it() -> None:
    """The loop is given back every YIELD_EVERY frames, also in the middle of a datagram: a
    stop that cancels there must still process that datagram's remaining frames, since the
    datagram is no longer in the queue the stop drains."""
    datagrams = _datagrams(YIELD_EVERY)  # frame YIELD_EVERY is the first of datagram 32

    async def main() -> tuple[int, int]:
        service = TrackerService(TrackerConfig(), clock_s=lambda: 0.0)
        handled: list[int] = []
        process = service.process_frame

        def counted(frame: Any, address: Any, link: Any) -> bool:
            handled.append(frame.sequence)
            return process(frame, address, link)

        service.process_frame = counted  # type: ignore[method-assign]
        inbound, out = In([datagrams]), Out()
        task = asyncio.create_task(_receive(service, inbound, out))  # type: ignore[arg-type]
        await asyncio.sleep(0)  # it runs to its first yield: YIELD_EVERY frames done
        assert 0 < len(handled) < 2 * len(datagrams)  # stopped inside the work, not after it
        task.cancel()  # what run_service does when the stop is set
        with contextlib.suppress(asyncio.CancelledError):
            await task
        for d in inbound.queue:  # what run_service's stop then does with the queue
            service.process_datagram(d, out, ("127.0.0.1", 40001))  # type: ignore[arg-type]
        return len(handled), service.codec.frames_total

    handled, decoded = asyncio.run(main())
    assert handled == decoded == 2 * len(datagrams)


def test_take_waiting_reads_what_the_kernel_holds_within_the_limit_and_the_queue() -> None:
    async def main() -> list[int]:
        async with await UdpLink.open("udpin:127.0.0.1:0", queue_size=100) as link:
            port = link.local_address[1]
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                for i in range(150):  # on loopback each is in the socket's buffer on return
                    tx.sendto(bytes([i]), ("127.0.0.1", port))
            got = [link.take_waiting(30), link.take_waiting(1000)]  # the limit, then the room
            while link.pending():
                await link.recv()
            got.append(link.take_waiting(1000))  # the rest, once there is room again
            got.append(link.take_waiting(1000))  # nothing left
            assert link.counters.datagrams_dropped_overflow == 0
            return got

    assert asyncio.run(main()) == [30, 70, 50, 0]


def test_a_stop_processes_what_the_kernel_still_holds() -> None:
    """A burst that is in the service's socket buffer when the stop comes is read and
    processed before serve returns: every datagram sent is counted as received."""
    datagrams = _datagrams(2000)

    async def main() -> dict[str, Any]:
        stop = asyncio.Event()
        ready: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
            sink.bind(("127.0.0.1", 0))
            out = f"udpout:127.0.0.1:{sink.getsockname()[1]}"
            service = asyncio.create_task(
                run_service(TrackerConfig(), "udpin:127.0.0.1:0", out, stop=stop, ready=ready)
            )
            port = await ready
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                tx.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 1024 * 1024)
                for d in datagrams:
                    tx.sendto(d, ("127.0.0.1", port))
            stop.set()  # before the service's loop has read the burst
            return await service

    with contextlib.redirect_stderr(io.StringIO()):
        counters = asyncio.run(main())
    link = counters["links"]["in"]
    assert link["datagrams_dropped_kernel"] in (0, None) and link["datagrams_dropped_overflow"] == 0
    assert link["datagrams_received"] == counters["datagrams"] == len(datagrams)
    assert counters["frames"] == 2 * len(datagrams)
