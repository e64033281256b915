"""Each standard input through the three real processes: ``mavtrack sim --sensor-messages
FORM`` -> ``mavtrack serve`` -> ``mavtrack station --truth`` over UDP (real MAVLink 2 packets
on loopback), then ``mavtrack replay`` of the tlog the sim recorded: the live track and the
replayed one both follow the target, and the station's convergence (Table 2's criteria) is
printed beside the project message's on the same truth.

Scenario 2 shortened (200 s, the turn at 150 s) for the forms that carry any range; 300 m
away (within DISTANCE_SENSOR's 655 m, and where the configured ADS-B accuracy is about the
reading's) for the rangefinder and ADS-B.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mavtrack.sim.station.scoring import NEAR_S
from tests.integration.procs import SHORT_DURATION_S, Group, before

SPEED = 25.0
NEAR = ["--set", "target.initial_range_m=300", "--set", "target.speed_mps=2",
        "--set", "observer.speed_mps=1"]  # fmt: skip
# ADS-B's tslc puts its fix 0.5 s before receipt on the receiver's clock, which runs at the
# vehicle's rate only in real time: at --speed 1, over 30 s
ADSB_S = 30.0
REAL_TIME = ["--speed", "1", "--set", f"run.duration_s={ADSB_S:g}",
             "--set", "target.maneuver.start_s=25"]  # fmt: skip

SHORT_30 = ["--set", f"run.duration_s={ADSB_S:g}", "--set", "target.maneuver.start_s=25"]
FORMS = {  # form[:variant]: (sim arguments, serve --set values)
    "mavtrack": ([], []),
    "mavtrack:near": (NEAR, []),  # the same truth as the rangefinder's
    "mavtrack:near30": ([*NEAR, *SHORT_30], []),  # the same truth as ADS-B's
    "camera_tracking_geo": ([], []),
    "landing_target": ([], []),
    "gimbal_landing_target": ([], ["inputs.landing_target_camera=gimbal"]),
    "gimbal_distance_sensor": (NEAR, ["inputs.gimbal_rangefinder_id=0"]),
    "adsb": ([*NEAR, *REAL_TIME],
             ["inputs.adsb_horizontal_sigma_m=10", "inputs.adsb_geometric_altitude_sigma_m=10"]),
}  # fmt: skip


def rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def wait_for_row(path: Path, time_usec: int, deadline_s: float) -> None:
    """Until the station has written an estimate of the last reading (each row is flushed)."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        # within the station's NEAR_S: inputs placed by the receiver's clock come a little off
        if any(int(r["time_usec"]) >= time_usec - NEAR_S * 1e6 for r in rows(path)):
            return
        time.sleep(0.05)  # polling a file for the event, not waiting for traffic to settle
    raise AssertionError(f"no estimate at {time_usec} us in {path} within {deadline_s} s")


def run(tmp_path: Path, form: str) -> dict:
    sim_args, sets = FORMS[form]
    out = tmp_path / form.replace(":", "_")
    out.mkdir()
    with Group(out) as group:
        station = group.station("station", 0, "--truth", str(out / "truth.csv"))
        serve = group.serve("serve", 0, station.wait_for_port(), *sets)
        sim = group.sim("uav", serve.wait_for_port(), SPEED, 1,
                        "--sensor-messages", form.split(":")[0], *sim_args)  # fmt: skip
        duration_s = ADSB_S if form in ("adsb", "mavtrack:near30") else SHORT_DURATION_S
        assert sim.wait(duration_s + 60.0) == 0, sim.stderr()
        # the last reading's estimate (ADS-B's last report comes 0.5 s after the last fix,
        # stale by then: the one before it)
        last_usec = round((duration_s - (1.0 if form == "adsb" else 0.0)) * 1e6)
        wait_for_row(out / "station.csv", last_usec, 30.0)
        assert serve.stop() == 0, serve.stderr()
        assert station.stop(timeout_s=60.0) == 0, station.stderr()
        for p in (sim, serve, station):
            assert "Traceback" not in p.stderr(), p.stderr()
        live = {
            "serve": serve.counters(),
            "station": json.loads((out / "station.json").read_text()),
        }
    replayed = out / "replay.json"
    cmd = [
        sys.executable,
        "-m",
        "mavtrack",
        "replay",
        str(out / "uav.tlog"),
        "--json",
        str(replayed),
    ]
    if sets:
        cmd += ["--config", "config/tracker.toml"] + [a for s in sets for a in ("--set", s)]
    done = subprocess.run(
        cmd, capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[2]
    )
    assert done.returncode == 0, done.stderr
    live["replay"] = json.loads(replayed.read_text())
    return live


@pytest.mark.parametrize("form", list(FORMS))
def test_each_standard_input_tracks_live_and_in_replay(tmp_path: Path, form: str) -> None:
    r = run(tmp_path, form)
    serve, station, replay = r["serve"], r["station"], r["replay"]
    src = serve["sources"]["1/1"]
    assert src["received"] == src["fused"] + sum(src["rejected"].values()) + sum(
        src["ignored"].values()
    )
    # ADS-B's first report is placed 0.5 s before its receipt, at the first fix's time give or
    # take the receiver's clock, and its last comes 0.5 s after the last fix: stale
    edges = {"ownship_fix_stale", "ownship_before_history"}
    assert set(src["rejected"]) <= {"outlier", *edges}, src["rejected"]
    assert all(src["rejected"].get(k, 0) <= (form == "adsb") for k in edges), src["rejected"]
    assert serve["lifecycle"].get("estimate_build_errors", 0) == 0
    readings = int(ADSB_S if form in ("adsb", "mavtrack:near30") else SHORT_DURATION_S) + 1
    n = readings - sum(src["rejected"].get(k, 0) for k in edges)  # 1 Hz, but ADS-B's edges
    assert serve["estimates_sent"] >= n  # every reading an estimate (and coasting ones)
    conv = before(station)
    print(f"{form}: live estimates {serve['estimates_sent']}, converged before the turn: {conv}")
    # Table 2's criteria (course, speed, elevation) met on the straight leg
    assert conv["converged_fraction"] == 1.0 and conv["median_s"] is not None, conv
    print(f"{form}: replay of the sim's tlog: {replay['messages_by_type']}, "
          f"{len(replay['estimates'])} estimates")  # fmt: skip
    rsrc = replay["counters"]["sources"]["1/1"]
    assert set(rsrc["rejected"]) <= {"outlier", *edges}, rsrc["rejected"]
    assert all(rsrc["rejected"].get(k, 0) <= (form == "adsb") for k in edges), rsrc["rejected"]
    assert len(replay["estimates"]) >= readings - sum(rsrc["rejected"].get(k, 0) for k in edges)
