"""serve sends a batch's estimates together at its end (the queue empty or the loop given
back), in the order they were made, and a lone measurement's estimate at once."""

from __future__ import annotations

import asyncio

from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec
from mavtrack.service.serve import YIELD_EVERY, TrackerService, _receive
from tests.service.conftest import measurement_frame, ownship_frame


class Out:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, raw: bytes) -> bool:
        self.sent.append(raw)
        return True


class In:
    """``batches`` of datagrams: each becomes queued at once when the previous is taken."""

    def __init__(self, batches: list[list[bytes]]) -> None:
        self.batches = [list(b) for b in batches]
        self.queue: list[bytes] = []
        self.idle = asyncio.Event()

    def pending(self) -> int:
        return len(self.queue)

    async def recv(self) -> tuple[bytes, tuple]:
        if not self.queue and self.batches:
            self.queue = self.batches.pop(0)
        if not self.queue:
            self.idle.set()
            await asyncio.Event().wait()
        return self.queue.pop(0), ("127.0.0.1", 40001)

    def answer(self, addr: tuple) -> bool:
        return False


def _datagrams(targets: int, rounds: int) -> list[bytes]:
    uav = Codec(1, 1)
    out = []
    for k in range(rounds):
        t = 1.0 + 0.2 * k
        out.append(ownship_frame(uav, t))
        out += [measurement_frame(uav, t, None, target_id=i + 1) for i in range(targets)]
    return out


def _run(batches: list[list[bytes]]) -> tuple[list[bytes], list[int]]:
    """What was sent, and how much had been sent when each frame was processed."""

    async def run() -> tuple[list[bytes], list[int]]:
        service = TrackerService(TrackerConfig(), clock_s=lambda: 0.0)
        out, inbound = Out(), In(batches)
        seen: list[int] = []
        handle = service.process_frame

        def counted(frame, address, link):  # type: ignore[no-untyped-def]
            seen.append(len(out.sent))
            return handle(frame, address, link)

        service.process_frame = counted  # type: ignore[method-assign]
        task = asyncio.create_task(_receive(service, inbound, out))  # type: ignore[arg-type]
        await inbound.idle.wait()
        task.cancel()
        return out.sent, seen

    return asyncio.run(run())


def _reference(datagrams: list[bytes]) -> list[bytes]:
    service = TrackerService(TrackerConfig(), clock_s=lambda: 0.0)
    out = Out()
    for d in datagrams:
        service.process_datagram(d, out, ("127.0.0.1", 40001))  # type: ignore[arg-type]
    return out.sent


def test_a_batch_goes_out_at_its_end_in_order() -> None:
    datagrams = _datagrams(10, 2)  # 22 datagrams of a frame each: 44 < YIELD_EVERY units of work
    sent, seen = _run([datagrams])
    assert sent == _reference(datagrams)
    assert len(sent) == 2 * 20
    assert seen == [0] * len(datagrams)  # nothing left before the batch's end


def test_a_lone_measurement_goes_out_at_once() -> None:
    datagrams = _datagrams(1, 4)
    sent, seen = _run([[d] for d in datagrams])  # each alone in the queue
    assert sent == _reference(datagrams)
    assert seen == [0, 0, 2, 2, 4, 4, 6, 6]  # each one's two messages before the next frame


def test_a_long_batch_goes_out_every_yield_every_frames() -> None:
    datagrams = _datagrams(50, 3)  # 153 datagrams queued at once
    sent, seen = _run([datagrams])
    assert sent == _reference(datagrams)
    per = YIELD_EVERY // 2  # a frame and its datagram: two units of work each
    assert seen[:per] == [0] * per  # held until the loop is given back ...
    assert seen[per] > 0  # ... and sent then
    assert len(set(seen)) == len(datagrams) // per + 1
