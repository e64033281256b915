"""The product end to end: three OS processes on loopback UDP, real MAVLink 2 between them.

The UAV, the tracker and the station each write a tlog; pymavlink's own mavlogdump must list
every one of them, and the tracker's must replay to the live estimates bit for bit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pymavlink
import pytest

from mavtrack.config import TrackerConfig
from mavtrack.demo import run_demo
from mavtrack.mavlink.install_dialect import DIALECT_NAME
from mavtrack.replay import replay
from tests.conftest import ROOT
from tests.integration.procs import short_scenario_file
from tests.mavlink.test_tlog import mavlogdump, pymavlink_overlay


def mavlogdump_types(tlog: Path, site: Path) -> Counter[str]:
    env = os.environ | {
        "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)]),
        "PYTHONDONTWRITEBYTECODE": "1",
        "MAVLINK_DIALECT": DIALECT_NAME,
    }
    dump = subprocess.run(
        [*mavlogdump(), "--dialect", DIALECT_NAME, "--format", "json", str(tlog)],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return Counter(
        json.loads(line)["meta"]["type"]
        for line in dump.stdout.splitlines()
        if line.startswith("{")
    )


def test_demo_three_processes(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    assert run_demo(short_scenario_file(tmp_path, 150.0, 100.0), speed=25.0, outdir=out) == 0
    printed = capsys.readouterr().out
    assert "scenario2: 1 run, seed 1" in printed and "latency" in printed
    summary = json.loads((out / "demo.json").read_text())
    assert summary["exit_codes"] == {"sim": 0, "serve": 0, "station": 0}
    lat = summary["latency"]
    assert lat["measurements_sent"] == lat["estimates_received"] == lat["matched"] == 151
    assert 0 < lat["p50_ms"] <= lat["p99_ms"]
    report = summary["report"]
    assert report["convergence"]["before"]["total"]["converged_fraction"] == 1.0
    assert report["maneuver_flags"]["detection_delay_s"]["converged_fraction"] == 1.0
    serve = summary["counters"]["serve"]
    assert serve["estimates_sent"] == 151
    assert set(serve["sources"]["1/1"]["rejected"]) <= {"outlier"}  # nothing else goes wrong
    for name in ("estimates.csv", "truth.csv", "figures/speed.png"):
        assert (out / name).is_file(), name

    # every process's tlog is read by pymavlink's own mavlogdump (dialect installed)
    site = tmp_path / "site"
    pymavlink_overlay(site)
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    subprocess.run([sys.executable, "-m", "mavtrack.mavlink.install_dialect"], env=env, check=True,
                   capture_output=True)  # fmt: skip
    uav = mavlogdump_types(out / "uav.tlog", site)
    assert uav["MAVTRACK_TARGET_MEASUREMENT"] == 151 and uav["GLOBAL_POSITION_INT"] == 751
    assert uav["HEARTBEAT"] >= 2 and uav["GPS_RAW_INT"] == 751
    tracker = mavlogdump_types(out / "tracker.tlog", site)
    assert (
        tracker["MAVTRACK_TARGET_MEASUREMENT"] == 151 and tracker["MAVTRACK_TRACK_ESTIMATE"] == 151
    )
    assert tracker["ADSB_VEHICLE"] == 151
    station = mavlogdump_types(out / "station.tlog", site)
    assert station["MAVTRACK_TRACK_ESTIMATE"] == 151 and station["HEARTBEAT"] >= 1
    assert pymavlink.__file__  # the overlay is of the installed pymavlink

    # the tracker's recording replays to its live estimates, bit for bit
    result = replay(out / "tracker.tlog", TrackerConfig())
    assert result.matches_recording is True and len(result.estimates) == 151


def test_demo_flies_a_recorded_flight(tmp_path: Path) -> None:
    from tests.conftest import SHARED_DATA

    recording = SHARED_DATA / "arduplane-sitl-vtol.tlog"
    if not recording.exists():
        pytest.skip(f"{recording} is absent (shared test data)")
    out = tmp_path / "demo"
    scenario = short_scenario_file(tmp_path, 150.0, 100.0)
    assert run_demo(scenario, speed=25.0, outdir=out, ownship_tlog=recording) == 0
    summary = json.loads((out / "demo.json").read_text())
    assert summary["latency"]["estimates_received"] == 151
    truth = (out / "truth.csv").read_text().splitlines()
    first_fix = next(line for line in truth if line[0].isdigit()).split(",")
    assert abs(float(first_fix[10]) - (-35.36)) < 0.05  # the observer starts where the flight does


def test_demo_runs_the_imm_tracker(tmp_path: Path) -> None:
    """`mavtrack demo --set ...` reaches the tracker process: a four-mode IMM, whose every
    estimate at the station carries four probabilities, and whose recording replays to them."""
    from mavtrack.config import ConfigError, from_overrides
    from mavtrack.mavlink import TlogReader

    tracker_set = ('filter.method="imm"', 'filter.imm.modes=["cv","right","left","maneuver"]')
    out = tmp_path / "demo"
    scenario = short_scenario_file(tmp_path, 150.0, 100.0)
    assert run_demo(scenario, speed=25.0, outdir=out, tracker_set=tracker_set) == 0
    estimates = [
        rec.message
        for rec in TlogReader(out / "station.tlog")
        if rec.message.get_type() == "MAVTRACK_TRACK_ESTIMATE"
    ]
    assert len(estimates) == 151
    probs = np.array([m.mode_probability for m in estimates[1:]])  # [0]: initiating, no modes
    assert np.isfinite(probs).all()
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, rtol=1e-5)
    result = replay(out / "tracker.tlog", from_overrides(TrackerConfig, tracker_set))
    assert result.matches_recording is True  # the paper's filter would not replay to these
    with pytest.raises(ConfigError, match=r"filter\.method"):
        run_demo(scenario, speed=25.0, outdir=out, tracker_set=('filter.method="kalman"',))


def test_demo_runs_the_vsimm_tracker_and_reports_its_switches(tmp_path: Path) -> None:
    """The variable-structure IMM live: three processes, the turn switches its model group on
    and the straight leg after it off again; the switches are counted by the tracker, the
    station sees one-hot probabilities while the straight model runs alone, and the tracker's
    recording replays to the same estimates."""
    from mavtrack.config import from_overrides
    from mavtrack.mavlink import TlogReader

    tracker_set = ('filter.method="vsimm"',)
    out = tmp_path / "demo"
    scenario = short_scenario_file(tmp_path, 200.0, 100.0)
    assert run_demo(scenario, speed=25.0, outdir=out, tracker_set=tracker_set) == 0
    summary = json.loads((out / "demo.json").read_text())
    lifecycle = summary["counters"]["serve"]["lifecycle"]
    assert lifecycle.get("maneuver_group_on", 0) >= 1
    assert lifecycle.get("maneuver_group_off", 0) >= 1
    estimates = [
        rec.message
        for rec in TlogReader(out / "station.tlog")
        if rec.message.get_type() == "MAVTRACK_TRACK_ESTIMATE"
    ]
    assert len(estimates) == 201
    probs = np.array([m.mode_probability[:3] for m in estimates[1:]])
    straight_alone = (probs == [1.0, 0.0, 0.0]).all(axis=1)
    assert straight_alone[:90].all()  # before the turn at 100 s: the straight model alone
    assert not straight_alone[100:140].all()  # the group ran in or after the turn
    assert straight_alone[-10:].all()  # and is off again on the straight leg after it
    result = replay(out / "tracker.tlog", from_overrides(TrackerConfig, tracker_set))
    assert result.matches_recording is True
