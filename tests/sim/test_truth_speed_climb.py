"""Speed changes along the track, an observer that climbs, and a scenario's maneuver phases."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad_vec

from mavtrack.config import ConfigError, ScenarioConfig, load_scenario
from mavtrack.sim.scenario import (
    maneuver_intervals_s,
    merge_intervals,
    observer_mover,
    target_mover,
    truth,
)
from mavtrack.sim.truth import (
    Mover,
    PitchChange,
    SpeedChange,
    Turn,
    _j1,
    course_rad,
    fly,
    pitch_rad,
    speed_mps,
)
from mavtrack.sim.uav_plan import plan
from tests.conftest import CONFIG_DIR

SCENARIO7 = CONFIG_DIR / "scenario7_speed_climb.toml"


def assert_position_is_the_integral(m: Mover, times: list[float], atol: float = 1e-6) -> None:
    """fly()'s positions against an adaptive quadrature of its own velocities, split at every
    maneuver's start and end (where the velocity's derivative jumps)."""
    tr = fly(m, np.asarray(times))
    np.testing.assert_allclose(tr.position_enu_m[0] - m.position_enu_m, 0.0, atol=1e-9)
    edges = sorted({e for a, b in m.maneuver_intervals_s() for e in (a, b)})

    def velocity(s: float) -> np.ndarray:
        return fly(m, np.array([s])).velocity_enu_mps[0]

    for k, t in enumerate(times):
        if t == 0.0:
            continue
        inside = [e for e in edges if 0.0 < e < t]
        integral, _ = quad_vec(velocity, 0.0, t, epsabs=1e-10, epsrel=1e-13, points=inside or None)
        np.testing.assert_allclose(
            tr.position_enu_m[k] - m.position_enu_m, integral, rtol=0, atol=atol, err_msg=f"{t}"
        )


def test_a_speed_change_ramps_the_speed_at_its_acceleration_and_keeps_the_course() -> None:
    m = Mover(
        (0.0, 0.0, 0.0),
        200.0,
        30.0,
        speed_changes=(SpeedChange(10.0, 260.0, 2.0), SpeedChange(100.0, 50.0, 5.0)),
    )
    t = np.array([0.0, 10.0, 25.0, 40.0, 70.0, 100.0, 121.0, 142.0, 200.0])
    expected = [200, 200, 230, 260, 260, 260, 155, 50, 50]
    np.testing.assert_allclose(speed_mps(m, t), expected, rtol=1e-13)
    v = fly(m, t).velocity_enu_mps
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), expected, rtol=1e-13)
    np.testing.assert_allclose(np.degrees(np.arctan2(v[:, 0], v[:, 1])), 30.0, atol=1e-12)
    # straight: the distance flown is the integral of the trapezoidal speed profile, by hand
    d = np.linalg.norm(fly(m, np.array([200.0])).position_enu_m[0])
    by_hand = 200 * 10 + (200 + 260) / 2 * 30 + 260 * 60 + (260 + 50) / 2 * 42 + 50 * 58
    assert d == pytest.approx(by_hand, rel=1e-13)
    assert m.maneuver_intervals_s() == ((10.0, 40.0), (100.0, 142.0))


def test_a_speed_change_during_a_turn_and_a_climb_integrates_its_velocity() -> None:
    m = Mover(
        (1.0, 2.0, 3.0),
        200.0,
        30.0,
        80.0,
        Turn(20.0, 120.0, 3.0),
        pitch_changes=(PitchChange(40.0, 100.0, 1.0),),
        speed_changes=(SpeedChange(10.0, 260.0, 2.0), SpeedChange(100.0, 50.0, 5.0)),
    )
    assert_position_is_the_integral(m, [0.0, 5.0, 25.0, 33.3, 50.0, 90.0, 130.0, 200.0])
    np.testing.assert_allclose(np.degrees(course_rad(m, np.array([50.0]))), 120.0)
    np.testing.assert_allclose(np.degrees(pitch_rad(m, np.array([70.0]))), 100.0)


def test_a_very_slow_turn_during_a_speed_change_is_exact_through_the_series() -> None:
    """Turn rates from 1e-9 to 30 deg/s: the moments' j1 takes its series below 0.1 and its
    closed form above; both must give the integral."""
    for rate in (1e-9, 1e-4, 0.01, 0.2, 3.0, 30.0):
        m = Mover(
            (0.0, 0.0, 0.0),
            100.0,
            0.0,
            turns=(Turn(5.0, min(179.0, rate * 60.0), rate),),
            speed_changes=(SpeedChange(0.0, 400.0, 5.0),),
        )
        assert_position_is_the_integral(m, [0.0, 30.0, 60.0, 90.0], atol=1e-6)


def test_j1_is_continuous_and_right_on_both_sides_of_its_switch() -> None:
    x = np.array([0.0, 1e-8, 0.0999999, 0.1, 0.1000001, 1.0, -0.5])
    # j1 from its definition in exact rational arithmetic (mpmath-free): the series to 30 terms
    from fractions import Fraction
    from math import factorial

    def exact(v: float) -> float:
        f = Fraction(v)
        s = sum(
            Fraction((-1) ** k * 2 * (k + 1), factorial(2 * k + 3)) * f ** (2 * k + 1)
            for k in range(30)
        )
        return float(s)

    np.testing.assert_allclose(_j1(x), [exact(float(v)) for v in x], rtol=1e-13, atol=1e-300)


def test_decelerating_to_a_stop_stops() -> None:
    m = Mover((0.0, 0.0, 0.0), 50.0, 90.0, speed_changes=(SpeedChange(10.0, 0.0, 5.0),))
    tr = fly(m, np.array([20.0, 30.0, 100.0]))
    np.testing.assert_allclose(tr.position_enu_m[:, 0], 50 * 10 + 50 * 10 / 2, rtol=1e-13)
    np.testing.assert_allclose(tr.velocity_enu_mps, 0.0, atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(
    speeds=st.lists(st.floats(0.0, 400.0), min_size=1, max_size=3),
    acceleration=st.floats(1.0, 20.0),
    courses=st.lists(st.floats(0, 360), min_size=0, max_size=2),
    rate=st.floats(3.0, 8.0),
)
def test_any_speed_profile_with_turns_integrates_its_velocity(
    speeds: list[float], acceleration: float, courses: list[float], rate: float
) -> None:
    # 450 s apart at >= 1 m/s^2 no speed change overlaps the next (at most 400 s long)
    changes = tuple(SpeedChange(5.0 + 450.0 * i, v, acceleration) for i, v in enumerate(speeds))
    turns = tuple(Turn(20.0 + 70.0 * i, c, rate) for i, c in enumerate(courses))
    m = Mover((0.0, 0.0, 0.0), 150.0, 90.0, 90.0, turns=turns, speed_changes=changes)
    assert_position_is_the_integral(m, [0.0, 37.0, 150.0, 300.0], atol=1e-5)


def test_overlapping_speed_changes_and_bad_values_are_refused() -> None:
    with pytest.raises(ValueError, match=r"a speed change at 20\.0 s begins before"):
        Mover(
            (0.0, 0.0, 0.0),
            100.0,
            0.0,
            speed_changes=(SpeedChange(10.0, 200.0, 1.0), SpeedChange(20.0, 100.0, 1.0)),
        )
    with pytest.raises(ValueError, match="acceleration must be > 0"):
        SpeedChange(0.0, 100.0, 0.0)
    with pytest.raises(ValueError, match="speed must be >= 0"):
        SpeedChange(0.0, -1.0, 1.0)


# --- the observer climbs and changes speed ----------------------------------------------------


def scenario6_with(tmp_path: Path, observer_extra: str) -> ScenarioConfig:
    text = (CONFIG_DIR / "scenario6_observer_turn.toml").read_text()
    path = tmp_path / "s.toml"
    path.write_text(text.replace("\n[target]\n", f"\n{observer_extra}\n[target]\n", 1))
    return load_scenario(path)


def test_the_observer_climbs_levels_off_and_speeds_up(tmp_path: Path) -> None:
    cfg = scenario6_with(
        tmp_path,
        "[[observer.pitch_changes]]\nstart_s = 20.0\npitch_deg = 80.0\npitch_rate_dps = 2.0\n"
        "[[observer.pitch_changes]]\nstart_s = 100.0\npitch_deg = 90.0\npitch_rate_dps = 2.0\n"
        "[[observer.speed_changes]]\nstart_s = 200.0\nspeed_mps = 60.0\nacceleration_mps2 = 1.0\n",
    )
    own = observer_mover(cfg)
    assert len(own.pitch_changes) == 2 and len(own.speed_changes) == 1
    tr = truth(cfg).observer
    t = tr.times_s
    v = tr.velocity_enu_mps
    climbing = 50 * np.cos(np.radians(80))  # 8.68 m/s up at 10 deg
    np.testing.assert_allclose(v[[0, 50, 90, 150], 2], [0.0, climbing, climbing, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(v[[150, 205, 210, 600]], axis=1), [50, 55, 60, 60])
    # height gained: 5 s pulling up (20-25 s), 75 s at 10 deg, 5 s levelling off (100-105 s);
    # in each ramp the integral of v cos(pitch) dt is v (sin 90 - sin 80) / rate
    up = tr.position_enu_m[:, 2]
    assert np.all(np.diff(up[20:105]) > 0) and np.ptp(up[105:]) < 1e-6
    climb = 50 * np.cos(np.radians(80)) * 75
    ramp = 2 * 50 * (1 - np.sin(np.radians(80))) / np.radians(2.0)
    assert up[-1] == pytest.approx(climb + ramp, rel=1e-12)
    assert_position_is_the_integral(own, [0.0, 22.0, 95.0, 150.0, 205.0, 400.0])
    assert t[-1] == 600.0
    # the target's maneuvers only: the observer's are not the target's phases
    assert maneuver_intervals_s(cfg) == ()


def test_scenario7_speeds_up_slows_turning_and_its_observer_climbs() -> None:
    cfg = load_scenario(SCENARIO7)
    tr = truth(cfg)
    speed = np.linalg.norm(tr.target.velocity_enu_mps, axis=1)
    np.testing.assert_allclose(speed[[0, 150, 175, 200, 350, 370, 390, 600]],
                               [150, 150, 200, 250, 250, 200, 150, 150])  # fmt: skip
    v = tr.target.velocity_enu_mps
    course = np.mod(np.degrees(np.arctan2(v[:, 0], v[:, 1])), 360.0)
    np.testing.assert_allclose(course[[0, 350, 360, 372, 385, 600]], [250, 250, 250, 226, 200, 200])
    up = tr.observer.position_enu_m[:, 2]
    assert up[100] == pytest.approx(0.0, abs=1e-9) and up[300] > 900.0
    np.testing.assert_allclose(up[310:], up[310], atol=1e-6)  # level after 310 s
    assert np.linalg.norm(tr.observer.velocity_enu_mps[600]) == pytest.approx(40.0)
    # the turn (360-385 s) lies inside the deceleration (350-390 s): one phase
    assert target_mover(cfg).maneuver_intervals_s() == ((150, 200), (350, 390), (360, 385))
    assert maneuver_intervals_s(cfg) == ((150.0, 200.0), (350.0, 390.0))
    assert target_mover(cfg).turn_interval_s() == (150.0, 390.0)


def test_the_simulated_uav_flies_scenario7() -> None:
    cfg = load_scenario(SCENARIO7, ["run.duration_s=420"])
    flight = plan(cfg, seed=1)
    tr = truth(cfg)
    np.testing.assert_array_equal(flight.truth.observer_enu_m, tr.observer.position_enu_m)
    assert flight.counts()["GLOBAL_POSITION_INT"] == 420 * 5 + 1
    # the climb reaches the wire: vz (cm/s, down) of the fix at 200 s, in the observer's own
    # level frame 6 km east, where the tangent plane's level is a climb of v d / R (2.8 cm/s)
    fixes = [m for t, m in flight.events if m.get_type() == "GLOBAL_POSITION_INT" and t == 200.0]
    east_m = tr.observer.position_enu_m[200, 0]
    tilt_cmps = 30.0 * np.sin(np.radians(80.0)) * east_m / 6.371e6 * 100
    assert fixes[0].vz == pytest.approx(-30.0 * np.cos(np.radians(80.0)) * 100 - tilt_cmps, abs=1)


# --- maneuver phases of a scenario -------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("scenario1.toml", ((300.0, 300.0 + 100.0 / 3.0),)),
        ("scenario3_climb.toml", ((200.0, 220.0), (420.0, 430.0))),
        (
            "scenario4_weave.toml",
            (
                (60.0, 100.0),
                (160.0, 180.0),
                (260.0, 260.0 + 70 / 3),
                (360.0, 400.0),
                (460.0, 480.0),
            ),
        ),
        ("scenario6_observer_turn.toml", ()),
        ("scenario7_speed_climb.toml", ((150.0, 200.0), (350.0, 390.0))),
    ],
)
def test_maneuver_intervals_of_the_shipped_scenarios(
    name: str, expected: tuple[tuple[float, float], ...]
) -> None:
    got = maneuver_intervals_s(load_scenario(CONFIG_DIR / name))
    assert len(got) == len(expected)
    np.testing.assert_allclose(np.asarray(got).reshape(-1, 2), np.asarray(expected).reshape(-1, 2))


def test_maneuver_intervals_merge_touching_drop_no_ops_and_keep_true_ends() -> None:
    cfg = load_scenario(
        CONFIG_DIR / "scenario1.toml",
        [
            "run.duration_s=320",  # the 33 s turn at 300 s ends past the run, at its true end
            "target.pitch_changes=[{start_s=100.0, pitch_deg=80.0, pitch_rate_dps=1.0},"
            " {start_s=110.0, pitch_deg=90.0, pitch_rate_dps=1.0},"  # touches: one with the first
            " {start_s=200.0, pitch_deg=90.0, pitch_rate_dps=1.0}]",  # a no-op: no maneuver
            "target.speed_changes=[{start_s=105.0, speed_mps=420.0, acceleration_mps2=1.0}]",
        ],
    )
    assert maneuver_intervals_s(cfg) == ((100.0, 125.0), (300.0, 300.0 + 100.0 / 3.0))
    assert target_mover(cfg).turn_interval_s() == (100.0, 300.0 + 100.0 / 3.0)
    intervals = ((5.0, 7.0), (1.0, 2.0), (2.0, 3.0), (6.0, 9.0), (4.0, 4.0), (8.0, 9.0))
    assert merge_intervals(intervals, 8.0) == ((1.0, 3.0), (5.0, 9.0))  # (8, 9) starts at the end


def test_config_refuses_overlapping_speed_changes(tmp_path: Path) -> None:
    text = SCENARIO7.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("start_s = 350.0", "start_s = 180.0", 1))
    with pytest.raises(
        ConfigError, match=r"target\.speed_changes: the one at 180\.0 s begins before the last "
    ):
        load_scenario(bad)
