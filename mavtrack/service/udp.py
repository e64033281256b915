"""asyncio UDP endpoints in pymavlink's terms: ``udpin`` listens, ``udpout`` sends.

A ``udpin`` link binds HOST:PORT and answers the peer its owner names with
:meth:`UdpLink.answer`: the owner calls it with a datagram's sender after it decoded a valid
frame from that datagram (with a signing key, the codec returns only verified frames). The
link never moves its peer by itself: mavutil's udpin answers whoever sent last, so one junk
datagram a second from a stranger would take every reply (with signing on, too). A
``udpout`` link sends to HOST:PORT from an ephemeral port and also receives the replies; its
peer is fixed. A ``udpbcast`` link is a ``udpout`` to a broadcast address (SO_BROADCAST on)
that hears replies; once its owner names a replier with :meth:`UdpLink.answer` (as for udpin:
after a valid frame of it) it sends to that replier alone, as mavutil's udpbcast does after the
first reply it hears (mavutil takes any reply; here, as for udpin, only one the owner accepts).
Received datagrams wait in a bounded queue: when it is full the oldest is dropped and counted,
so a flood can cost data but never memory or responsiveness. Before that queue stands the
kernel's socket buffer. asyncio reads one datagram per readiness; the link then drains what else
is waiting on the socket, up to :data:`DRAIN_PER_WAKEUP` datagrams and never more than leaves a
place free in its queue, so a burst costs one loop iteration per few dozen datagrams rather than one
each, and a flood that outruns the owner is still dropped by the kernel (the newest), not read
only to be dropped again. Linux counts those drops per socket, and
:meth:`UdpLink.refresh_kernel_drops` reads them from /proc/net/udp, so that every datagram that
reached the host is accounted for: received by us, or dropped by the kernel or by our queue.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from mavtrack.mavlink.endpoints import UdpEndpoint, parse_udp_endpoint

Address = tuple[Any, ...]

# datagrams read from the socket per readiness, beyond the one asyncio reads: a wake-up's work is
# bounded like the owner's (serve's YIELD_EVERY), so heartbeats and signals still get their turn
DRAIN_PER_WAKEUP = 64
MAX_DATAGRAM_BYTES = 256 * 1024  # what asyncio's datagram transport asks recvfrom for


@dataclass
class LinkCounters:
    datagrams_received: int = 0
    datagrams_dropped_overflow: int = 0  # oldest dropped when our queue was full
    datagrams_dropped_kernel: int | None = None  # socket buffer full (Linux /proc), else None
    datagrams_sent: int = 0
    send_without_peer: int = 0  # udpin before its owner named a peer (answer())
    peer_changes: int = 0  # udpin: answer() moved the peer from one address to another
    send_errors: int = 0
    bytes_received: int = 0
    bytes_sent: int = 0
    errors: list[str] = field(default_factory=list)  # the last few socket errors


class ReceivingLink:
    """The receive side every link shares (UDP here, the byte streams in
    :mod:`mavtrack.service.stream_links`): each packet received (a datagram, or one frame cut
    from a stream) waits with its sender in a bounded queue, the oldest dropped and counted when
    it is full, until the owner takes it with :meth:`recv`; socket errors are kept, the last
    few, in ``counters.errors``."""

    counters: LinkCounters

    def __init__(self, queue_size: int) -> None:
        self._queue: deque[tuple[bytes, Address]] = deque()
        self._queue_size = queue_size
        self._ready = asyncio.Event()

    async def recv(self) -> tuple[bytes, Address]:
        """The oldest queued packet and where it came from; waits for one."""
        while not self._queue:
            self._ready.clear()
            await self._ready.wait()
        return self._queue.popleft()

    def pending(self) -> int:
        return len(self._queue)

    def take_waiting(self, limit: int) -> int:
        """Read what already waits for this link below the queue (a socket's kernel buffer)
        into the queue, at most ``limit`` packets and the queue's room; how many were read.
        For the stop: a link that reads by itself (a stream's reader task) has nothing such."""
        return 0

    def _enqueue(self, packet: bytes, addr: Address) -> None:
        self.counters.datagrams_received += 1
        if len(self._queue) >= self._queue_size:
            self._queue.popleft()
            self.counters.datagrams_dropped_overflow += 1
        self._queue.append((packet, addr))
        self._ready.set()

    def _error(self, exc: BaseException) -> None:
        self.counters.errors = [*self.counters.errors[-4:], f"{type(exc).__name__}: {exc}"]


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.link._received(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable on a connected socket, etc.: counted, not fatal
        self.link._error(exc)


class UdpLink(ReceivingLink):
    """One UDP endpoint. Create with :meth:`open`; use as an async context manager."""

    def __init__(self, endpoint: UdpEndpoint, queue_size: int) -> None:
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size}")
        super().__init__(queue_size)
        self.endpoint = endpoint
        self.counters = LinkCounters()
        self._transport: asyncio.DatagramTransport | None = None
        self._peer: Address | None = None
        self._broadcasting = False  # udpbcast before answer() named a replier
        self._raw: socket.socket | None = None  # the transport's socket (a dup), drained on wake

    @classmethod
    async def open(cls, endpoint: UdpEndpoint | str, queue_size: int = 4096) -> UdpLink:
        ep = parse_udp_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
        link = cls(ep, queue_size)
        loop = asyncio.get_running_loop()
        family = socket.AF_INET6 if ":" in ep.host else socket.AF_INET
        if ep.is_listener:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(link), local_addr=(ep.host, ep.port), family=family
            )
        else:
            # resolved first: a host that does not resolve (a gaierror) leaves no socket open
            info = await loop.getaddrinfo(ep.host, ep.port, family=family, type=socket.SOCK_DGRAM)
            broadcast = ep.direction == "udpbcast"
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(link), family=family, allow_broadcast=broadcast
            )
            link._broadcasting = broadcast
            link._peer = info[0][4]
        sock = transport.get_extra_info("socket")
        if sock is not None:  # room for bursts: the kernel queue before ours
            for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
                with contextlib.suppress(OSError):
                    sock.setsockopt(socket.SOL_SOCKET, opt, 4 * 1024 * 1024)
            # the same kernel socket, non-blocking like the transport's: read the rest of a burst
            with contextlib.suppress(OSError):
                link._raw = sock.dup()
        link._transport = transport
        return link

    @property
    def local_address(self) -> Address:
        assert self._transport is not None
        addr: Address = self._transport.get_extra_info("sockname")
        return addr

    def refresh_kernel_drops(self) -> int | None:
        """Update and return the kernel's drop count for this socket (None where unknown)."""
        sock = self._transport.get_extra_info("socket") if self._transport else None
        if sock is None:
            return self.counters.datagrams_dropped_kernel
        try:
            inode = str(os.fstat(sock.fileno()).st_ino)
        except OSError:
            return self.counters.datagrams_dropped_kernel
        for table in ("/proc/net/udp", "/proc/net/udp6"):
            try:
                with open(table, encoding="ascii") as f:
                    lines = f.read().splitlines()[1:]
            except OSError:
                continue
            for line in lines:
                fields = line.split()
                if len(fields) >= 13 and fields[9] == inode:
                    self.counters.datagrams_dropped_kernel = int(fields[-1])
                    return self.counters.datagrams_dropped_kernel
        return self.counters.datagrams_dropped_kernel

    @property
    def peer(self) -> Address | None:
        """Where :meth:`send` goes: udpout's HOST:PORT; for udpin what :meth:`answer` named."""
        return self._peer

    def answer(self, addr: Address) -> bool:
        """Send to ``addr`` from now on (udpin); True if it was not the peer already (the
        first one too; ``counters.peer_changes`` counts only moves from one to another).

        Call it with a datagram's sender once a valid frame (with a key: a verified one) was
        decoded from that datagram, from a source the owner accepts: received bytes alone never
        move the peer. On a udpout link it does nothing (its peer is HOST:PORT) and is False;
        on udpbcast the first one ends the broadcast (True, not counted as a move), later ones
        move the peer as on udpin.
        """
        if self._broadcasting:  # udpbcast: the first replier its owner names (not a move)
            self._broadcasting = False
            self._peer = addr
            return True
        if self.endpoint.direction == "udpout" or addr == self._peer:
            return False
        if self._peer is not None:
            self.counters.peer_changes += 1
        self._peer = addr
        return True

    def send(self, data: bytes) -> bool:
        """Send one datagram to the peer; False (counted) when there is none yet."""
        if self._transport is None or self._transport.is_closing():
            self.counters.send_errors += 1
            return False
        if self._peer is None:
            self.counters.send_without_peer += 1
            return False
        try:
            self._transport.sendto(data, self._peer)
        except OSError as exc:
            self._error(exc)
            self.counters.send_errors += 1
            return False
        self.counters.datagrams_sent += 1
        self.counters.bytes_sent += len(data)
        return True

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
        if self._raw is not None:
            self._raw.close()
            self._raw = None

    async def aclose(self) -> None:
        """:meth:`close`, nothing more to wait for (asyncio's close still sends the datagrams
        it buffered); the async close every link has, so its owner need not ask which it holds."""
        self.close()

    async def __aenter__(self) -> UdpLink:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()

    def _received(self, data: bytes, addr: Address) -> None:
        self.counters.bytes_received += len(data)
        self._enqueue(data, addr)
        self._drain()

    def take_waiting(self, limit: int) -> int:
        """:meth:`ReceivingLink.take_waiting`: the datagrams the kernel holds for the socket,
        read without waiting (the stop reads it dry this way, a bounded number at a time)."""
        before = self.counters.datagrams_received
        self._read_waiting(min(limit, self._queue_size - len(self._queue)))
        return self.counters.datagrams_received - before

    def _drain(self) -> None:
        """What else waits on the socket, into the queue: at most :data:`DRAIN_PER_WAKEUP`
        datagrams and no more than leaves one place free in the queue (the rest waits in the
        kernel's buffer, whose drops are counted too). A socket error is kept, as asyncio's
        would be."""
        # one place left for asyncio's own read at the next readiness, which may come before
        # the owner has taken anything: the drain itself never makes the queue drop
        self._read_waiting(min(DRAIN_PER_WAKEUP, self._queue_size - len(self._queue) - 1))

    def _read_waiting(self, count: int) -> None:
        """Up to ``count`` datagrams from the socket into the queue, without waiting."""
        raw = self._raw
        if raw is None or self._transport is None or self._transport.is_closing():
            return
        for _ in range(count):
            try:
                data, addr = raw.recvfrom(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self._error(exc)
                return
            self.counters.bytes_received += len(data)
            self._enqueue(data, addr)
