"""The real processes over TCP: a client that waits for its server (says so once, keeps trying,
stops cleanly on a signal), and sim -> serve -> station with every link a TCP connection.

Nothing here waits for time to pass: each step waits for what a process says (a line on
stderr, its counters) or for what arrives, with a generous deadline as the bound only.
"""

from __future__ import annotations

import asyncio
import json
import random
import re
import signal
import socket
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from mavtrack.mavlink import TRACK_ESTIMATE, Codec, TlogReader
from tests.integration.procs import SCENARIO2, TRACKER_IDS, Group, Proc
from tests.service.test_stream_links import read_frames
from tests.sim.test_station import estimate

DEADLINE_S = 60.0
TCPIN = re.compile(r"listening on tcpin:127\.0\.0\.1:(?P<port>\d+)")


def free_tcp_port() -> int:
    """A loopback TCP port nobody listens on, below the ephemeral range: a client connecting
    again and again to a port inside that range can, once in many thousand tries, be given
    that very port as its own and connect to itself (TCP's simultaneous open)."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range", encoding="ascii") as f:
            low = int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        low = 32768
    for port in random.sample(range(max(1024, low - 12000), low), 200):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    pytest.skip("no free TCP port below the ephemeral range")


def waiting_line(port: int) -> str:
    return f"waiting for 127.0.0.1:{port} (connection refused), retrying"


def until(proc: Proc, condition: Callable[[str], bool], what: str) -> str:
    """Poll ``proc``'s stderr until ``condition`` holds for it; fail at the deadline, or when
    the process ended without it."""
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        err = proc.stderr()
        if condition(err):
            return err
        if not proc.alive():
            break
        time.sleep(0.02)
    raise AssertionError(f"{proc.name}: no {what} on stderr:\n{proc.stderr()}")


def clean_exit(proc: Proc, sig: int = signal.SIGINT) -> None:
    rc = proc.stop(sig, timeout_s=DEADLINE_S)
    err = proc.stderr()
    assert rc == 0, f"{proc.name} exited {rc}:\n{err}"
    assert "Traceback" not in err and "Task exception" not in err, err


def serve_counters(err: str) -> list[dict[str, Any]]:
    """The periodic ``counters {...}`` lines of ``mavtrack serve``, parsed."""
    return [json.loads(line[len("counters ") :]) for line in err.splitlines()
            if line.startswith("counters {")]  # fmt: skip


# -- a client whose server is not up yet ---------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "args", "ports"),
    [
        ("station", ["station", "--in", "tcp:127.0.0.1:{0}"], 1),
        ("serve", ["serve", "--in", "tcp:127.0.0.1:{0}", "--out", "tcp:127.0.0.1:{1}"], 2),
        ("sim", ["sim", "--scenario", str(SCENARIO2), "--out", "tcp:127.0.0.1:{0}"], 1),
    ],
)
def test_a_tcp_client_waits_says_so_once_and_stops_cleanly_on_sigterm(
    tmp_path: Path, name: str, args: list[str], ports: int
) -> None:
    free = [free_tcp_port() for _ in range(ports)]
    lines = [waiting_line(port) for port in free]
    with Group(tmp_path) as g:
        proc = g.start(name, [a.format(*free) for a in args])
        until(proc, lambda err: all(line in err for line in lines), "waiting line")
        clean_exit(proc, signal.SIGTERM)
    err = proc.stderr()
    for line in lines:
        assert err.count(line) == 1, err  # once, not once a retry
    if name != "sim":  # the input link connects out: it is not said to listen
        assert f"connecting to tcp:127.0.0.1:{free[0]}" in err and "listening on" not in err, err
    final = proc.counters()
    if name == "station":
        assert final["link"]["connections"] == 0 and final["link"]["connect_failures"] >= 1
    if name == "serve":
        assert all(final["links"][k]["connect_failures"] >= 1 for k in ("in", "out"))


async def _tracker_side(port: int, n: int) -> list[str]:
    """Listen on ``port`` (the station is already trying it), send ``n`` estimates as the
    tracker does, wait for the station's HEARTBEAT back, then hang up."""
    done: asyncio.Future[list[str]] = asyncio.get_running_loop().create_future()
    listening: asyncio.Future[asyncio.Server] = asyncio.get_running_loop().create_future()

    async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        codec = Codec(*TRACKER_IDS)
        for k in range(n):
            writer.write(codec.encode(estimate(time_usec=(k + 1) * 1_000_000)))
        await writer.drain()
        try:
            names = await read_frames(reader, 1)  # the station answers its tracker
        finally:
            # stop listening before the hang-up: the station reconnects at once, and must be
            # refused (a second connection would get the estimates again), however slow we are
            (await listening).close()
            writer.close()
        if not done.done():
            done.set_result(names)

    server = await asyncio.start_server(client, "127.0.0.1", port, reuse_address=True)
    listening.set_result(server)
    try:
        return await asyncio.wait_for(done, DEADLINE_S)
    finally:
        server.close()
        await server.wait_closed()


@pytest.mark.slow
def test_station_started_before_its_tcp_server_receives_once_it_is_up(tmp_path: Path) -> None:
    port = free_tcp_port()
    line = waiting_line(port)
    with Group(tmp_path) as g:
        station = g.start("station", ["station", "--in", f"tcp:127.0.0.1:{port}"])
        until(station, lambda err: line in err, "waiting line")
        back = asyncio.run(_tracker_side(port, 5))
        # the hang-up is read after every byte before it: a new outage, said once more
        until(station, lambda err: err.count(line) == 2, "second waiting line")
        clean_exit(station)
    assert back == ["HEARTBEAT"]
    err = station.stderr()
    assert err.count(f"connected to 127.0.0.1:{port}") == 1, err
    c = station.counters()
    assert c["estimates"] == 5 and c["messages"] == {TRACK_ESTIMATE: 5}
    assert c["link"]["connections"] == 1 and c["link"]["connect_failures"] >= 2


# -- sim -> serve -> station, every link TCP ------------------------------------------------


def tlog_types(path: Path, sender: tuple[int, int]) -> Counter[str]:
    return Counter(
        str(r.message.get_type())
        for r in TlogReader(path)
        if (r.message.get_srcSystem(), r.message.get_srcComponent()) == sender
    )


@pytest.mark.slow
def test_sim_serve_station_over_tcp(tmp_path: Path) -> None:
    """The UAV connects to the tracker (``tcp:`` to ``tcpin``, as a companion computer to
    its service); the station connects to the tracker's output (``tcp:`` to ``tcpin``), and is
    started first, so it waits for the tracker; the sim sends CAMERA_TRACKING_GEO_STATUS."""
    out_port = free_tcp_port()
    line = waiting_line(out_port)
    d = tmp_path
    with Group(tmp_path) as g:
        station = g.start("station", ["station", "--in", f"tcp:127.0.0.1:{out_port}",
                                      "--tlog", str(d / "station.tlog")])  # fmt: skip
        until(station, lambda err: line in err, "waiting line")
        serve = g.start("serve", ["serve", "--in", "tcpin:127.0.0.1:0",
                                  "--out", f"tcpin:127.0.0.1:{out_port}",
                                  "--tlog", str(d / "serve.tlog"),
                                  "--set", "service.counters_interval_s=0.2"])  # fmt: skip
        in_port = int(serve.wait_for(TCPIN, DEADLINE_S)["port"])
        until(station, lambda err: f"connected to 127.0.0.1:{out_port}" in err, "connection")
        sim = g.start("sim", ["sim", "--scenario", str(SCENARIO2),
                              "--out", f"tcp:127.0.0.1:{in_port}", "--speed", "20",
                              "--seed", "3", "--tlog", str(d / "sim.tlog"),
                              "--set", "run.duration_s=60", "--set", "target.maneuver.start_s=40",
                              "--sensor-messages", "camera_tracking_geo"])  # fmt: skip
        assert sim.wait(DEADLINE_S) == 0, sim.stderr()
        uav = sim.counters()
        sent = uav["datagrams_sent"]
        # the tracker has taken in every frame the UAV wrote before it is stopped
        until(serve, lambda err: any(c["frames"] >= sent for c in serve_counters(err)), "frames")
        clean_exit(serve)
        # the tracker's hang-up reaches the station after every estimate before it
        until(station, lambda err: err.count(line) == 2, "second waiting line")
        clean_exit(station)

    assert "Traceback" not in sim.stderr(), sim.stderr()
    measurements = uav["messages_sent"]["CAMERA_TRACKING_GEO_STATUS"]
    assert measurements == 61 and sent == sum(uav["messages_sent"].values())
    assert uav["send_errors"] == 0

    s = serve.counters()
    assert s["frames"] == sent and s["datagrams"] == sent  # one frame a packet, none junk
    assert s["decode_rejected"] == {} and s["encode_errors"] == {} and s["tlog_errors"] == 0
    src = s["sources"]["1/1"]
    assert src["received"] == sent and set(src["rejected"]) <= {"outlier"}
    assert src["fused"] >= measurements // 2
    for name in ("in", "out"):
        link = s["links"][name]
        assert link["errors"] == [] and link["connections"] == 1, (name, link)
        assert link["partial_frames_discarded"] == 0 and link["datagrams_dropped_overflow"] == 0
        assert link["send_dropped_overflow"] == 0 and link["send_dropped_slow"] == 0
    estimates_sent = s["estimates_sent"]
    assert estimates_sent > 0

    # the station received every estimate the tracker says it sent, and nothing went wrong
    c = station.counters()
    assert c["estimates"] == estimates_sent
    assert c["messages"][TRACK_ESTIMATE] == estimates_sent
    assert c["rejected_frames"] == 0 and c["invalid_estimates"] == {}
    assert c["refused_estimates"] == {} and c["duplicates"] == 0 and c["out_of_order"] == 0
    assert c["link"]["connections"] == 1 and c["link"]["datagrams_dropped_overflow"] == 0
    assert c["link"]["partial_frames_discarded"] == 0
    # and the tlogs agree: what the tracker recorded sending is what the station recorded
    tracker_sent = tlog_types(d / "serve.tlog", TRACKER_IDS)
    station_got = tlog_types(d / "station.tlog", TRACKER_IDS)
    assert tracker_sent[TRACK_ESTIMATE] == station_got[TRACK_ESTIMATE] == estimates_sent
    assert tlog_types(d / "sim.tlog", (1, 1)) == Counter(uav["messages_sent"])
