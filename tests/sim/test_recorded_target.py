"""A target flying a recorded flight (``target.recording``): placement, interpolation, maneuvers.

Small tlogs written here from a known flight (a Mover: a turn, a speed change, a climb) are the
recordings; one test flies the shared ArduPlane SITL log, where it is present.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from mavtrack.config import ConfigError, ScenarioConfig, load_scenario
from mavtrack.geodesy import enu_rotation, enu_to_geodetic, geodetic_to_enu
from mavtrack.mavlink import TlogWriter
from mavtrack.sim.ownship_tlog import read_ownship_tlog
from mavtrack.sim.recorded_target import MIN_TURN_SPEED_MPS, load_recorded_target
from mavtrack.sim.scenario import (
    maneuver_intervals_s,
    monte_carlo,
    recorded_target,
    target_mover,
    target_start_enu_m,
    truth,
)
from mavtrack.sim.station import StationEstimate, score_targets
from mavtrack.sim.truth import Mover, PitchChange, SpeedChange, Turn, fly
from mavtrack.sim.truth_csv import TruthRecord, read_truth_csv, write_truth_csv
from mavtrack.sim.uav_plan import plan
from tests.test_foreign_tlog import SHARED_TLOG, T0_USEC, needs_shared_tlog

HOME = (-35.30, 149.10, 700.0)
FIX_MS = 250  # 4 Hz, ArduPilot's usual GLOBAL_POSITION_INT rate
BOOT0_MS = 10_000
# the recorded flight: north at 20 m/s; a right turn at 2 deg/s (30-75 s: 0.7 m/s^2, found by
# the direction's rate); 20 -> 40 m/s at 2 m/s^2 (110-120 s); a 10 deg climb pulled up at
# 2 deg/s (150-155 s) and levelled off (180-185 s)
FLIGHT = Mover(
    (0.0, 0.0, 0.0),
    20.0,
    0.0,
    turn=Turn(30.0, 90.0, 2.0),
    pitch_changes=(PitchChange(150.0, 80.0, 2.0), PitchChange(180.0, 90.0, 2.0)),
    speed_changes=(SpeedChange(110.0, 40.0, 2.0),),
)
SPAN_S = 200.0


def gpi(sysid: int, ms: int, lat: float, lon: float, alt_m: float, ned: np.ndarray) -> bytes:
    mav = apm.MAVLink(None, srcSystem=sysid, srcComponent=1)
    msg = apm.MAVLink_global_position_int_message(
        ms, round(lat * 1e7), round(lon * 1e7), round(alt_m * 1e3), 0,
        round(ned[0] * 100), round(ned[1] * 100), round(ned[2] * 100), 65535,
    )  # fmt: skip
    return bytes(msg.pack(mav))


def write_flight(
    path: Path,
    mover: Mover = FLIGHT,
    span_s: float = SPAN_S,
    skip_s: tuple[float, float] | None = None,
    glitch: tuple[float, np.ndarray, np.ndarray] | None = None,
) -> Path:
    """``mover``'s flight from HOME as GLOBAL_POSITION_INT of system 1 at 4 Hz, with system 2
    flying east at 30 m/s at 2 Hz (fewer fixes: not the default) and other messages between.
    ``skip_s``: no fixes in that span; ``glitch``: (time, position error, velocity error)."""
    t = np.arange(0.0, span_s + 1e-9, FIX_MS / 1e3)
    tr = fly(mover, t)
    pos, vel = tr.position_enu_m.copy(), tr.velocity_enu_mps.copy()
    if glitch is not None:
        k = int(np.argmin(np.abs(t - glitch[0])))
        pos[k] += glitch[1]
        vel[k] += glitch[2]
    geo = enu_to_geodetic(pos, *HOME)
    # each fix's velocity in its own local level frame, NED: R(fix) R(home)^T v
    local = np.einsum("tij,tj->ti", enu_rotation(geo.lat_deg, geo.lon_deg),
                      vel @ enu_rotation(HOME[0], HOME[1]))  # fmt: skip
    other = enu_to_geodetic(np.stack([30.0 * t, 0 * t, 0 * t], axis=-1), *HOME)
    with TlogWriter(path) as log:
        for k, tk in enumerate(t.tolist()):
            ms = BOOT0_MS + k * FIX_MS
            usec = T0_USEC + ms * 1000
            if skip_s is None or not skip_s[0] <= tk < skip_s[1]:
                ned = np.array([local[k, 1], local[k, 0], -local[k, 2]])
                log.write(usec, gpi(1, ms, geo.lat_deg[k], geo.lon_deg[k], geo.alt_m[k], ned))
            if k % 2 == 0:
                ned2 = np.array([0.0, 30.0, 0.0])
                lat2, lon2, alt2 = other.lat_deg[k], other.lon_deg[k], other.alt_m[k]
                log.write(usec + 1, gpi(2, ms, lat2, lon2, alt2, ned2))
            hb = apm.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
            log.write(usec + 2, bytes(hb.pack(apm.MAVLink(None, 1, 1))))
    return path


SCENARIO = """\
name = "recorded"
[run]
duration_s = {duration}
measurement_interval_s = 1.0
[observer]
speed_mps = 20.0
course_deg = 90.0
[target]
initial_range_m = 8000.0
initial_bearing_deg = 30.0
initial_elevation_deg = 2.0
velocity_noise_mps2 = {noise}
recording = "{recording}"
{extra}
[sensor]
range_sigma_m = 10.0
bearing_sigma_deg = 0.33
elevation_sigma_deg = 0.33
"""


def scenario(
    tmp_path: Path,
    recording: str = "flight.tlog",
    duration: float = 180.0,
    noise: float = 0.0,
    extra: str = "recording_start_s = 10.0",
    overrides: tuple[str, ...] = (),
) -> ScenarioConfig:
    path = tmp_path / "scenario.toml"
    text = SCENARIO.format(duration=duration, noise=noise, recording=recording, extra=extra)
    path.write_text(text)
    return load_scenario(path, overrides)


@pytest.fixture
def flight(tmp_path: Path) -> Path:
    return write_flight(tmp_path / "flight.tlog")


def test_the_recording_is_placed_at_the_start_and_follows_its_enu_displacements(
    tmp_path: Path, flight: Path
) -> None:
    cfg = scenario(tmp_path)
    assert cfg.target.recording == str(flight.resolve())  # relative to the scenario's directory
    tr = truth(cfg).target
    start = np.asarray(target_start_enu_m(cfg))
    r, b, e = 8000.0, np.radians(30.0), np.radians(2.0)
    np.testing.assert_allclose(start, [r * np.cos(e) * np.sin(b), r * np.cos(e) * np.cos(b),
                                       r * np.sin(e)])  # fmt: skip
    assert np.array_equal(tr.position_enu_m[0], start)  # exactly there at t = 0
    # the recorded fixes themselves (as quantized on the wire), at t = 10 s + k: each one's
    # geodetic position in the local level frame at the fix at 10 s, from the start
    rec = read_ownship_tlog(flight, system_id=1)
    k = np.round((tr.times_s + 10.0) / (FIX_MS / 1e3)).astype(int)
    at = int(k[0])
    disp = geodetic_to_enu(rec.lat_deg[k], rec.lon_deg[k], rec.alt_m[k],
                           rec.lat_deg[at], rec.lon_deg[at], rec.alt_m[at])  # fmt: skip
    np.testing.assert_allclose(tr.position_enu_m, start + disp, rtol=0, atol=1e-6)
    # velocities: each fix's recorded NED, through ECEF into the same frame
    n, east, d = rec.vel_ned_mps[k].T
    ecef = np.einsum("ti,tij->tj", np.stack([east, n, -d], axis=-1),
                     enu_rotation(rec.lat_deg[k], rec.lon_deg[k]))  # fmt: skip
    expected_vel = ecef @ enu_rotation(rec.lat_deg[at], rec.lon_deg[at]).T
    np.testing.assert_allclose(tr.velocity_enu_mps, expected_vel, rtol=0, atol=1e-9)
    # and the shape is the flight's: within the wire's rounding (1 cm, 1 cm/s) and the turn of
    # the level frame over the 200 m from home to the start (3e-5 rad over the path's 5 km)
    own = fly(FLIGHT, tr.times_s + 10.0)
    np.testing.assert_allclose(
        tr.position_enu_m - start,
        own.position_enu_m - own.position_enu_m[0],
        rtol=0,
        atol=0.3,
    )
    np.testing.assert_allclose(tr.velocity_enu_mps, own.velocity_enu_mps, rtol=0, atol=0.01)


def test_between_fixes_the_position_is_the_integral_of_the_velocity(
    tmp_path: Path, flight: Path
) -> None:
    """Hermite: the velocity is the position's derivative, a quadratic per fix interval, so
    Simpson's rule over each interval is exact."""
    rt = recorded_target(scenario(tmp_path))
    assert rt is not None
    t = np.arange(0.0, 180.0 + 1e-9, 0.25)  # the fixes' times (from 10 s in the recording)
    mid = t[:-1] + 0.125
    p = rt.trajectory(t).position_enu_m
    v, vm = rt.trajectory(t).velocity_enu_mps, rt.trajectory(mid).velocity_enu_mps
    simpson = 0.25 / 6 * (v[:-1] + 4 * vm + v[1:])
    np.testing.assert_allclose(np.diff(p, axis=0), simpson, rtol=0, atol=1e-9)
    # off the fixes too: the path is the flight's within the interpolation error
    own = fly(FLIGHT, mid + 10.0)
    pm = rt.trajectory(mid).position_enu_m
    np.testing.assert_allclose(
        pm - p[0], own.position_enu_m - fly(FLIGHT, np.array([10.0])).position_enu_m, atol=0.3
    )


def test_maneuvers_are_found_from_the_recorded_motion(tmp_path: Path, flight: Path) -> None:
    cfg = scenario(tmp_path)
    got = np.asarray(maneuver_intervals_s(cfg))
    # the flight's own maneuvers, 10 s earlier: the turn (0.7 m/s^2 at 2 deg/s, by the
    # direction's rate), the speed change (2 m/s^2), the pull-up and the level-off
    expected = np.array([(20.0, 65.0), (100.0, 110.0), (140.0, 145.0), (170.0, 175.0)])
    assert got.shape == expected.shape, got
    # to the window's grid (W/10 = 0.3 s): twice a threshold is found at its own start and end
    np.testing.assert_allclose(got, expected, atol=0.31)
    assert FLIGHT.speed_mps * np.radians(2.0) < cfg.target.recording_maneuver_acceleration_mps2
    # stricter thresholds: the turn is no maneuver at 3 deg/s, the speed change none at 3 m/s^2
    strict = scenario(
        tmp_path,
        overrides=(
            "target.recording_maneuver_turn_rate_dps=3.0",
            "target.recording_maneuver_acceleration_mps2=3.0",
        ),
    )
    assert maneuver_intervals_s(strict) == ()
    # a longer window averages the 5 s pull-up below threshold; the turn stays
    wide = scenario(tmp_path, overrides=("target.recording_maneuver_window_s=12.0",))
    got_wide = maneuver_intervals_s(wide)
    assert len(got_wide) == 2 and got_wide[0][0] == pytest.approx(20.0, abs=1.3)


def test_a_slow_target_turning_is_no_maneuver_below_the_speed_floor(tmp_path: Path) -> None:
    slow = Mover((0.0, 0.0, 0.0), 0.8 * MIN_TURN_SPEED_MPS, 0.0, turns=(Turn(50.0, 270.0, 4.0),))
    write_flight(tmp_path / "flight.tlog", slow, span_s=120.0)
    assert maneuver_intervals_s(scenario(tmp_path, duration=100.0)) == ()
    fast = Mover((0.0, 0.0, 0.0), 1.2 * MIN_TURN_SPEED_MPS, 0.0, turns=(Turn(50.0, 270.0, 4.0),))
    write_flight(tmp_path / "flight.tlog", fast, span_s=120.0)
    (found,) = maneuver_intervals_s(scenario(tmp_path, duration=100.0))
    # 90 deg at 4 deg/s, 40-62.5 s: four times the threshold, so found from the window whose
    # quarter overlaps it, W/2 - W/4 = 0.75 s early and late (to the 0.3 s grid)
    assert found == pytest.approx((40.0 - 0.75, 62.5 + 0.75), abs=0.31)


@pytest.mark.parametrize(
    ("position_error", "velocity_error"),
    [((0.0, 0.0, 0.0), (30.0, 0.0, 0.0)), ((3.0, -2.0, 1.0), (0.0, 0.0, 0.0))],
    ids=["velocity", "position"],
)
def test_one_bad_fix_is_no_maneuver(
    tmp_path: Path, position_error: tuple[float, ...], velocity_error: tuple[float, ...]
) -> None:
    glitch = (90.0, np.asarray(position_error), np.asarray(velocity_error))
    write_flight(tmp_path / "flight.tlog", glitch=glitch)
    cfg = scenario(tmp_path)
    rt = recorded_target(cfg)
    assert rt is not None
    # the truth does pass through the bad fix (it is what was recorded) ...
    bent = rt.trajectory(np.array([80.125])).velocity_enu_mps[0]  # between it and the next
    straight = fly(FLIGHT, np.array([90.125])).velocity_enu_mps[0]
    assert np.linalg.norm(bent - straight) > 0.5
    # ... but the windows it disturbs are too few to make a maneuver of it
    got = maneuver_intervals_s(cfg)
    assert len(got) == 4 and all(not (a < 80.0 < b) for a, b in got), got


def test_whose_fixes_the_target_flies(tmp_path: Path, flight: Path) -> None:
    default = truth(scenario(tmp_path)).target
    other = truth(scenario(tmp_path, extra="recording_system_id = 2")).target
    # (written along the home's tangent plane, level in its own frame: 1e-4 rad apart per s)
    np.testing.assert_allclose(other.velocity_enu_mps - [30.0, 0.0, 0.0], 0.0, atol=0.05)
    assert not np.allclose(default.velocity_enu_mps, other.velocity_enu_mps, atol=1.0)
    with pytest.raises(ValueError, match="no GLOBAL_POSITION_INT from system 3"):
        truth(scenario(tmp_path, extra="recording_system_id = 3"))


def test_a_run_the_recording_does_not_cover_is_refused(tmp_path: Path, flight: Path) -> None:
    with pytest.raises(ValueError, match=r"covers 0 to 200\.0 s .* = 201 s"):
        truth(scenario(tmp_path, duration=191.0))
    with pytest.raises(ValueError, match=r"target\.recording .*missing\.tlog: cannot read"):
        truth(scenario(tmp_path, recording="missing.tlog"))
    write_flight(tmp_path / "flight.tlog", skip_s=(100.0, 106.0))
    with pytest.raises(ValueError, match=r"no GLOBAL_POSITION_INT for 6\.2 s from 99\.8 s"):
        truth(scenario(tmp_path))
    assert truth(scenario(tmp_path, duration=85.0)).target.times_s[-1] == 85.0  # ends before


def test_everything_that_takes_the_truth_takes_a_recorded_target(
    tmp_path: Path, flight: Path
) -> None:
    cfg = scenario(tmp_path, duration=60.0, noise=0.1)
    with pytest.raises(ValueError, match="flies a recording"):
        target_mover(cfg)
    data = monte_carlo(cfg, runs=3, seed=1)
    clean = truth(cfg).target
    assert data.target_enu_m.shape == (3, 61, 3)
    assert not np.allclose(data.target_enu_m[0], data.target_enu_m[1])  # the plant noise
    np.testing.assert_allclose(data.target_enu_m[0], clean.position_enu_m, atol=50.0)
    # the simulated UAV, and its truth file read back (the scenario names the recording)
    flight_plan = plan(cfg, seed=1)
    np.testing.assert_allclose(flight_plan.truth.target_enu_m, data.target_enu_m[0])
    write_truth_csv(tmp_path / "truth.csv", flight_plan.truth)
    back = read_truth_csv(tmp_path / "truth.csv")
    assert back.scenario == cfg
    assert maneuver_intervals_s(back.scenario) == maneuver_intervals_s(cfg)
    # the information bound along it (the CRB takes sim.scenario.truth's paths)
    from mavtrack.scenario_runs import bound

    crb = bound(cfg)
    assert np.all(np.isfinite(crb.position_m[1:])) and crb.sigma_w_mps2 == 0.1


def test_the_recording_path_may_be_absolute_or_relative(tmp_path: Path, flight: Path) -> None:
    sub = tmp_path / "scenarios"
    sub.mkdir()
    rel = scenario(sub, recording="../flight.tlog")
    absolute = scenario(sub, recording=str(flight))
    assert rel.target.recording == absolute.target.recording == str(flight.resolve())
    np.testing.assert_array_equal(
        truth(rel).target.position_enu_m, truth(absolute).target.position_enu_m
    )


def test_the_recording_is_read_once_per_file_version(tmp_path: Path, flight: Path) -> None:
    cfg = scenario(tmp_path)
    first = recorded_target(cfg)
    assert first is not None and recorded_target(cfg).recording is first.recording  # type: ignore[union-attr]
    write_flight(flight, span_s=190.0)  # rewritten: read again
    second = recorded_target(cfg)
    assert second is not None and second.recording is not first.recording
    assert second.recording.span_s == 190.0


@needs_shared_tlog
def test_the_shared_arduplane_flight_as_a_target(tmp_path: Path) -> None:
    cfg = scenario(tmp_path, recording=str(SHARED_TLOG), duration=200.0, extra="")
    tr = truth(cfg).target
    assert np.array_equal(tr.position_enu_m[0], np.asarray(target_start_enu_m(cfg)))
    rec = load_recorded_target(SHARED_TLOG, None, 0.0, 200.0)
    _, vel = rec.recording.fixes_enu()
    # at t = 0 the first fix's own velocity (its frame is the frame here)
    np.testing.assert_allclose(tr.velocity_enu_mps[0], vel[0], atol=1e-12)
    # the same interpolant as the recorded observer's
    own = rec.recording.trajectory(tr.times_s)
    np.testing.assert_allclose(tr.position_enu_m - tr.position_enu_m[0], own.position_enu_m,
                               atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(tr.velocity_enu_mps, own.velocity_enu_mps, atol=1e-9)
    got = maneuver_intervals_s(cfg)
    # the VTOL circles slowly (2 m/s) until it climbs away at about 26 s, flies circuits at
    # 12-27 m/s, descends slowly from about 130 s and is on the ground from 171 s: the
    # circuits are maneuvers, the slow circling and the ground are not
    assert got, got
    assert got[0][0] > 20.0 and got[-1][1] < 171.0
    flying = sum(max(0.0, min(b, 125.0) - max(a, 40.0)) for a, b in got)
    assert flying > 0.8 * 85.0


# --- the review's findings: scoring without the tlog, window bounds, the run's end, errors ------


def station_estimates(record: TruthRecord) -> list[StationEstimate]:
    """The truth as the station would receive it from a tracker (from the second step on):
    the target's positions on the wire (degE7), its velocities taken as local ENU."""
    o = record.scenario.origin
    geo = enu_to_geodetic(record.target_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    out = []
    for k in range(1, record.times_s.shape[0]):
        ve, vn, vu = (float(v) for v in record.target_vel_enu_mps[k])
        wire = (round(float(geo.lat_deg[k]) * 1e7), round(float(geo.lon_deg[k]) * 1e7))
        out.append(
            StationEstimate(
                wall_time_usec=0,
                system_id=1,
                component_id=191,
                time_usec=round(float(record.times_s[k]) * 1e6),
                target_id=1,
                lat_deg_e7=wire[0],
                lon_deg_e7=wire[1],
                alt_m=float(geo.alt_m[k]),
                vel_east_mps=ve,
                vel_north_mps=vn,
                vel_up_mps=vu,
                speed_mps=float(np.hypot(ve, vn)),
                course_rad=float(np.arctan2(ve, vn)),
                covariance=(0.0,) * 21,
                maneuver=False,
                nis=3.0,
                window_statistic=15.0,
                status=2,
                update_count=k + 1,
                mode_probability=(0.0,) * 4,
            )
        )
    return out


def test_the_station_scores_a_recorded_target_without_its_tlog(
    tmp_path: Path, flight: Path
) -> None:
    """The truth file carries the maneuvers the sim found: scored with the tlog moved away, or
    rewritten with another flight, it keeps them; an older file without them recomputes."""
    cfg = scenario(tmp_path, duration=120.0)
    used = maneuver_intervals_s(cfg)
    assert len(used) == 2, used  # the turn (20-65 s) and the speed change (100-110 s)
    record = plan(cfg, seed=1).truth
    assert record.maneuver_intervals_s == used
    path = tmp_path / "truth.csv"
    write_truth_csv(path, record)
    header = [ln for ln in path.read_text().splitlines() if ln.startswith("# maneuver")]
    assert header == [f"# maneuver_intervals_s={json.dumps([list(i) for i in used])}"]
    estimates = station_estimates(record)
    flight.rename(tmp_path / "elsewhere.tlog")  # the station's machine has no tlog
    back = read_truth_csv(path)
    assert back.maneuver_intervals_s == used
    result = score_targets(estimates, back)[0].result
    assert result is not None and result.truth.maneuver_intervals_s == used
    # the tlog at the path is now another flight (no maneuvers): the run's own are scored
    straight = Mover((0.0, 0.0, 0.0), 20.0, 0.0)
    write_flight(flight, straight)
    assert maneuver_intervals_s(cfg) == ()
    result = score_targets(estimates, read_truth_csv(path))[0].result
    assert result is not None and result.truth.maneuver_intervals_s == used
    # a file written before the intervals were carried: found from the scenario, as before
    old = tmp_path / "old.csv"
    old.write_text(
        "".join(
            ln + "\n"
            for ln in path.read_text().splitlines()
            if not ln.startswith("# maneuver_intervals_s=")
        )
    )
    assert read_truth_csv(old).maneuver_intervals_s is None
    result = score_targets(estimates, read_truth_csv(old))[0].result
    assert result is not None and result.truth.maneuver_intervals_s == ()


def test_a_window_far_too_short_is_refused_not_allocated(tmp_path: Path, flight: Path) -> None:
    # the configuration: at least 0.5 s (it was > 0: 1e-9 s asked for 1.8e11 window centres)
    with pytest.raises(ConfigError, match=r"recording_maneuver_window_s: Input should be greater "
                       r"than or equal to 0\.5 \(got 1e-09\)"):  # fmt: skip
        scenario(tmp_path, overrides=("target.recording_maneuver_window_s=1e-9",))
    # the shortest window finds the flight's maneuvers and nothing else
    cfg = scenario(tmp_path, overrides=("target.recording_maneuver_window_s=0.5",))
    expected = np.array([(20.0, 65.0), (100.0, 110.0), (140.0, 145.0), (170.0, 175.0)])
    np.testing.assert_allclose(np.asarray(maneuver_intervals_s(cfg)), expected, atol=0.06)
    # why not shorter: within one fix interval (0.25 s) the fixes' rounding makes maneuvers
    rt = recorded_target(cfg)
    assert rt is not None
    false = [(a, b) for a, b in rt.maneuver_intervals_s(1.0, 1.0, 0.1) if 70.0 < a < 95.0]
    assert false, "a 0.1 s window no longer sees the rounding: the floor may come down"
    quarter = np.asarray(rt.maneuver_intervals_s(1.0, 1.0, 0.25))
    np.testing.assert_allclose(quarter, expected, atol=0.06)
    # and the search itself caps its centres before allocating any
    with pytest.raises(ValueError, match=r"1e-09 s\) over the run's 180 s: 1,799,999,999,991 "
                       r"window centres, more than 1,000,000"):  # fmt: skip
        rt.maneuver_intervals_s(1.0, 1.0, 1e-9)


def test_the_last_measurement_may_round_past_the_run_s_end(tmp_path: Path, flight: Path) -> None:
    """55 s at 1.1 s: the last measurement time is 50 x 1.1 = 55.00000000000001 s."""
    cfg = scenario(tmp_path, duration=55.0, overrides=("run.measurement_interval_s=1.1",))
    times = truth(cfg).target.times_s
    assert times.size == 51 and times[-1] > 55.0
    data = monte_carlo(cfg, runs=1, seed=1)
    assert np.all(np.isfinite(data.target_enu_m))
    rt = recorded_target(cfg)
    assert rt is not None
    with pytest.raises(ValueError, match=r"asked for 0 to 55\.1 s"):  # beyond rounding: refused
        rt.trajectory(np.array([0.0, 55.1]))


def test_a_maneuver_under_way_at_the_end_outlasts_the_run(tmp_path: Path, flight: Path) -> None:
    """The turn (20-65 s of the run) is still under way when a 50 s run ends: like a
    synthetic target's, its end is past the run's (no step of the run is after it)."""
    cfg = scenario(tmp_path, duration=50.0)
    ((start, end),) = maneuver_intervals_s(cfg)
    assert start == pytest.approx(20.0, abs=0.31)
    w = cfg.target.recording_maneuver_window_s
    assert end == 50.0 + w / 2
    times = truth(cfg).target.times_s
    assert not np.any(times >= end)  # no step after it
    # one that ends within the run keeps its own end
    ((_, own_end),) = maneuver_intervals_s(scenario(tmp_path, duration=80.0))
    assert own_end == pytest.approx(65.0, abs=0.31)


def test_an_unusable_recording_is_a_configuration_error_naming_the_key(
    tmp_path: Path, flight: Path
) -> None:
    (tmp_path / "empty.tlog").write_bytes(b"")
    (tmp_path / "junk.tlog").write_bytes(b"this is not a tlog at all\n" * 100)
    (tmp_path / "dir.tlog").mkdir()
    with TlogWriter(tmp_path / "nogpi.tlog") as log:
        hb = apm.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
        for k in range(10):
            log.write(T0_USEC + k * 100_000, bytes(hb.pack(apm.MAVLink(None, 1, 1))))
    with TlogWriter(tmp_path / "onefix.tlog") as log:
        log.write(T0_USEC, gpi(1, 1000, *HOME, np.zeros(3)))
    cases = {
        "empty.tlog": "no GLOBAL_POSITION_INT in this recording",
        "junk.tlog": "no GLOBAL_POSITION_INT in this recording",
        "nogpi.tlog": "no GLOBAL_POSITION_INT in this recording",
        "dir.tlog": "a directory, not a regular file",
        "onefix.tlog": r"1 usable GLOBAL_POSITION_INT fixes \(a target path needs at least 2\)",
        "/dev/zero": "a device, a pipe or a socket, not a regular file",  # never read: no hang
        "missing.tlog": "cannot read: No such file or directory",
    }
    for name, reason in cases.items():
        cfg = scenario(tmp_path, recording=name)
        where = re.escape(f"target.recording {cfg.target.recording}: ")
        with pytest.raises(ConfigError, match=where + reason):
            recorded_target(cfg)
    cfg = scenario(tmp_path, extra="recording_system_id = 3")
    with pytest.raises(ConfigError, match=re.escape(
        f"target.recording {flight.resolve()}: no GLOBAL_POSITION_INT from system 3 "
        "(target.recording_system_id) in this recording"
    )):  # fmt: skip
        recorded_target(cfg)
    # exit 2 from `mavtrack scenario`, a configuration error, no traceback
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO.format(duration=180.0, noise=0.0, recording="junk.tlog", extra=""))
    proc = subprocess.run(
        [sys.executable, "-m", "mavtrack", "scenario", str(bad), "--runs", "1"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("mavtrack: configuration error: target.recording ")
    assert "junk.tlog: no GLOBAL_POSITION_INT" in proc.stderr and "Traceback" not in proc.stderr
