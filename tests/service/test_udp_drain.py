"""A udpin link drains the socket per wake-up: what waits is queued in one go, never more than
DRAIN_PER_WAKEUP at a time nor beyond the queue's room, in order, every datagram counted."""

from __future__ import annotations

import asyncio
import socket

from mavtrack.service.udp import DRAIN_PER_WAKEUP, UdpLink


def _send(dest: tuple[str, int], count: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for i in range(count):  # loopback delivers within sendto: all are waiting now
            sock.sendto(i.to_bytes(4, "big"), dest)


async def _exchange(count: int, queue_size: int) -> tuple[list[int], list[int], object]:
    async with await UdpLink.open("udpin:127.0.0.1:0", queue_size=queue_size) as link:
        _send(link.local_address[:2], count)
        first, _ = await link.recv()  # awaited directly: the loop runs one wake-up, no more
        queued_after_one_wakeup = [link.pending()]
        got = [int.from_bytes(first, "big")]
        while len(got) < count:
            data, _ = await link.recv()
            got.append(int.from_bytes(data, "big"))
        return got, queued_after_one_wakeup, link.counters


def _run(count: int, queue_size: int) -> tuple[list[int], list[int], object]:
    return asyncio.run(asyncio.wait_for(_exchange(count, queue_size), 10.0))


def test_one_wakeup_queues_what_waits_in_order() -> None:
    got, queued, counters = _run(20, 4096)
    assert queued == [19]  # asyncio read one, the link the other 19 in the same wake-up
    assert got == list(range(20))
    assert counters.datagrams_received == 20
    assert counters.datagrams_dropped_overflow == 0
    assert counters.bytes_received == 80


def test_a_wakeup_reads_at_most_drain_per_wakeup() -> None:
    count = 3 * DRAIN_PER_WAKEUP
    got, queued, counters = _run(count, 4096)
    assert queued == [DRAIN_PER_WAKEUP]  # one by asyncio (returned), DRAIN_PER_WAKEUP more
    assert got == list(range(count))
    assert counters.datagrams_received == count


def test_the_drain_never_overflows_the_queue() -> None:
    """With room for 4, a wake-up takes 3 and leaves the rest in the kernel: nothing dropped."""
    got, queued, counters = _run(10, 4)
    assert queued == [2]  # 3 queued (one place kept for asyncio's next read), one returned
    assert got == list(range(10))
    assert counters.datagrams_dropped_overflow == 0
    assert counters.datagrams_received == 10
