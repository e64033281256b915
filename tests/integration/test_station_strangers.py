"""A running ``mavtrack station`` with a stranger on the network (issue #11 items 8 and 9).

A stranger's socket sends junk, estimates with the tracker's ids for every grid time to come,
a forged target 0, thousands of forged target ids and estimates from ids of its own; the
station records only the tracker's estimates, scores them, keeps its memory and JSON line
small, sends its HEARTBEATs to the tracker (never to the stranger, even when the stranger
sent last) and exits 0. With ``--tracker SYS/COMP@HOST:PORT`` a stranger who speaks first is
not taken for the tracker either.
"""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import time
from pathlib import Path
from typing import Any

import pytest

from mavtrack.cli import build_parser
from mavtrack.config import ScenarioConfig
from mavtrack.mavlink import Codec, Message
from mavtrack.sim.station import run_station
from mavtrack.sim.truth_csv import write_truth_csv
from tests.conftest import without_maneuver
from tests.integration.procs import Group, Proc
from tests.sim.test_station import estimate, heartbeat, truth_estimates, truth_record

TIMEOUT_S = 30.0
FORGED_TARGET_IDS = 20_000


def _socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def _csv_times(path: Path) -> set[int]:
    try:
        lines = path.read_text().splitlines()[1:]
    except FileNotFoundError:
        return set()
    return {int(line.split(",")[1]) for line in lines if line.count(",") > 2}


def _deliver(station: Proc, csv: Path, sock: socket.socket, port: int, msgs: list[Message]) -> None:
    """Send the tracker's estimates until every one is in the station's CSV (the kernel may drop
    some while the station works through a flood; a repeat is a duplicate, never recorded)."""
    codec = Codec(1, 191)
    deadline = time.monotonic() + TIMEOUT_S
    missing = msgs
    while missing:
        assert time.monotonic() < deadline, f"{len(missing)} estimates never recorded"
        assert station.alive(), station.stderr()
        for m in missing:
            sock.sendto(codec.encode(m), ("127.0.0.1", port))
        until = time.monotonic() + 0.5
        while time.monotonic() < until and (missing := _missing(csv, msgs)):
            time.sleep(0.01)  # polling the CSV, not waiting for traffic to settle


def _missing(csv: Path, msgs: list[Message]) -> list[Message]:
    have = _csv_times(csv)
    return [m for m in msgs if m.time_usec not in have]


def _station_heartbeats(sock: socket.socket, n: int) -> int:
    """Wait for ``n`` more HEARTBEATs from the station's ids at ``sock``; how many came."""
    codec = Codec(1, 191)
    got = 0
    sock.settimeout(5.0)
    try:
        while got < n:
            data = sock.recv(65536)
            for frame in codec.decode(data).frames:
                if frame.name == "HEARTBEAT" and (frame.system_id, frame.component_id) == (
                    255,
                    190,
                ):
                    got += 1
    except TimeoutError:
        pass
    return got


def _inbox(sock: socket.socket) -> int:
    sock.setblocking(False)
    n = 0
    while True:
        try:
            sock.recv(65536)
            n += 1
        except BlockingIOError:
            return n


def _attack(sock: socket.socket, port: int, real: list[Message]) -> int:
    """The stranger's traffic; returns how many datagrams it sent."""
    dest = ("127.0.0.1", port)
    as_tracker, own = Codec(1, 191), Codec(7, 191)  # the tracker's ids, and its own
    datagrams = [b"\xfd\x09junk", b"not mavlink at all"]
    datagrams.append(as_tracker.encode(estimate(target_id=0, time_usec=real[0].time_usec)))
    datagrams.append(as_tracker.encode(estimate(target_id=0, time_usec=1_500_000)))
    for m in real:  # ahead of time: every grid time, before the tracker sends it
        datagrams.append(as_tracker.encode(estimate(time_usec=m.time_usec, lat=-350000000)))
        datagrams.append(own.encode(estimate(time_usec=m.time_usec, lat=-350000000)))
    for k in range(FORGED_TARGET_IDS):
        datagrams.append(as_tracker.encode(estimate(target_id=1000 + k, time_usec=2_000_000)))
    datagrams.append(as_tracker.encode(heartbeat()))
    for d in datagrams:
        sock.sendto(d, dest)
    return len(datagrams)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["first_heard", "configured"])
def test_station_believes_only_the_tracker(
    tmp_path: Path, scenario2: ScenarioConfig, mode: str
) -> None:
    straight = without_maneuver(scenario2, 0.0)
    cfg = straight.model_copy(update={"run": straight.run.model_copy(update={"duration_s": 60.0})})
    record = truth_record(cfg, seed=7)
    write_truth_csv(tmp_path / "truth.csv", record)
    real = truth_estimates(record)  # t = 1 .. 60 s, target 1
    csv = tmp_path / "station.csv"
    with Group(tmp_path) as g, _socket() as tracker, _socket() as stranger:
        extra = ["--truth", str(tmp_path / "truth.csv")]
        if mode == "configured":
            extra += ["--tracker", f"1/191@127.0.0.1:{tracker.getsockname()[1]}"]
        station = g.station("station", 0, *extra)
        port = station.wait_for_port()
        sent = 0
        if mode == "configured":  # the stranger speaks first
            sent += _attack(stranger, port, real[10:])
        _deliver(station, csv, tracker, port, real[:10])
        assert _station_heartbeats(tracker, 1) == 1  # the return path is the tracker's
        rss_before_kb = station.status_kb("VmHWM")
        sent += _attack(stranger, port, real[10:])
        _deliver(station, csv, tracker, port, real[10:])
        rss_after_kb = station.status_kb("VmHWM")
        stranger.sendto(b"junk, sent last", ("127.0.0.1", port))
        stranger.sendto(Codec(1, 191).encode(heartbeat()), ("127.0.0.1", port))
        _inbox(tracker)  # what was sent before
        # the second is sent a second after the station read the stranger's datagrams
        assert _station_heartbeats(tracker, 2) == 2  # still to the tracker
        rc = station.stop(signal.SIGINT, timeout_s=TIMEOUT_S)
        to_stranger = _inbox(stranger)
    line = next(x for x in reversed(station.stdout().splitlines()) if x.startswith('{"process"'))
    counters = json.loads(line)["counters"]
    written = json.loads((tmp_path / "station.json").read_text())
    growth_mb = (rss_after_kb - rss_before_kb) / 1024
    print(
        f"{mode}: stranger sent {sent} datagrams; exit {rc}; peak RSS {rss_before_kb / 1024:.1f}"
        f" MB before the flood, {rss_after_kb / 1024:.1f} MB after; JSON line {len(line)} bytes;"
        f" refused {counters['refused_estimates']}; heartbeats to the stranger {to_stranger}"
    )
    assert rc == 0, station.stderr()
    assert to_stranger == 0
    assert counters["link"]["peer_changes"] == 0
    assert list(counters["targets"]) == ["1"] and counters["estimates"] == len(real)
    assert counters["tracker"]["sources"] == ["1/191"]
    refused = counters["refused_estimates"]
    assert refused["not_tracker"] >= 1 and refused["source_address_mismatch"] >= 1
    assert set(refused) == {"not_tracker", "source_address_mismatch"}
    assert written["station"]["scored"] == {
        "target_id": 1,
        "truth_steps": 61,
        "estimates_scored": 60,
        "estimates_off_truth_times": 0,
    }
    assert written["station"]["other_targets"] == []
    for q in ("course", "speed", "elevation", "total"):  # the real, perfect track
        assert written["convergence"]["before"][q]["median_s"] == 1.0
    assert len(line) < 20_000
    assert growth_mb < 20.0


# -- before the tracker is heard --------------------------------------------------------------


IDLE_EXIT_S = 2.0  # the station's, from its start until the tracker is heard, then from it


async def _strangers_first(trackers: tuple[str, ...]) -> dict[str, Any]:
    """A stranger talks (with ids of its own and the tracker's) before and after the tracker's
    one estimate; the station's idle exit is IDLE_EXIT_S."""
    listening: asyncio.Future[str] = asyncio.get_running_loop().create_future()
    task = asyncio.create_task(
        run_station(
            "udpin:127.0.0.1:0",
            idle_exit_s=IDLE_EXIT_S,
            trackers=trackers,
            on_listening=listening.set_result,
        )
    )
    dest = ("127.0.0.1", int((await asyncio.wait_for(listening, TIMEOUT_S)).rsplit(":", 1)[1]))
    own, as_tracker = Codec(7, 191), Codec(1, 191)
    with _socket() as stranger, _socket() as tracker:
        for _ in range(10):  # a stranger's heartbeats, its own and with the tracker's ids
            stranger.sendto(own.encode(heartbeat()), dest)
            stranger.sendto(as_tracker.encode(heartbeat()), dest)
            await asyncio.sleep(0)
        still_up = not task.done()
        tracker.sendto(Codec(1, 191).encode(estimate()), dest)
        t_estimate = time.monotonic()
        while not task.done() and time.monotonic() - t_estimate < TIMEOUT_S:
            stranger.sendto(as_tracker.encode(heartbeat()), dest)  # does not keep it up
            await asyncio.sleep(0.05)
        outcome: dict[str, Any] = await asyncio.wait_for(task, TIMEOUT_S)
        up_after_s = time.monotonic() - t_estimate
        return {
            "outcome": outcome,
            "still_up": still_up,
            "up_after_s": up_after_s,
            "to_stranger": _inbox(stranger),
            "to_tracker": _inbox(tracker),
        }


@pytest.mark.parametrize("trackers", [(), ("1/191",)], ids=["first_heard", "configured_ids"])
def test_strangers_heard_first_are_not_answered_and_do_not_reset_the_idle_clock(
    trackers: tuple[str, ...],
) -> None:
    r = asyncio.run(_strangers_first(trackers))
    c = r["outcome"]["counters"]
    assert r["still_up"]
    # the tracker's estimate restarted the clock; the stranger, talking on, did not (it would
    # have kept the station up until the timeout)
    assert r["up_after_s"] >= IDLE_EXIT_S
    assert r["to_stranger"] == 0 and r["to_tracker"] >= 1 and c["heartbeats_sent"] >= 1
    assert c["link"]["peer_changes"] == 0 and c["link"]["send_without_peer"] == 0
    assert c["estimates"] == 1 and c["tracker"]["sources"] == ["1/191"]
    assert c["messages"]["HEARTBEAT"] >= 20 and c["refused_estimates"] == {}


def test_a_station_that_hears_only_strangers_stops_after_the_idle_exit(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The idle clock starts with the station: strangers talking all along do not hold it."""

    async def go() -> tuple[dict[str, Any], float]:
        listening: asyncio.Future[str] = asyncio.get_running_loop().create_future()
        t_start = time.monotonic()
        task = asyncio.create_task(
            run_station("udpin:127.0.0.1:0", idle_exit_s=0.5, on_listening=listening.set_result)
        )
        port = int((await asyncio.wait_for(listening, TIMEOUT_S)).rsplit(":", 1)[1])
        own, as_tracker = Codec(7, 191), Codec(1, 191)
        with _socket() as stranger:
            while not task.done() and time.monotonic() - t_start < TIMEOUT_S:
                stranger.sendto(own.encode(heartbeat()), ("127.0.0.1", port))
                stranger.sendto(as_tracker.encode(heartbeat()), ("127.0.0.1", port))
                await asyncio.sleep(0.05)
        outcome: dict[str, Any] = await asyncio.wait_for(task, TIMEOUT_S)
        return outcome, time.monotonic() - t_start

    outcome, up_s = asyncio.run(go())
    c = outcome["counters"]
    assert up_s >= 0.5 and c["estimates"] == 0 and c["heartbeats_sent"] == 0
    assert c["messages"]["HEARTBEAT"] >= 2  # it heard the stranger, and stopped all the same
    assert "station: no datagram from a tracker in 0.5 s since the start, exiting" in (
        capsys.readouterr().err
    )


# -- the options: --tracker and --target ---------------------------------------------------------


async def _run(
    tmp_path: Path, target_id: int | None, batches: list[list[Message]]
) -> dict[str, Any]:
    """run_station with a truth file; ``batches`` sent from one socket as the tracker."""
    listening: asyncio.Future[str] = asyncio.get_running_loop().create_future()
    stop = asyncio.Event()
    task = asyncio.create_task(
        run_station(
            "udpin:127.0.0.1:0",
            csv_path=tmp_path / "e.csv",
            truth_path=tmp_path / "truth.csv",
            target_id=target_id,
            stop=stop,
            on_listening=listening.set_result,
        )
    )
    port = int((await asyncio.wait_for(listening, TIMEOUT_S)).rsplit(":", 1)[1])
    with _socket() as sock:
        msgs = [m for batch in batches for m in batch]
        await asyncio.to_thread(_deliver_in_process, tmp_path / "e.csv", sock, port, msgs)
    stop.set()
    outcome: dict[str, Any] = await asyncio.wait_for(task, TIMEOUT_S)
    return outcome


def _deliver_in_process(csv: Path, sock: socket.socket, port: int, msgs: list[Message]) -> None:
    codec = Codec(1, 191)
    for m in msgs:
        sock.sendto(codec.encode(m), ("127.0.0.1", port))
    deadline = time.monotonic() + TIMEOUT_S
    while len(_csv_rows(csv)) < len(msgs):
        assert time.monotonic() < deadline, "the station did not record every estimate"
        time.sleep(0.01)


def _csv_rows(path: Path) -> list[str]:
    try:
        return path.read_text().splitlines()[1:]
    except FileNotFoundError:
        return []


@pytest.mark.slow
def test_target_option_and_every_target_scored(tmp_path: Path, scenario2: ScenarioConfig) -> None:
    straight = without_maneuver(scenario2, 0.0)
    cfg = straight.model_copy(update={"run": straight.run.model_copy(update={"duration_s": 40.0})})
    record = truth_record(cfg, seed=3)
    write_truth_csv(tmp_path / "truth.csv", record)
    one = truth_estimates(record, target_id=1)[:20]
    two = truth_estimates(record, target_id=2, course_offset_deg=10.0)  # more: the main one
    off = [estimate(target_id=0, time_usec=1_500_000)]  # nothing on a truth time: not scored
    every = asyncio.run(_run(tmp_path, None, [one, two, off]))
    named = asyncio.run(_run(tmp_path, 1, [one, two, off]))
    missing = asyncio.run(_run(tmp_path, 9, [one]))

    assert "score_error" not in every and "score_error" not in named
    assert every["scored"]["target_id"] == 2 and every["scored"]["estimates_scored"] == 40
    (brief,) = every["other_targets"]
    assert brief == {
        "target_id": 1,
        "estimates_scored": 20,
        "estimates_off_truth_times": 0,
        "before_total_s": 1.0,  # no turn in this run: no "after"
    }
    assert every["report"]["convergence"]["before"]["course"]["median_s"] is None  # 10 deg off
    assert named["scored"]["target_id"] == 1 and named["other_targets"] == []
    assert named["report"]["convergence"]["before"]["total"]["median_s"] == 1.0
    assert "no estimates of target 9" in missing["score_error"]


def test_a_bad_tracker_option_is_our_failure(capsys: pytest.CaptureFixture[str]) -> None:
    from mavtrack.sim.station import main

    assert main("udpin:127.0.0.1:0", trackers=["1/191@localhost"]) == 1
    assert main("udpin:127.0.0.1:0", trackers=["1-191"]) == 1
    assert main("udpin:127.0.0.1:0", target_id=-1) == 1
    err = capsys.readouterr().err
    assert "'localhost' is not an IP address" in err and "expected SYSTEM/COMPONENT" in err
    assert "target_id must be a uint32" in err
    args = build_parser().parse_args(
        ["station", "--tracker", "1/191", "--tracker", "2/191@[::1]:5", "--target", "3"]
    )
    assert (args.tracker, args.target) == (["1/191", "2/191@[::1]:5"], 3)
