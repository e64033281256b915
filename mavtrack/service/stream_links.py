"""asyncio byte-stream links: ``tcp:`` (connect out), ``tcpin:`` (listen) and serial devices.

They offer what :class:`mavtrack.service.udp.UdpLink` offers the service (``send``, ``recv``,
``pending``, ``answer``, ``counters``, ``close``), so the tracker, the UAV and the station do
not ask which link they hold. The stream is cut into packets by
:class:`mavtrack.mavlink.stream.StreamFramer` (pymavlink's framing rule), one frame per packet,
and each packet waits in a bounded queue as a UDP datagram does: when it is full the oldest is
dropped and counted. ``recv`` returns ``(packet, address)``.

What pymavlink provides and what is used: the connection-string names and forms are mavutil's
(``mavlink_connection``: tcp, tcpin, udpbcast, DEVICE,BAUD); its reconnect rule for ``tcp:``
(``autoreconnect``: on EOF or a reset, connect again) is kept, but its I/O is blocking
(``socket.connect`` in a retry loop with ``time.sleep``, ``serial.Serial`` from pyserial, which
pymavlink does not even declare) and cannot run inside the asyncio service, so the I/O here is
asyncio's: ``open_connection``/``start_server`` for TCP, and a tty file descriptor (``os.open``,
termios for raw mode and the baud rate) under ``connect_read_pipe``/``connect_write_pipe`` for
serial (pyserial is not a dependency).

The rules:

- **Reconnect.** ``tcp:`` connects again after the link drops (EOF, reset) and after every
  failed attempt, waiting ``reconnect_min_s`` doubling to at most ``reconnect_max_s`` between
  failures (the first try after a drop is at once). A serial device that goes away (a USB radio
  unplugged) is reopened on the same rule. Counted: ``connections``, ``reconnects`` (every
  connection after the first), ``connect_failures``, ``disconnects``. Waiting is said once an
  outage (not once a retry), on stderr by default (the ``notice`` option):
  ``waiting for HOST:PORT (connection refused), retrying``, then ``connected to HOST:PORT``.
- **Frames sent while down** (``tcp:``, serial) wait in a bounded queue (``send_queue_size``),
  oldest dropped (``send_dropped_overflow``), and go out in order on the next connection;
  ``send`` returns True for a queued frame (accepted). **A tcpin with no client** drops them
  instead (``frames_dropped_no_client``; ``send`` returns False, as udpin's before it has a
  peer), as MAVProxy's does: what was meant for a client that is gone is stale for the next
  one, which gets only what is sent once it is connected. A peer that stops reading cannot
  grow the write buffer without bound: beyond ``write_buffer_limit`` bytes a frame is dropped
  (``send_dropped_slow``).
- **tcpin: one client at a time, the newest replaces the one before** (``clients_replaced``).
  pymavlink's tcpin serves the first client until its socket fails, so a half-dead connection
  (a vehicle that lost power without a FIN) would lock the real one out; here the reconnecting
  client always gets in. The owner's source binding still checks every frame.
- **Addresses.** A packet's address names the far end as stably as the link does: ``tcp:``
  the server's (host, port), which a reconnect keeps; ``tcpin`` ``(client host, 0)``: port 0
  means any port of that host, since a reconnecting client comes from a new ephemeral port and
  the link holds one client anyway; serial ``(device, 0)``. ``answer`` does nothing on a stream
  link (its peer is the connection) and returns False.
- A frame cut off by a drop is discarded (``partial_frames_discarded``); the bytes of the new
  connection start a new stream.
- **Close.** :meth:`StreamLink.aclose` lets what was written go out (at most
  ``FLUSH_AT_CLOSE_S``) before the connection closes; ``close`` does not wait.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import sys
import termios
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final, Self

from mavtrack.mavlink.endpoints import SerialEndpoint, TcpEndpoint
from mavtrack.mavlink.stream import StreamFramer

from .udp import Address, LinkCounters, ReceivingLink

__all__ = [
    "SerialLink",
    "StreamCounters",
    "StreamLink",
    "TcpClientLink",
    "TcpServerLink",
    "os_error_reason",
]

READ_SIZE: Final = 65536
CONNECT_TIMEOUT_S: Final = 5.0  # a host that never answers a SYN: a failure, retried
DEFAULT_RECONNECT_MIN_S: Final = 0.1
DEFAULT_RECONNECT_MAX_S: Final = 2.0
DEFAULT_SEND_QUEUE_SIZE: Final = 256  # frames kept while the link is down
DEFAULT_WRITE_BUFFER_LIMIT: Final = 256 * 1024  # bytes the kernel and asyncio may hold for us
FLUSH_AT_CLOSE_S: Final = 2.0  # aclose: what was written may take this long to go out


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def os_error_reason(exc: OSError) -> str:
    """Why a connect or an open failed, in a few words: ``connection refused``."""
    if isinstance(exc, TimeoutError) and exc.errno is None:  # asyncio.wait_for's
        return f"no answer in {CONNECT_TIMEOUT_S:g} s"
    if exc.errno is not None and not isinstance(exc, socket.gaierror):  # gaierror: EAI_*
        return os.strerror(exc.errno).lower()
    return exc.strerror.lower() if exc.strerror else str(exc) or type(exc).__name__


@dataclass
class StreamCounters(LinkCounters):
    """A UDP link's counters (``datagrams_*`` count packets: frames and junk runs) and more."""

    connections: int = 0
    reconnects: int = 0  # connections after the first
    connect_failures: int = 0
    disconnects: int = 0
    clients_replaced: int = 0  # tcpin: a new client took the place of a connected one
    send_queued: int = 0  # frames queued while down (sent later, or dropped below)
    send_dropped_overflow: int = 0  # the oldest queued frame dropped, the queue being full
    send_dropped_slow: int = 0  # the peer did not read: the write buffer was over its limit
    frames_dropped_no_client: int = 0  # tcpin: sent while no client was connected
    partial_frames_discarded: int = 0  # a frame cut off by a drop


class StreamLink(ReceivingLink):
    """What the three stream links share: the framer, the queues, the counters, the writer."""

    counters: StreamCounters
    _queue_while_down = True  # frames sent while down wait for the next connection

    def __init__(
        self,
        queue_size: int = 4096,
        *,
        reconnect_min_s: float = DEFAULT_RECONNECT_MIN_S,
        reconnect_max_s: float = DEFAULT_RECONNECT_MAX_S,
        send_queue_size: int = DEFAULT_SEND_QUEUE_SIZE,
        write_buffer_limit: int = DEFAULT_WRITE_BUFFER_LIMIT,
        notice: Callable[[str], None] = _stderr,
    ) -> None:
        if queue_size < 1 or send_queue_size < 1:
            raise ValueError("queue_size and send_queue_size must be >= 1")
        if not 0 < reconnect_min_s <= reconnect_max_s:
            raise ValueError("need 0 < reconnect_min_s <= reconnect_max_s")
        super().__init__(queue_size)
        self.counters = StreamCounters()
        self.reconnect_min_s = reconnect_min_s
        self.reconnect_max_s = reconnect_max_s
        self._notice = notice  # "waiting for ...", "connected to ...": once an outage
        self.connected = asyncio.Event()  # set while a connection is up
        self._out: deque[bytes] = deque()
        self._send_queue_size = send_queue_size
        self._write_buffer_limit = write_buffer_limit
        self._writer: asyncio.StreamWriter | None = None
        self._address: Address | None = None
        self._framer = StreamFramer()
        self._task: asyncio.Task[None] | None = None
        self._closed = False

    # -- the interface the service uses ---------------------------------------------------

    @property
    def peer(self) -> Address | None:
        """The far end of the current connection (None while down)."""
        return self._address if self._writer is not None else None

    def answer(self, addr: Address) -> bool:
        """Nothing to do: a stream link's peer is its connection."""
        return False

    def refresh_kernel_drops(self) -> int | None:
        return None  # TCP and a tty do not drop: the sender is held back instead

    def send(self, data: bytes) -> bool:
        """Write one frame; while down, queue it (bounded, oldest dropped), or on a tcpin drop
        it. False (counted) if closed, the peer is not reading, or a tcpin has no client."""
        if self._closed:
            self.counters.send_errors += 1
            return False
        writer = self._writer
        if writer is None or writer.is_closing():
            if not self._queue_while_down:
                self.counters.frames_dropped_no_client += 1
                return False
            if len(self._out) >= self._send_queue_size:
                self._out.popleft()
                self.counters.send_dropped_overflow += 1
            self._out.append(data)
            self.counters.send_queued += 1
            return True
        if writer.transport.get_write_buffer_size() > self._write_buffer_limit:
            self.counters.send_dropped_slow += 1
            return False
        writer.write(data)
        self.counters.datagrams_sent += 1
        self.counters.bytes_sent += len(data)
        return True

    def close(self) -> None:
        self._closed = True
        if self._task is not None:
            self._task.cancel()
        if self._writer is not None:
            self._writer.close()

    async def aclose(self) -> None:
        """:meth:`close`, and wait for the link's task to end and for what was written to go
        out (at most ``FLUSH_AT_CLOSE_S``: a peer that stopped reading is cut off)."""
        writer = self._writer
        self.close()
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        if writer is not None:
            try:
                await asyncio.wait_for(writer.wait_closed(), FLUSH_AT_CLOSE_S)
            except OSError:  # the peer reset it, or did not read in time (TimeoutError)
                writer.transport.abort()

    async def __aenter__(self) -> StreamLink:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    # -- shared machinery -----------------------------------------------------------------

    async def _serve_connection(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, address: Address
    ) -> None:
        """One connection, until it drops: flush what waited, then read into the queue."""
        c = self.counters
        if c.connections:
            c.reconnects += 1
        c.connections += 1
        self._writer, self._address = writer, address
        self._flush()
        self.connected.set()
        try:
            while chunk := await reader.read(READ_SIZE):
                c.bytes_received += len(chunk)
                for packet in self._framer.feed(chunk):
                    self._enqueue(packet, address)  # one frame, or a run of junk bytes
        except (OSError, asyncio.IncompleteReadError) as exc:
            self._error(exc)
        finally:
            if self._writer is writer:  # not replaced by a newer client meanwhile
                self._writer = None
                self.connected.clear()
                if self._framer.reset():
                    c.partial_frames_discarded += 1
            c.disconnects += 1
            writer.close()

    def _flush(self) -> None:
        while self._out and self._writer is not None:
            data = self._out.popleft()
            self._writer.write(data)
            self.counters.datagrams_sent += 1
            self.counters.bytes_sent += len(data)

    async def _reconnecting(self) -> None:
        """Connect, serve until the drop, connect again: at once after a drop, with a bounded
        doubling wait after each failure."""
        delay = self.reconnect_min_s
        waiting = False
        while not self._closed:
            try:
                reader, writer, address = await self._connect()
            except OSError as exc:
                self.counters.connect_failures += 1
                self._error(exc)
                if not waiting:  # said once an outage, not once a retry
                    waiting = True
                    self._notice(f"waiting for {self._far_end} ({os_error_reason(exc)}), retrying")
                await asyncio.sleep(delay)
                delay = min(2 * delay, self.reconnect_max_s)
                continue
            if waiting:
                waiting = False
                self._notice(f"connected to {self._far_end}")
            delay = self.reconnect_min_s
            await self._serve_connection(reader, writer, address)

    @property
    def _far_end(self) -> str:  # pragma: no cover
        """What is connected to or opened, as the waiting notice names it."""
        raise NotImplementedError

    async def _connect(
        self,
    ) -> tuple[asyncio.StreamReader, asyncio.StreamWriter, Address]:  # pragma: no cover
        raise NotImplementedError


class TcpClientLink(StreamLink):
    """``tcp:HOST:PORT``: connect out, reconnect for ever (until closed)."""

    def __init__(self, endpoint: TcpEndpoint, queue_size: int = 4096, **options: Any) -> None:
        if endpoint.is_listener:
            raise ValueError(f"{endpoint} listens: use TcpServerLink")
        super().__init__(queue_size, **options)
        self.endpoint = endpoint

    @classmethod
    async def open(cls, endpoint: TcpEndpoint, queue_size: int = 4096, **options: Any) -> Self:
        """Start connecting (in the background: a vehicle not up yet is waited for, counted)."""
        link = cls(endpoint, queue_size, **options)
        link._task = asyncio.get_running_loop().create_task(link._reconnecting())
        return link

    @property
    def local_address(self) -> Address:
        """The server's address (what this link is "at"); the local socket changes."""
        return (self.endpoint.host, self.endpoint.port)

    @property
    def _far_end(self) -> str:
        return str(self.endpoint).split(":", 1)[1]  # HOST:PORT, an IPv6 host in brackets

    async def _connect(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter, Address]:
        connecting = asyncio.open_connection(self.endpoint.host, self.endpoint.port)
        reader, writer = await asyncio.wait_for(connecting, CONNECT_TIMEOUT_S)  # an OSError
        sock = writer.get_extra_info("socket")
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        peer = writer.get_extra_info("peername")
        return reader, writer, tuple(peer[:2]) if peer else self.local_address


class TcpServerLink(StreamLink):
    """``tcpin:HOST:PORT``: listen; one client at a time, the newest replaces the old; while
    none is connected, frames sent are dropped (``frames_dropped_no_client``), not queued."""

    _queue_while_down = False

    def __init__(self, endpoint: TcpEndpoint, queue_size: int = 4096, **options: Any) -> None:
        if not endpoint.is_listener:
            raise ValueError(f"{endpoint} connects out: use TcpClientLink")
        super().__init__(queue_size, **options)
        self.endpoint = endpoint
        self._server: asyncio.Server | None = None
        self._client_tasks: set[asyncio.Task[Any]] = set()

    @classmethod
    async def open(cls, endpoint: TcpEndpoint, queue_size: int = 4096, **options: Any) -> Self:
        link = cls(endpoint, queue_size, **options)
        link._server = await asyncio.start_server(
            link._client, endpoint.host, endpoint.port, reuse_address=True
        )
        return link

    @property
    def local_address(self) -> Address:
        assert self._server is not None and self._server.sockets
        addr: Address = self._server.sockets[0].getsockname()
        return addr

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is not None:
            self._client_tasks.add(task)
        sock = writer.get_extra_info("socket")
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if self._closed:
            writer.close()
            return
        old = self._writer
        if old is not None:  # the newest replaces the one before
            self.counters.clients_replaced += 1
            self._writer = None
            if self._framer.reset():
                self.counters.partial_frames_discarded += 1
            old.close()
        peer = writer.get_extra_info("peername")
        address: Address = (str(peer[0]), 0) if peer else ("", 0)
        try:
            await self._serve_connection(reader, writer, address)
        except asyncio.CancelledError:
            # closed by us: end normally, since start_server's done-callback calls
            # task.exception(), which raises (and logs a traceback) for a cancelled task
            writer.close()
        finally:
            if task is not None:
                self._client_tasks.discard(task)

    def close(self) -> None:
        super().close()
        if self._server is not None:
            self._server.close()
        for task in list(self._client_tasks):
            task.cancel()

    async def aclose(self) -> None:
        tasks = list(self._client_tasks)
        await super().aclose()  # closes the server and the client too, lets the writes out
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)
        if self._server is not None:
            await self._server.wait_closed()


class SerialLink(StreamLink):
    """A tty at a baud rate (``/dev/ttyUSB0,57600``): raw 8N1, no flow control; reopened when
    the device goes away."""

    def __init__(self, endpoint: SerialEndpoint, queue_size: int = 4096, **options: Any) -> None:
        super().__init__(queue_size, **options)
        self.endpoint = endpoint
        self._read_transport: asyncio.ReadTransport | None = None

    @classmethod
    async def open(cls, endpoint: SerialEndpoint, queue_size: int = 4096, **options: Any) -> Self:
        """Open the device now (a missing device or a bad baud rate raises OSError here);
        after a later failure it is reopened in the background."""
        link = cls(endpoint, queue_size, **options)
        first = await link._connect()
        link._task = asyncio.get_running_loop().create_task(link._after_first(first))
        return link

    @property
    def local_address(self) -> Address:
        return (self.endpoint.device, 0)

    @property
    def _far_end(self) -> str:
        return self.endpoint.device

    async def _after_first(
        self, first: tuple[asyncio.StreamReader, asyncio.StreamWriter, Address]
    ) -> None:
        await self._serve_connection(*first)
        await self._reconnecting()

    async def _connect(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter, Address]:
        loop = asyncio.get_running_loop()
        fd = os.open(self.endpoint.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            configure_tty(fd, self.endpoint.baud)
            write_fd = os.dup(fd)
        except BaseException:
            os.close(fd)
            raise
        reader = asyncio.StreamReader(limit=READ_SIZE)
        read_file = os.fdopen(fd, "rb", buffering=0)
        write_file = os.fdopen(write_fd, "wb", buffering=0)
        try:
            r_transport, _ = await loop.connect_read_pipe(
                lambda: asyncio.StreamReaderProtocol(reader), read_file
            )
            w_transport, w_protocol = await loop.connect_write_pipe(
                lambda: asyncio.StreamReaderProtocol(asyncio.StreamReader()), write_file
            )
        except BaseException:
            read_file.close()
            write_file.close()
            raise
        writer = asyncio.StreamWriter(w_transport, w_protocol, None, loop)
        self._read_transport = r_transport
        return reader, writer, self.local_address

    async def _serve_connection(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, address: Address
    ) -> None:
        try:
            await super()._serve_connection(reader, writer, address)
        finally:  # the read side is a transport of its own (TCP has one for both)
            if self._read_transport is not None:
                self._read_transport.close()
                self._read_transport = None

    def close(self) -> None:
        super().close()
        if self._read_transport is not None:
            self._read_transport.close()


def configure_tty(fd: int, baud: int) -> None:
    """Raw mode (cfmakeraw), 8N1, receiver on, modem lines ignored, ``baud`` both ways."""
    speed = getattr(termios, f"B{baud}", None)
    if speed is None:
        raise OSError(f"baud {baud} is not supported by termios here")
    try:
        _raw(fd, speed)
    except termios.error as exc:  # not a tty (ENOTTY): an OSError, as a missing device is
        raise OSError(*exc.args) from None


def _raw(fd: int, speed: int) -> None:
    iflag, oflag, cflag, lflag, _, _, cc = termios.tcgetattr(fd)
    iflag &= ~(
        termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP | termios.INLCR
        | termios.IGNCR | termios.ICRNL | termios.IXON | termios.IXOFF | termios.IXANY
    )  # fmt: skip
    oflag &= ~termios.OPOST
    lflag &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
    cflag &= ~(termios.CSIZE | termios.PARENB | termios.CSTOPB | getattr(termios, "CRTSCTS", 0))
    cflag |= termios.CS8 | termios.CREAD | termios.CLOCAL
    cc[termios.VMIN], cc[termios.VTIME] = 1, 0
    termios.tcsetattr(fd, termios.TCSANOW, [iflag, oflag, cflag, lflag, speed, speed, cc])
