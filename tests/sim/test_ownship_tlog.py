"""The observer's path from a recorded flight: read, interpolated, a scenario flown on it.

The shared ArduPlane SITL log (another autopilot, MAVLink 1, gaps and out-of-order fixes) is the
real recording; small logs written here exercise what a recording can hold.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v10 import ardupilotmega as apm_v1
from pymavlink.dialects.v20 import ardupilotmega as apm_v2

from mavtrack.cli import main
from mavtrack.config import ScenarioConfig, TrackerConfig
from mavtrack.evaluation.report import to_json
from mavtrack.geodesy import enu_rotation, enu_to_ecef, enu_to_geodetic, geodetic_to_ecef
from mavtrack.mavlink import TARGET_MEASUREMENT, Codec, TlogWriter
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.sim.ownship_tlog import OwnshipRecording, read_ownship_tlog
from mavtrack.sim.station import Station, score
from mavtrack.sim.uav_plan import GLOBAL_POSITION_INT, UavPlan, plan
from tests.conftest import ROOT
from tests.test_foreign_tlog import SHARED_TLOG, T0_USEC, needs_shared_tlog

ARDUPILOT_HOME = (-35.363261, 149.165230, 584.0)


def short(cfg: ScenarioConfig, duration_s: float = 150.0, maneuver_s: float = 100.0):
    """The scenario shortened to fit the recording (208 s), its turn moved up."""
    assert cfg.target.maneuver is not None
    target = cfg.target.model_copy(
        update={"maneuver": cfg.target.maneuver.model_copy(update={"start_s": maneuver_s})}
    )
    run = cfg.run.model_copy(update={"duration_s": duration_s})
    return cfg.model_copy(update={"run": run, "target": target})


@pytest.fixture(scope="module")
def recording() -> OwnshipRecording:
    if not SHARED_TLOG.is_file():
        pytest.skip(f"{SHARED_TLOG} is absent (the shared test data sits beside the repository)")
    return read_ownship_tlog(SHARED_TLOG)


def fixes_log(path: Path, rows: list[tuple[int, float, float, float, float, float]]) -> Path:
    """A tlog of GLOBAL_POSITION_INT (time_boot_ms, lat, lon, alt_m, vn, ve), v1 and v2 mixed,
    with another autopilot's messages between them."""
    v1 = apm_v1.MAVLink(None, srcSystem=1, srcComponent=1)
    v2 = apm_v2.MAVLink(None, srcSystem=1, srcComponent=1)
    with TlogWriter(path) as log:
        for k, (ms, lat, lon, alt_m, vn, ve) in enumerate(rows):
            mav, dialect = (v1, apm_v1) if k % 2 else (v2, apm_v2)
            gpi = dialect.MAVLink_global_position_int_message(
                ms, round(lat * 1e7), round(lon * 1e7), round(alt_m * 1e3), 0,
                round(vn * 100), round(ve * 100), 0, 0,
            )  # fmt: skip
            log.write(T0_USEC + 1000 * k, bytes(gpi.pack(mav)))
            ahrs2 = dialect.MAVLink_ahrs2_message(0.0, 0.0, 0.0, alt_m, 0, 0)
            log.write(T0_USEC + 1000 * k + 1, bytes(ahrs2.pack(mav)))
    return path


def straight_rows(n: int, dt_ms: int, vn: float, ve: float, t0_ms: int = 10_000) -> list:
    """Fixes of a level flight at a constant ENU velocity from ArduPilot's home."""
    t = np.arange(n) * dt_ms / 1e3
    enu = np.stack([ve * t, vn * t, np.zeros(n)], axis=-1)
    geo = enu_to_geodetic(enu, *ARDUPILOT_HOME)
    return [
        (t0_ms + k * dt_ms, geo.lat_deg[k], geo.lon_deg[k], geo.alt_m[k], vn, ve) for k in range(n)
    ]


# --- reading ---------------------------------------------------------------------------------


def test_reads_the_arduplane_flight(recording: OwnshipRecording) -> None:
    c = recording.counts
    assert (recording.system_id, recording.component_id) == (1, 1)
    assert c["fixes_read"] == c["fixes_used"] == 807  # pymavlink counts 807 too
    assert c["out_of_order"] == 1 and c["duplicate_time"] == 0 and c["no_position"] == 0
    assert np.all(np.diff(recording.boot_s) > 0)
    # the earliest fix by the autopilot's clock (the log holds a late batch out of order)
    assert recording.boot_s[0] == 608.582
    o = recording.origin
    assert (o.latitude_deg, o.longitude_deg, o.altitude_m) == (-35.3629904, 149.1649392, 587.85)
    assert recording.span_s == pytest.approx(208.412)
    gaps = recording.gaps(2.0)  # what the tracker would refuse to interpolate across
    assert [round(g, 3) for _, g in gaps] == [3.198, 3.358, 2.163]
    pos, vel = recording.fixes_enu()
    assert np.array_equal(pos[0], [0.0, 0.0, 0.0])
    assert np.hypot(vel[:, 0], vel[:, 1]).max() == pytest.approx(27.77, abs=0.01)


def test_what_a_recording_holds_is_sorted_out_and_counted(tmp_path: Path) -> None:
    rows = straight_rows(6, 250, vn=10.0, ve=0.0, t0_ms=100_000)
    lat, lon, alt = rows[0][1:4]
    messy = [
        (5000, 0.0, 0.0, 0.0, 0.0, 0.0),  # before the EKF has a position
        rows[0], rows[2], rows[1],  # out of order
        rows[3], (rows[3][0], lat, lon, alt, 9.0, 9.0),  # a repeated time: the first is kept
        rows[4], rows[5],
        (1000, lat, lon, alt, 0.0, 0.0),  # a reboot: the boot clock starts again
        (1250, lat, lon, alt, 0.0, 0.0),
    ]  # fmt: skip
    path = fixes_log(tmp_path / "messy.tlog", messy)
    with path.open("ab") as f:  # and another vehicle, with more fixes than ours
        v2 = apm_v2.MAVLink(None, srcSystem=9, srcComponent=1)
        for k in range(12):
            gpi = apm_v2.MAVLink_global_position_int_message(k, 1, 1, 0, 0, 0, 0, 0, 0)
            f.write(struct.pack(">Q", T0_USEC + 99_000 + k) + bytes(gpi.pack(v2)))
        f.write(b"\x00junk between records\x00")
    rec = read_ownship_tlog(path, system_id=1)
    assert rec.counts == rec.counts | {
        "fixes_read": len(messy) + 12,
        "other_sources": 12,
        "after_reboot": 2,
        "no_position": 1,
        "out_of_order": 1,
        "duplicate_time": 1,
        "fixes_used": 6,
    }
    assert rec.boot_s.tolist() == [r[0] / 1e3 for r in rows]
    assert rec.vel_ned_mps[3].tolist() == [10.0, 0.0, 0.0]
    assert rec.origin.latitude_deg == pytest.approx(lat, abs=1e-7)
    # without system_id, the sender with the most fixes is taken
    assert read_ownship_tlog(path).system_id == 9
    with pytest.raises(ValueError, match="no GLOBAL_POSITION_INT from system 4"):
        read_ownship_tlog(path, system_id=4)
    with pytest.raises(ValueError, match="1 usable GLOBAL_POSITION_INT"):
        read_ownship_tlog(fixes_log(tmp_path / "one.tlog", rows[:1]))


# --- interpolating ---------------------------------------------------------------------------


def test_straight_flight_is_interpolated_exactly(tmp_path: Path) -> None:
    rows = straight_rows(20, 700, vn=18.0, ve=-11.0)  # 0.7 s apart, some at odd times
    rec = read_ownship_tlog(fixes_log(tmp_path / "straight.tlog", rows))
    t = np.linspace(0.0, rec.span_s, 97)
    own = rec.trajectory(t)
    # at constant velocity the cubic Hermite interpolant is the straight line itself; what is
    # left is the recording's rounding (1e-7 deg, 1 mm)
    expected = np.stack([-11.0 * t, 18.0 * t, np.zeros_like(t)], axis=-1)
    assert np.abs(own.position_enu_m - expected).max() < 0.02
    assert np.abs(own.velocity_enu_mps - [-11.0, 18.0, 0.0]).max() < 0.03  # 1 cm in 0.7 s


def test_a_turn_is_followed_between_fixes(tmp_path: Path) -> None:
    """A 25 m/s circle of 150 m radius (4.2 m/s^2) with fixes 0.25 s apart and one 3 s gap."""
    radius_m, speed_mps = 150.0, 25.0
    w = speed_mps / radius_m
    t_fix = np.r_[np.arange(0.0, 10.0, 0.25), np.arange(13.0, 20.0, 0.25)]
    angle = w * t_fix
    enu = np.stack([radius_m * np.sin(angle), radius_m * np.cos(angle) - radius_m, 0 * t_fix], -1)
    geo = enu_to_geodetic(enu, *ARDUPILOT_HOME)
    vn, ve = -speed_mps * np.sin(angle), speed_mps * np.cos(angle)
    rows = [
        (10_000 + round(1e3 * tk), geo.lat_deg[k], geo.lon_deg[k], geo.alt_m[k], vn[k], ve[k])
        for k, tk in enumerate(t_fix)
    ]
    rec = read_ownship_tlog(fixes_log(tmp_path / "circle.tlog", rows))
    assert rec.gaps(2.0) == [(pytest.approx(9.75), pytest.approx(3.25))]
    t = np.arange(0.0, rec.span_s, 0.1)
    own = rec.trajectory(t)
    a = w * t
    truth = np.stack([radius_m * np.sin(a), radius_m * np.cos(a) - radius_m, 0 * t], -1)
    err = np.linalg.norm(own.position_enu_m - truth, axis=1)
    in_gap = (t > 9.75) & (t < 13.0)
    assert err[~in_gap].max() < 0.02  # the recording's rounding (a chord: 3 cm mid-interval)
    assert err[in_gap].max() < 0.1  # across 3.25 s of the turn (a chord: 5.4 m off)
    with pytest.raises(ValueError, match=r"no GLOBAL_POSITION_INT for 3\.\d s from 9\.\d s"):
        rec.trajectory(t, max_gap_s=3.0)
    assert rec.trajectory(t[t < 9.0], max_gap_s=3.0).times_s.size == 90  # ends before the gap
    with pytest.raises(ValueError, match=r"covers 0 to 19\.\d s .* asked for 0\.0 to 30\.0 s"):
        rec.trajectory(np.array([0.0, 30.0]))


# --- flying a scenario on it -----------------------------------------------------------------


@pytest.fixture(scope="module")
def recorded_plan(recording: OwnshipRecording, scenario2: ScenarioConfig) -> UavPlan:
    return plan(short(scenario2), seed=1, ownship=recording)


def test_the_recording_is_the_observer(recording, recorded_plan: UavPlan, scenario2) -> None:
    p = recorded_plan
    assert p.truth.scenario.origin == recording.origin  # replaces [origin]
    assert p.counts()[GLOBAL_POSITION_INT] == 751 and p.counts()[TARGET_MEASUREMENT] == 151
    # the observer's truth and the fixes sent: the recording, at 1 Hz and at 5 Hz
    rec_t = recording.times_s
    fixes = [m for _, m in p.events if m.get_type() == GLOBAL_POSITION_INT]
    t_fix = np.array([m.time_boot_ms for m in fixes]) / 1e3
    sent_lat = np.array([m.lat for m in fixes]) / 1e7
    sent_lon = np.array([m.lon for m in fixes]) / 1e7
    # an independent reference: straight lines between the recorded fixes, where they are
    # close (across the 3.4 s gap at 102 s the vehicle turns 70 deg: the interpolant is a
    # curve 11 m from the chord there)
    close = between_close_fixes(recording, t_fix)
    ref_lat = np.interp(t_fix, rec_t, recording.lat_deg)
    ref_lon = np.interp(t_fix, rec_t, recording.lon_deg)
    metres = np.hypot((sent_lat - ref_lat) * 111_000, (sent_lon - ref_lon) * 91_000)[close]
    assert close.sum() > 700 and np.median(metres) < 0.05 and metres.max() < 1.0
    sent_vn = np.array([m.vx for m in fixes]) / 100
    ref_vn = np.interp(t_fix, rec_t, recording.vel_ned_mps[:, 0])
    assert np.percentile(np.abs(sent_vn - ref_vn)[close], 90) < 0.5
    obs_geo = enu_to_geodetic(p.truth.observer_enu_m, *_origin(p))
    assert np.allclose(obs_geo.lat_deg, np.interp(p.truth.times_s, rec_t, recording.lat_deg),
                       atol=1e-5)  # fmt: skip
    # the target starts where the scenario says, from the recording's first fix
    assert np.allclose(p.truth.target_enu_m[0], [0.0, 3000.0, 0.0])
    # the same seed as without a recording: the same noise, another observer
    synthetic = plan(short(scenario2), seed=1)
    assert not np.allclose(synthetic.truth.observer_enu_m, p.truth.observer_enu_m, atol=100.0)


def between_close_fixes(recording: OwnshipRecording, times_s: np.ndarray) -> np.ndarray:
    """True at the times whose recorded fixes on either side are at most 1 s apart."""
    rec_t = recording.times_s
    i = np.clip(np.searchsorted(rec_t, times_s, side="right") - 1, 0, rec_t.size - 2)
    return np.asarray(rec_t[i + 1] - rec_t[i] <= 1.0)


def _origin(p: UavPlan) -> tuple[float, float, float]:
    o = p.truth.scenario.origin
    return o.latitude_deg, o.longitude_deg, o.altitude_m


def test_measurements_are_what_a_sensor_on_the_recorded_vehicle_sees(
    recording: OwnshipRecording, recorded_plan: UavPlan
) -> None:
    """Residuals against geometry computed another way (the recording interpolated linearly
    where its fixes are close, target and observer through ECEF) are the sensor's noise:
    N(0, sigma) in every component."""
    p = recorded_plan
    t = p.truth.times_s
    rec_t = recording.times_s
    lat, lon = np.interp(t, rec_t, recording.lat_deg), np.interp(t, rec_t, recording.lon_deg)
    observer_ecef = geodetic_to_ecef(lat, lon, np.interp(t, rec_t, recording.alt_m))
    target_ecef = enu_to_ecef(p.truth.target_enu_m, *_origin(p))
    # target minus observer in the observer's own level frame (its north, its vertical)
    rel = np.einsum("tij,tj->ti", enu_rotation(lat, lon), target_ecef - observer_ecef)
    horizontal = np.hypot(rel[:, 0], rel[:, 1])
    geometry = np.stack(
        [np.linalg.norm(rel, axis=1), np.arctan2(rel[:, 0], rel[:, 1]),
         np.arctan2(rel[:, 2], horizontal)], axis=-1,
    )  # fmt: skip
    z = np.array(
        [[m.range_m, m.bearing_rad, m.elevation_rad] for _, m in p.events
         if m.get_type() == TARGET_MEASUREMENT]
    )  # fmt: skip
    sigmas = np.array([10.0, np.radians(0.33), np.radians(0.33)])
    diff = z - geometry
    diff[:, 1] = (diff[:, 1] + np.pi) % (2 * np.pi) - np.pi
    resid = (diff / sigmas)[between_close_fixes(recording, t)]
    assert resid.shape[0] > 140
    assert np.all(np.abs(resid.mean(axis=0)) < 0.3), resid.mean(axis=0)
    assert np.all(np.abs(resid.std(axis=0) - 1.0) < 0.2), resid.std(axis=0)


def test_the_tracker_converges_with_the_recorded_observer_path(recorded_plan: UavPlan) -> None:
    """The plan through the tracker's own pipeline and the station's scoring, sans-IO."""
    uav, tracker = Codec(1, 1), Codec(1, 191)
    pipeline, station = TrackerPipeline(TrackerConfig()), Station()
    for t, message in recorded_plan.events:
        (frame,) = uav.decode(uav.encode(message)).frames
        for out in pipeline.handle(frame).messages:
            station.receive(tracker.encode(out), round(t * 1e6))
    source = pipeline.counters()["sources"]["1/1"]
    assert set(source["rejected"]) <= {"outlier"}  # no ownship refusal anywhere
    assert len(station.estimates) == 151  # an estimate for every measurement
    report = to_json(score(station.estimates, recorded_plan.truth))
    before = report["convergence"]["before"]["total"]
    assert before["converged_fraction"] == 1.0 and before["median_s"] <= 20.0
    assert report["rmse"]["mean"]["before"]["position_m"] < 30.0


def test_refuses_a_scenario_longer_than_the_recording(recording, scenario2) -> None:
    with pytest.raises(ValueError, match=r"covers 0 to 208.4 s .* --set run.duration_s"):
        plan(scenario2, seed=1, ownship=recording)  # 600 s
    with pytest.raises(ValueError, match=r"no GLOBAL_POSITION_INT for 3.2 s from 11.0 s"):
        plan(short(scenario2), seed=1, ownship=recording, max_ownship_gap_s=2.0)


@needs_shared_tlog
def test_sim_command_flies_the_recording(capsys) -> None:
    args = ["sim", "--scenario", str(ROOT / "config" / "scenario2.toml"),
            "--out", "udpout:127.0.0.1:9", "--speed", "1000", "--ownship-tlog", str(SHARED_TLOG),
            "--set", "run.duration_s=20", "--set", "target.maneuver.start_s=10"]  # fmt: skip
    assert main(args) == 0
    captured = capsys.readouterr()
    counters = json.loads(captured.out.splitlines()[-1])["counters"]
    assert counters["messages_sent"][GLOBAL_POSITION_INT] == 101
    assert counters["ownship_recording"]["source"] == "1/1"
    assert counters["ownship_recording"]["fixes_used"] == 807
    assert "observer path:" in captured.err and "807 GLOBAL_POSITION_INT fixes" in captured.err
    assert main([*args[:-4]]) == 2  # 600 s: does not fit in 208 s
    assert "covers 0 to 208.4 s" in capsys.readouterr().err


def test_a_device_or_a_directory_is_refused_before_it_is_read(tmp_path) -> None:
    """`mavtrack sim --ownship-tlog /dev/zero` read for ever; a directory raised IsADirectory."""
    import pytest

    from mavtrack.sim.ownship_tlog import read_ownship_tlog

    for path in ("/dev/zero", str(tmp_path)):
        with pytest.raises(ValueError, match="not a regular file"):
            read_ownship_tlog(path)
    with pytest.raises(ValueError, match="no such file"):
        read_ownship_tlog(tmp_path / "absent.tlog")
