"""tcp:, tcpin:, serial and udpbcast links on real sockets and a pseudo-terminal pair.

Every wait is for an event or a condition, with a deadline as its upper bound only.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import os
import re
import termios
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig, TrackerConfig
from mavtrack.demo import LISTENING
from mavtrack.mavlink import Codec, SerialEndpoint, TcpEndpoint, dialect
from mavtrack.mavlink.stream import StreamFramer
from mavtrack.service.links import Link, describe_open, open_link, open_option_link
from mavtrack.service.serve import run_service
from mavtrack.service.stream_links import SerialLink, TcpClientLink, TcpServerLink
from mavtrack.service.udp import UdpLink
from mavtrack.sim import uav as sim_uav
from mavtrack.sim.station import process as station_process
from mavtrack.sim.uav_plan import plan
from tests.integration.test_uav_udp import short_scenario
from tests.service.conftest import measurement_frame, ownship_frame

DEADLINE_S = 10.0
FAST = {"reconnect_min_s": 0.01, "reconnect_max_s": 0.05}


async def until(condition: Callable[[], bool], what: str) -> None:
    """Wait for ``condition`` (checked on every loop turn, a few ms apart); fail at the deadline."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + DEADLINE_S
    while not condition():
        if loop.time() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        await asyncio.sleep(0.005)


def heartbeat(codec: Codec) -> bytes:
    return codec.encode(dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))


async def read_frames(reader: asyncio.StreamReader, n: int) -> list[str]:
    framer, codec, names = StreamFramer(), Codec(0, 0), []
    while len(names) < n:
        chunk = await asyncio.wait_for(reader.read(4096), DEADLINE_S)
        assert chunk, "the link closed"
        for packet in framer.feed(chunk):
            names += [f.name for f in codec.decode(packet).frames]
    return names


# -- tcpin: the tracker service listening, a vehicle connecting, dropping, coming back ------


async def _vehicle(
    port: int, uav: Codec, t0: float, seconds: int, rng: np.random.Generator
) -> list[str]:
    """Connect, send ``seconds`` of ownship (5 Hz) and measurements (1 Hz), each frame in two
    writes (split across reads); return what the tracker sent back on this connection."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    try:
        for k in range(seconds * 5):
            t = t0 + k / 5
            frames = [ownship_frame(uav, t)]
            if k % 5 == 0:
                frames.append(measurement_frame(uav, t, rng))
            for frame in frames:
                writer.write(frame[:7])
                await writer.drain()
                writer.write(frame[7:])
                await writer.drain()
        return await read_frames(reader, 1)  # the tracker's HEARTBEAT comes back on TCP
    finally:
        writer.close()
        with contextlib.suppress(OSError):
            await writer.wait_closed()


async def _serve_over_tcpin() -> tuple[dict[str, Any], Counter[str], list[str], list[str]]:
    stop = asyncio.Event()
    ready: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    estimates: Counter[str] = Counter()
    async with await UdpLink.open("udpin:127.0.0.1:0") as station:
        out = f"udpout:127.0.0.1:{station.local_address[1]}"
        service = asyncio.create_task(
            run_service(TrackerConfig(), "tcpin:127.0.0.1:0", out, stop=stop, ready=ready)
        )
        port = await asyncio.wait_for(ready, DEADLINE_S)
        codec, uav, rng = Codec(255, 190), Codec(1, 1), np.random.default_rng(5)

        async def estimates_reach(n: int) -> None:
            async with asyncio.timeout(DEADLINE_S):  # heartbeats keep coming: one deadline
                while estimates["MAVTRACK_TRACK_ESTIMATE"] < n:
                    data, _ = await station.recv()
                    estimates.update(f.name for f in codec.decode(data).frames)

        first = await _vehicle(port, uav, 0.0, 5, rng)
        await estimates_reach(5)
        second = await _vehicle(port, uav, 5.0, 5, rng)  # a new connection, a new source port
        await estimates_reach(10)
        stop.set()
        counters = await asyncio.wait_for(service, DEADLINE_S)
    return counters, estimates, first, second


def test_serve_on_tcpin_tracks_a_vehicle_that_drops_and_reconnects() -> None:
    counters, estimates, first, second = asyncio.run(_serve_over_tcpin())
    assert estimates["MAVTRACK_TRACK_ESTIMATE"] == 10  # one a measurement, both connections
    assert first == ["HEARTBEAT"] and second == ["HEARTBEAT"]
    link = counters["links"]["in"]
    assert link["connections"] == 2 and link["reconnects"] == 1
    assert link["datagrams_received"] == 2 * (25 + 5)  # every frame, whole, none junk
    src = counters["sources"]["1/1"]
    assert src["rejected"] == {}  # the reconnected vehicle is the same source: not refused
    assert counters["decode_rejected"] == {}


# -- tcp: a client that reconnects after its server restarts ---------------------------------


class _Server:
    """A test TCP server: collects what each connection sends, can send to the last one."""

    def __init__(self) -> None:
        self.received: list[bytes] = []
        self.writers: list[asyncio.StreamWriter] = []
        self.server: asyncio.Server | None = None

    async def start(self, port: int = 0) -> int:
        self.server = await asyncio.start_server(
            self._client, "127.0.0.1", port, reuse_address=True
        )
        sockname: tuple[str, int] = self.server.sockets[0].getsockname()
        return sockname[1]

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.writers.append(writer)
        framer = StreamFramer()
        while chunk := await reader.read(4096):
            self.received += framer.feed(chunk)

    async def stop(self) -> None:
        assert self.server is not None
        self.server.close()
        for writer in self.writers:
            writer.close()
        await self.server.wait_closed()


async def _client_reconnects() -> dict[str, Any]:
    server = _Server()
    port = await server.start()
    peer = Codec(1, 1)
    link = await TcpClientLink.open(
        TcpEndpoint("tcp", "127.0.0.1", port), send_queue_size=3, **FAST
    )
    async with link:
        await asyncio.wait_for(link.connected.wait(), DEADLINE_S)
        server.writers[-1].write(heartbeat(peer))  # frames in ...
        data, address = await asyncio.wait_for(link.recv(), DEADLINE_S)
        assert Codec(0, 0).decode(data).frames[0].name == "HEARTBEAT"
        assert address == ("127.0.0.1", port)
        ours = Codec(9, 9)
        assert link.send(heartbeat(ours))  # ... and out
        await until(lambda: len(server.received) == 1, "the first frame at the server")

        await server.stop()  # the vehicle restarts
        await until(lambda: not link.connected.is_set(), "the drop")
        await until(lambda: link.counters.connect_failures >= 2, "refused reconnects")
        sent_while_down = [heartbeat(ours) for _ in range(5)]
        assert all(link.send(frame) for frame in sent_while_down)  # queued, 3 kept
        assert link.peer is None

        server.received.clear()
        await server.start(port)  # the same port, as SITL after a restart
        await asyncio.wait_for(link.connected.wait(), DEADLINE_S)
        await until(lambda: len(server.received) == 3, "the queued frames")
        assert server.received == sent_while_down[2:]  # the newest three, in order
        server.writers[-1].write(heartbeat(peer))
        _, address = await asyncio.wait_for(link.recv(), DEADLINE_S)
        assert address == ("127.0.0.1", port)  # the same far end: the source stays bound
        counters = vars(link.counters).copy()
        await server.stop()
    return counters


def test_tcp_client_reconnects_after_the_server_restarts_and_counts_it() -> None:
    c = asyncio.run(_client_reconnects())
    assert c["connections"] == 2 and c["reconnects"] == 1 and c["disconnects"] == 1
    assert c["connect_failures"] >= 2
    assert c["send_queued"] == 5 and c["send_dropped_overflow"] == 2
    assert c["frames_dropped_no_client"] == 0  # a client queues while down, never drops so
    assert c["datagrams_sent"] == 1 + 3 and c["datagrams_received"] == 2


async def _connect_fails_while_nobody_listens() -> dict[str, Any]:
    probe = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
    port = probe.sockets[0].getsockname()[1]
    probe.close()
    await probe.wait_closed()
    async with await open_link(f"tcp:127.0.0.1:{port}", **FAST) as link:
        await until(lambda: link.counters.connect_failures >= 3, "three failures")
        return vars(link.counters).copy()


def test_tcp_client_keeps_trying_with_a_bounded_backoff() -> None:
    c = asyncio.run(_connect_fails_while_nobody_listens())
    assert c["connections"] == 0 and c["connect_failures"] >= 3
    assert any("Connect" in e or "refused" in e for e in c["errors"])


async def _waits_then_connects() -> tuple[list[str], list[str], int]:
    probe = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
    port = probe.sockets[0].getsockname()[1]
    probe.close()
    await probe.wait_closed()
    notices: list[str] = []
    async with await open_link(f"tcp:127.0.0.1:{port}", notice=notices.append, **FAST) as link:
        await until(lambda: link.counters.connect_failures >= 3, "three failures")
        waiting = list(notices)
        server = _Server()
        await server.start(port)
        await asyncio.wait_for(link.connected.wait(), DEADLINE_S)
        await server.stop()
        await until(lambda: link.counters.connect_failures >= 6, "three more, after the drop")
        return waiting, notices, port


def test_tcp_client_says_once_an_outage_that_it_waits_and_when_it_connected() -> None:
    waiting, notices, port = asyncio.run(_waits_then_connects())
    line = f"waiting for 127.0.0.1:{port} (connection refused), retrying"
    assert waiting == [line]  # once, however many attempts failed
    assert notices == [line, f"connected to 127.0.0.1:{port}", line]  # once more: a new outage


def test_the_waiting_notice_goes_to_stderr_by_default(capfd: pytest.CaptureFixture[str]) -> None:
    asyncio.run(_connect_fails_while_nobody_listens())
    err = capfd.readouterr().err
    assert err.count("(connection refused), retrying") == 1, err


# -- tcpin: the newest client replaces the one before ----------------------------------------


async def _second_client() -> tuple[dict[str, Any], bytes, list[str]]:
    link = await TcpServerLink.open(TcpEndpoint("tcpin", "127.0.0.1", 0))
    async with link:
        port = link.local_address[1]
        _, w1 = await asyncio.open_connection("127.0.0.1", port)
        r1 = _
        await until(lambda: link.counters.connections == 1, "the first client")
        r2, w2 = await asyncio.open_connection("127.0.0.1", port)
        await until(lambda: link.counters.connections == 2, "the second client")
        eof = await asyncio.wait_for(r1.read(), DEADLINE_S)  # the first is closed
        assert link.send(heartbeat(Codec(1, 191)))
        names = await read_frames(r2, 1)  # the newest gets what is sent
        w1.close()
        w2.close()
        return vars(link.counters).copy(), eof, names


def test_tcpin_the_newest_client_replaces_the_old() -> None:
    c, eof, names = asyncio.run(_second_client())
    assert eof == b"" and names == ["HEARTBEAT"]
    assert c["clients_replaced"] == 1 and c["reconnects"] == 1


# -- tcpin: what is sent while no client is connected is dropped, not kept for the next ------


async def _tcpin_without_a_client() -> tuple[dict[str, Any], list[bool], list[bytes], list[bytes]]:
    link = await TcpServerLink.open(TcpEndpoint("tcpin", "127.0.0.1", 0))
    ours = Codec(1, 191)  # each frame its own sequence number: the stale ones are told apart
    before = [heartbeat(ours) for _ in range(5)]
    accepted = [link.send(frame) for frame in before]  # nobody connected yet
    reader, writer = await asyncio.open_connection("127.0.0.1", link.local_address[1])
    try:
        await asyncio.wait_for(link.connected.wait(), DEADLINE_S)  # the link has its client
        after = [heartbeat(ours) for _ in range(3)]
        accepted += [link.send(frame) for frame in after]
        await link.aclose()  # what was written goes out, then the connection closes
        data = await asyncio.wait_for(reader.read(), DEADLINE_S)  # every byte, up to EOF
    finally:
        writer.close()
    return vars(link.counters).copy(), accepted, list(StreamFramer().feed(data)), after


def test_tcpin_drops_what_is_sent_with_no_client_and_the_next_client_gets_only_the_new() -> None:
    c, accepted, received, after = asyncio.run(_tcpin_without_a_client())
    assert accepted == [False] * 5 + [True] * 3  # dropped, as udpin's before it has a peer
    assert c["frames_dropped_no_client"] == 5 and c["send_queued"] == 0
    assert received == after  # nothing stale: only what was sent once it was connected
    assert c["datagrams_sent"] == 3 and c["connections"] == 1


# -- serial: a pseudo-terminal pair -------------------------------------------------------


async def _serial_both_ways() -> tuple[dict[str, Any], list[str], list[str], int]:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    loop = asyncio.get_running_loop()
    try:
        link = await SerialLink.open(SerialEndpoint(path, 57600), **FAST)
        speed = termios.tcgetattr(slave)[4]  # what the link set on the tty
        uav, rng = Codec(1, 1), np.random.default_rng(2)
        stream = ownship_frame(uav, 0.0) + b"junk" + measurement_frame(uav, 0.0, rng)
        for i in range(len(stream)):  # a slow radio: one byte a write
            os.write(master, stream[i : i + 1])
        got: list[str] = []
        while len(got) < 3:
            data, address = await asyncio.wait_for(link.recv(), DEADLINE_S)
            assert address == (path, 0)
            decoded = Codec(0, 0).decode(data)
            got += [f.name for f in decoded.frames] or ["junk"] * bool(decoded.rejected.junk_bytes)
        assert link.send(heartbeat(Codec(1, 191)))
        framer, back = StreamFramer(), []
        reader = asyncio.StreamReader()
        loop.add_reader(master, lambda: reader.feed_data(os.read(master, 4096)))
        try:
            while not back:
                chunk = await asyncio.wait_for(reader.read(4096), DEADLINE_S)
                back += [Codec(0, 0).decode(p).frames[0].name for p in framer.feed(chunk)]
        finally:
            loop.remove_reader(master)
        os.close(master)  # the radio goes away: the link sees the drop, and counts it
        master = -1
        await until(lambda: link.counters.disconnects == 1, "the drop")
        await link.aclose()
        return vars(link.counters).copy(), got, back, speed
    finally:
        os.close(slave)
        if master >= 0:
            os.close(master)


def test_serial_over_a_pseudo_terminal_frames_both_ways() -> None:
    c, got, back, speed = asyncio.run(_serial_both_ways())
    assert speed == termios.B57600
    assert got == ["GLOBAL_POSITION_INT", "junk", "MAVTRACK_TARGET_MEASUREMENT"]
    assert back == ["HEARTBEAT"]
    assert c["connections"] == 1 and c["disconnects"] == 1 and c["datagrams_sent"] == 1


def test_a_missing_serial_device_fails_at_open() -> None:
    async def go() -> None:
        await open_link("/nonexistent/ttyUSB9,57600")

    with pytest.raises(FileNotFoundError):
        asyncio.run(go())


def test_a_serial_device_that_is_not_a_tty_fails_at_open_with_an_os_error(tmp_path: Path) -> None:
    plain = tmp_path / "not-a-tty"
    plain.write_bytes(b"")

    async def go() -> None:
        await open_link(f"{plain},57600")

    with pytest.raises(OSError) as raised:  # not termios.error: the CLI reports an OSError
        asyncio.run(go())
    assert raised.value.errno == errno.ENOTTY


async def _frames_from_master(master: int, n: int) -> list[str]:
    """The names of the next ``n`` frames the link wrote, read at the pty's master side."""
    loop = asyncio.get_running_loop()
    reader = asyncio.StreamReader()
    loop.add_reader(master, lambda: reader.feed_data(os.read(master, 4096)))
    try:
        return await read_frames(reader, n)
    finally:
        loop.remove_reader(master)


async def _serial_reopens(path: Path) -> tuple[dict[str, Any], list[str], list[str]]:
    """A radio at ``path`` (a symlink, as /dev/serial/by-id/... is) unplugged and plugged in
    again: the pty goes away with the link open, the path is gone, then names a new pty."""
    notices: list[str] = []
    master, slave = os.openpty()
    os.symlink(os.ttyname(slave), path)
    link = await SerialLink.open(SerialEndpoint(str(path), 57600), notice=notices.append, **FAST)
    os.close(slave)  # the link has its own
    uav, ours = Codec(1, 1), Codec(1, 191)
    try:
        os.write(master, heartbeat(uav))
        await asyncio.wait_for(link.recv(), DEADLINE_S)

        os.close(master)  # unplugged: the tty hangs up, the path goes
        master = -1
        path.unlink()
        await until(lambda: link.counters.disconnects == 1, "the drop")
        await until(lambda: link.counters.connect_failures >= 3, "reopens of a missing device")
        assert link.send(heartbeat(ours))  # queued while down

        master, slave = os.openpty()  # plugged in again: a new tty behind the same path
        os.symlink(os.ttyname(slave), path)
        await asyncio.wait_for(link.connected.wait(), DEADLINE_S)
        os.close(slave)
        back = await _frames_from_master(master, 1)  # what waited goes out on the new tty
        os.write(master, heartbeat(uav))
        data, address = await asyncio.wait_for(link.recv(), DEADLINE_S)
        assert address == (str(path), 0)
        got = [f.name for f in Codec(0, 0).decode(data).frames]
        return vars(link.counters).copy(), notices, back + got
    finally:
        await link.aclose()
        if master >= 0:
            os.close(master)


def test_serial_reopens_a_device_that_went_away_and_came_back(tmp_path: Path) -> None:
    path = tmp_path / "ttyRADIO"
    c, notices, names = asyncio.run(_serial_reopens(path))
    assert names == ["HEARTBEAT", "HEARTBEAT"]  # out on the new tty, and in from it
    assert c["connections"] == 2 and c["reconnects"] == 1 and c["disconnects"] == 1
    assert c["connect_failures"] >= 3 and c["send_queued"] == 1
    assert any("FileNotFoundError" in e for e in c["errors"])
    # said once for the whole outage, however many reopens failed
    assert notices == [f"waiting for {path} (no such file or directory), retrying",
                       f"connected to {path}"]  # fmt: skip


# -- udpbcast ---------------------------------------------------------------------------


async def _broadcast() -> tuple[bool, Any, Any, Any]:
    async with await UdpLink.open("udpin:0.0.0.0:0") as vehicle:
        port = vehicle.local_address[1]
        async with await UdpLink.open(f"udpbcast:127.255.255.255:{port}") as gcs:
            if not gcs.send(heartbeat(Codec(1, 191))):
                pytest.skip(f"the OS refused a broadcast send: {gcs.counters.errors}")
            try:
                _, addr = await asyncio.wait_for(vehicle.recv(), 2.0)
            except TimeoutError:
                pytest.skip("no broadcast delivery on the loopback here (127.255.255.255)")
            vehicle.answer(addr)
            assert vehicle.send(heartbeat(Codec(1, 1)))
            _, reply_from = await asyncio.wait_for(gcs.recv(), DEADLINE_S)
            moved = gcs.answer(reply_from)  # the first replier ends the broadcast
            return moved, gcs.peer, reply_from, gcs.counters.peer_changes


def test_udpbcast_sends_to_the_broadcast_address_then_answers_the_replier() -> None:
    moved, peer, reply_from, peer_changes = asyncio.run(_broadcast())
    assert moved and peer == reply_from and peer_changes == 0


def test_closing_tcpin_with_a_client_connected_logs_no_error(
    caplog: pytest.LogCaptureFixture,
) -> None:
    async def go() -> int:
        link = await open_link("tcpin:127.0.0.1:0")
        _, writer = await asyncio.open_connection("127.0.0.1", link.local_address[1])
        await until(lambda: link.counters.connections == 1, "the client")
        link.close()  # not awaited (close, not aclose); asyncio.run cancels the rest
        writer.close()
        return link.counters.connections

    assert asyncio.run(go()) == 1
    assert not [r for r in caplog.records if r.name == "asyncio" and r.levelname == "ERROR"]


# -- the line a process says once its link is open ------------------------------------------


async def _opening_lines(device: str) -> tuple[list[str], int]:
    probe = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
    closed = probe.sockets[0].getsockname()[1]  # nobody listens there once the probe is gone
    probe.close()
    await probe.wait_closed()
    endpoints = ["udpin:127.0.0.1:0", "tcpin:127.0.0.1:0", "udpout:127.0.0.1:9",
                 f"tcp:127.0.0.1:{closed}", f"{device},57600"]  # fmt: skip
    lines = []
    for endpoint in endpoints:
        async with await open_link(endpoint, notice=lambda line: None, **FAST) as link:
            lines.append(describe_open(link, endpoint))
    return lines, closed


def test_a_link_that_connects_out_is_not_said_to_listen() -> None:
    master, slave = os.openpty()
    try:
        device = os.ttyname(slave)
        said, port = asyncio.run(_opening_lines(device))
    finally:
        os.close(master)
        os.close(slave)
    # a listener's real port (port 0 asked for one): what it is found by
    assert re.fullmatch(r"listening on udpin:127\.0\.0\.1:[1-9]\d*", said[0]), said[0]
    assert re.fullmatch(r"listening on tcpin:127\.0\.0\.1:[1-9]\d*", said[1]), said[1]
    assert said[2:] == [
        "sending to udpout:127.0.0.1:9",
        f"connecting to tcp:127.0.0.1:{port}",
        f"opened {device} at 57600 baud",
    ]
    # the demo (and tests/integration/procs.py) find a udpin listener by it, and only that
    assert [bool(LISTENING.search(line)) for line in said] == [True] + [False] * 4


# -- the UAV and the station close with aclose: what was written goes out -------------------


class _ClosingSpy:
    """A link that records how its owner closed it (``close`` or ``aclose``)."""

    def __init__(self, link: Link, calls: list[str]) -> None:
        self._link, self.calls = link, calls

    def __getattr__(self, name: str) -> Any:
        return getattr(self._link, name)

    def close(self) -> None:
        self.calls.append("close")
        self._link.close()

    async def aclose(self) -> None:
        self.calls.append("aclose")
        await self._link.aclose()


def _spy_on_open_link(monkeypatch: pytest.MonkeyPatch, module: Any) -> list[str]:
    calls: list[str] = []

    async def spying(option: str, endpoint: str, **kwargs: Any) -> Any:
        return _ClosingSpy(await open_option_link(option, endpoint, **kwargs), calls)

    monkeypatch.setattr(module, "open_option_link", spying)
    return calls


async def _uav_over_tcp(cfg: ScenarioConfig) -> tuple[dict[str, Any], list[bytes]]:
    server = _Server()
    port = await server.start()
    try:
        flight = plan(cfg, seed=1)
        counters = await sim_uav.run_uav(flight, f"tcp:127.0.0.1:{port}", 1000.0)
        await until(lambda: len(server.received) >= counters["datagrams_sent"], "every frame")
        return counters, server.received
    finally:
        await server.stop()


def test_the_uav_closes_a_tcp_link_with_aclose(
    monkeypatch: pytest.MonkeyPatch, scenario2: ScenarioConfig
) -> None:
    calls = _spy_on_open_link(monkeypatch, sim_uav)
    counters, received = asyncio.run(_uav_over_tcp(short_scenario(scenario2, 2.0)))
    assert calls == ["aclose"]  # waited for what was written, not close() and gone
    assert len(received) == counters["datagrams_sent"] > 0
    assert counters["frames_dropped_no_client"] == 0


async def _station_over_tcp() -> None:
    server = _Server()
    port = await server.start()
    stop = asyncio.Event()
    try:
        await station_process.run_station(
            f"tcp:127.0.0.1:{port}", on_listening=lambda bound: stop.set(), stop=stop
        )
    finally:
        await server.stop()


def test_the_station_closes_its_link_with_aclose(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _spy_on_open_link(monkeypatch, station_process)
    asyncio.run(_station_over_tcp())
    assert calls == ["aclose"]
