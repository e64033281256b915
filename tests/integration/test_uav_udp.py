"""The simulated UAV over real UDP on loopback: every packet, paced, logged, and stopped cleanly."""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.mavlink import MAVLINK2_MAGIC, Codec, TlogReader, TlogWriter
from mavtrack.service.udp import UdpLink
from mavtrack.sim import uav as sim_uav
from mavtrack.sim.truth_csv import read_truth_csv
from mavtrack.sim.uav import run_uav
from mavtrack.sim.uav_plan import GLOBAL_POSITION_INT, HEARTBEAT, UavPlan, plan

ROOT = Path(__file__).resolve().parents[2]
SPEED = 100.0


def short_scenario(cfg: ScenarioConfig, duration_s: float = 20.0) -> ScenarioConfig:
    """The scenario cut to ``duration_s``, its turn moved to the middle (it must start before
    the end)."""
    maneuver = cfg.target.maneuver
    assert maneuver is not None
    target = cfg.target.model_copy(
        update={"maneuver": maneuver.model_copy(update={"start_s": duration_s / 2})}
    )
    run = cfg.run.model_copy(update={"duration_s": duration_s})
    return cfg.model_copy(update={"run": run, "target": target})


async def receive_until_quiet(
    link: UdpLink, done: asyncio.Event, arrivals: list[tuple[float, bytes]]
) -> None:
    """Collect datagrams (with their loop-clock arrival) until ``done`` and the queue is dry."""
    loop = asyncio.get_running_loop()
    while True:
        try:
            data, _ = await asyncio.wait_for(link.recv(), timeout=0.2)
        except TimeoutError:
            if done.is_set():
                return
            continue
        arrivals.append((loop.time(), data))


async def fly_and_receive(
    p: UavPlan, speed: float, **kwargs: Any
) -> tuple[dict[str, Any], list[tuple[float, bytes]]]:
    receiver = await UdpLink.open("udpin:127.0.0.1:0")
    port = receiver.local_address[1]
    arrivals: list[tuple[float, bytes]] = []
    done = asyncio.Event()
    try:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(receive_until_quiet(receiver, done, arrivals))
            counters = await run_uav(p, f"udpout:127.0.0.1:{port}", speed, **kwargs)
            done.set()
    finally:
        receiver.close()
    return counters, arrivals


def test_every_planned_packet_arrives_paced_and_logged(
    tmp_path: Path, scenario2: ScenarioConfig
) -> None:
    cfg = short_scenario(scenario2)
    p = plan(cfg, seed=3)
    tlog, truth_csv = tmp_path / "uav.tlog", tmp_path / "out" / "truth.csv"
    wall_before_us = time.time_ns() // 1000
    counters, arrivals = asyncio.run(
        fly_and_receive(p, SPEED, tlog_path=tlog, truth_path=truth_csv, system_id=7)
    )
    wall_after_us = time.time_ns() // 1000

    # every datagram is exactly one MAVLink 2 packet from us
    codec = Codec(0, 0)
    frames = []
    for _, data in arrivals:
        assert data[0] == MAVLINK2_MAGIC
        result = codec.decode(data)
        assert len(result.frames) == 1 and result.rejected.frames == 0
        assert len(result.frames[0].raw) == len(data)
        frames.append(result.frames[0])
    assert {(f.system_id, f.component_id) for f in frames} == {(7, 1)}
    # consecutive sequence numbers: nothing lost or reordered on the way
    assert [f.sequence for f in frames] == [i % 256 for i in range(len(frames))]

    received = Counter(f.name for f in frames)
    heartbeats = received.pop(HEARTBEAT)
    assert dict(received) == p.counts()  # every planned message, by type
    assert p.counts()[GLOBAL_POSITION_INT] == 101 and sum(p.counts().values()) == 223
    assert heartbeats >= 2  # one at the start, one after the last event
    assert counters["messages_sent"] == {**p.counts(), HEARTBEAT: heartbeats}
    assert counters["datagrams_sent"] == len(arrivals)
    assert counters["send_errors"] == 0 and counters["send_without_peer"] == 0
    assert counters["events_sent"] == counters["events_planned"] == len(p.events)
    assert counters["stopped"] is False
    assert counters["sim_duration_s"] == 20.0

    # pacing: sim time t leaves no earlier than t / speed after the first (t = 0) packet
    first = arrivals[0][0]
    times = [t for t, _ in p.events]
    event_arrivals = [a for (a, _), f in zip(arrivals, frames, strict=True) if f.name != HEARTBEAT]
    lead_s = [t / SPEED - (a - first) for t, a in zip(times, event_arrivals, strict=True)]
    assert max(lead_s) < 0.01
    ideal_s = cfg.run.duration_s / SPEED
    assert counters["wall_duration_s"] >= 0.8 * ideal_s
    assert event_arrivals[-1] - first >= 0.8 * ideal_s

    # the tlog holds the same packets, stamped with the wall clock during the run
    reader = TlogReader(tlog)
    records = list(reader)
    assert reader.defect is None and len(records) == len(arrivals) == counters["tlog_records"]
    assert [r.raw for r in records] == [data for _, data in arrivals]
    stamps = [r.timestamp_usec for r in records]
    assert stamps == sorted(stamps)
    assert wall_before_us <= stamps[0] and stamps[-1] <= wall_after_us

    truth = read_truth_csv(truth_csv)
    assert truth.seed == 3 and truth.scenario == cfg
    np.testing.assert_array_equal(truth.times_s, np.arange(21.0))
    np.testing.assert_array_equal(truth.target_enu_m, p.truth.target_enu_m)


def test_heartbeat_keeps_wall_time_during_a_slow_flight(scenario2: ScenarioConfig) -> None:
    p = plan(short_scenario(scenario2, 2.0), seed=1)  # 2 s of sim time at speed 2: 1 s wall
    counters, arrivals = asyncio.run(fly_and_receive(p, 2.0, heartbeat_interval_s=0.25))
    codec = Codec(0, 0)
    beats = [a for a, data in arrivals if codec.decode(data).frames[0].name == HEARTBEAT]
    # at 0, 0.25, 0.5, 0.75, 1.0 (maybe) and the final one
    assert 5 <= len(beats) <= 6
    gaps = np.diff(beats[:4])
    np.testing.assert_allclose(gaps, 0.25, atol=0.05)
    assert counters["wall_duration_s"] == pytest.approx(1.0, abs=0.2)


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, math.inf])
def test_speed_must_be_positive_and_nothing_is_written(
    tmp_path: Path, scenario2: ScenarioConfig, speed: float
) -> None:
    p = plan(short_scenario(scenario2, 2.0), seed=1)
    truth_csv = tmp_path / "truth.csv"
    with pytest.raises(ValueError, match="speed"):
        asyncio.run(run_uav(p, "udpout:127.0.0.1:9", speed, truth_path=truth_csv))
    assert not truth_csv.exists()
    with pytest.raises(ValueError, match="speed"):
        sim_uav.main(scenario2, "udpout:127.0.0.1:9", speed, 1, None, truth_csv)


def test_stop_ends_the_run_cleanly(tmp_path: Path, scenario2: ScenarioConfig) -> None:
    p = plan(scenario2, seed=1)  # 600 s at speed 10 would take a minute
    tlog = tmp_path / "uav.tlog"

    async def go() -> tuple[dict[str, Any], list[tuple[float, bytes]]]:
        stop = asyncio.Event()
        asyncio.get_running_loop().call_later(0.3, stop.set)
        return await fly_and_receive(p, 10.0, tlog_path=tlog, stop=stop)

    started = time.monotonic()
    counters, arrivals = asyncio.run(go())
    assert time.monotonic() - started < 3.0
    assert counters["stopped"] is True
    assert 0 < counters["events_sent"] < counters["events_planned"]
    assert counters["sim_duration_s"] == pytest.approx(3.0, abs=0.5)
    codec = Codec(0, 0)
    assert codec.decode(arrivals[-1][1]).frames[0].name == HEARTBEAT  # the final heartbeat
    records = list(reader := TlogReader(tlog))
    assert reader.defect is None and len(records) == counters["datagrams_sent"] == len(arrivals)


def test_cancellation_closes_the_tlog(
    tmp_path: Path, scenario2: ScenarioConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    writers: list[TlogWriter] = []

    class Recording(TlogWriter):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            writers.append(self)

    monkeypatch.setattr(sim_uav, "TlogWriter", Recording)
    p = plan(scenario2, seed=1)
    tlog = tmp_path / "uav.tlog"

    async def go() -> None:
        task = asyncio.create_task(run_uav(p, "udpout:127.0.0.1:9", 10.0, tlog_path=tlog))
        await asyncio.sleep(0.3)
        assert not task.done()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(go())
    (writer,) = writers
    assert writer.closed and writer.records_written > 10
    records = list(reader := TlogReader(tlog))
    assert reader.defect is None and len(records) == writer.records_written


def test_main_prints_one_json_line(
    tmp_path: Path, scenario2: ScenarioConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        port = sink.getsockname()[1]
        rc = sim_uav.main(
            short_scenario(scenario2, 5.0),
            f"udpout:127.0.0.1:{port}",
            100.0,
            2,
            tmp_path / "a.tlog",
            tmp_path / "t.csv",
        )
    assert rc == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1
    report = json.loads(lines[0])
    assert report["process"] == "uav"
    assert report["counters"]["stopped"] is False
    assert (
        report["counters"]["events_sent"] == 26 * 2 + 6
    )  # 5 s: 26 fixes (each twice), 6 measurements
    assert len(list(TlogReader(tmp_path / "a.tlog"))) == report["counters"]["datagrams_sent"]


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_the_process_cleanly(tmp_path: Path, sig: signal.Signals) -> None:
    tlog = tmp_path / "uav.tlog"
    script = (
        "import sys; from mavtrack.config import load_scenario; from mavtrack.sim.uav import main; "
        "sys.exit(main(load_scenario(sys.argv[1]), sys.argv[2], 1.0, 1, sys.argv[3], None))"
    )
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        sink.settimeout(20.0)
        port = sink.getsockname()[1]
        proc = subprocess.Popen(
            [
                sys.executable,
                "-c",
                script,
                str(ROOT / "config" / "scenario2.toml"),
                f"udpout:127.0.0.1:{port}",
                str(tlog),
            ],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            sink.recv(2048)  # flying: the handlers are installed before the first send
            time.sleep(0.3)
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == 0, err
    assert err == ""
    (line,) = out.splitlines()
    counters = json.loads(line)["counters"]
    assert counters["stopped"] is True
    assert 0 < counters["events_sent"] < counters["events_planned"] == 6603
    records = list(reader := TlogReader(tlog))
    assert reader.defect is None and len(records) == counters["datagrams_sent"]
