from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from mavtrack.config import ScenarioConfig
from mavtrack.sim.scenario import measurement_times_s, target_mover, truth
from mavtrack.sim.truth import Mover, Turn, add_velocity_noise, course_rad, fly


def test_velocity_components_follow_course_and_pitch() -> None:
    # vx = v sin(course) sin(pitch), vy = v cos(course) sin(pitch), vz = v cos(pitch)
    m = Mover((0.0, 0.0, 0.0), 100.0, course_deg=30.0, pitch_deg=60.0)
    v = fly(m, np.array([0.0, 10.0])).velocity_enu_mps[1]
    c, p = np.radians(30.0), np.radians(60.0)
    np.testing.assert_allclose(
        v, 100 * np.array([np.sin(c) * np.sin(p), np.cos(c) * np.sin(p), np.cos(p)])
    )


def test_turn_goes_the_shorter_way_at_its_rate() -> None:
    m = Mover((0, 0, 0), 400.0, 170.0, turn=Turn(300.0, 295.0, 3.0))
    start, end = m.turn_interval_s()
    assert start == 300.0 and np.isclose(end, 300.0 + 125.0 / 3.0)  # clockwise, 125 deg
    t = np.array([299.0, 310.0, 400.0])
    np.testing.assert_allclose(np.degrees(course_rad(m, t)), [170.0, 200.0, 295.0])
    left = Mover((0, 0, 0), 400.0, 10.0, turn=Turn(0.0, 330.0, 2.0))  # counter-clockwise, 40 deg
    np.testing.assert_allclose(
        np.degrees(course_rad(left, np.array([10.0, 100.0]))), [-10.0, -30.0]
    )


@given(
    course=st.floats(0, 360),
    new_course=st.floats(0, 360),
    rate=st.floats(0.5, 10.0),
    pitch=st.floats(30.0, 150.0),
)
def test_position_is_the_integral_of_velocity(
    course: float, new_course: float, rate: float, pitch: float
) -> None:
    m = Mover((5.0, -3.0, 100.0), 250.0, course, pitch, Turn(20.0, new_course, rate))
    t = np.linspace(0.0, 120.0, 4801)
    tr = fly(m, t)
    # trapezoidal integral of the velocity reproduces the closed-form positions
    dt = np.diff(t)[:, None]
    integral = np.cumsum(0.5 * (tr.velocity_enu_mps[1:] + tr.velocity_enu_mps[:-1]) * dt, axis=0)
    np.testing.assert_allclose(tr.position_enu_m[1:] - tr.position_enu_m[0], integral, atol=0.05)
    speeds = np.linalg.norm(tr.velocity_enu_mps, axis=1)
    np.testing.assert_allclose(speeds, 250.0)


def test_scenario_geometry_matches_table_1(scenario2: ScenarioConfig) -> None:
    tr = truth(scenario2)
    rel0 = tr.relative_enu_m[0]
    np.testing.assert_allclose(rel0, [0.0, 3000.0, 0.0], atol=1e-9)  # 3000 m at bearing 0
    np.testing.assert_allclose(tr.observer.velocity_enu_mps[0], [20.0, 0.0, 0.0], atol=1e-12)
    v0 = tr.target.velocity_enu_mps[0]
    assert np.isclose(np.degrees(np.arctan2(v0[0], v0[1])), 170.0)
    times = measurement_times_s(scenario2)
    assert times[0] == 0.0 and times[-1] == 600.0 and np.allclose(np.diff(times), 1.0)
    v_end = tr.target.velocity_enu_mps[-1]
    assert np.isclose(np.mod(np.degrees(np.arctan2(v_end[0], v_end[1])), 360), 295.0)
    assert target_mover(scenario2).turn is not None


def test_velocity_noise_is_seeded_and_follows_the_plant_model() -> None:
    m = Mover((0, 0, 0), 100.0, 45.0)
    t = np.arange(0.0, 2001.0)
    base = fly(m, t)
    a = add_velocity_noise(base, 0.5, np.random.default_rng(1))
    b = add_velocity_noise(base, 0.5, np.random.default_rng(1))
    np.testing.assert_array_equal(a.position_enu_m, b.position_enu_m)
    dv = np.diff(a.velocity_enu_mps - base.velocity_enu_mps, axis=0)
    assert np.isclose(dv.std(), 0.5, rtol=0.05)  # dt w, dt = 1 s
    # position perturbation is the integral of the velocity perturbation (+ dt^2/2 w)
    dp = np.diff(a.position_enu_m - base.position_enu_m, axis=0)
    dv_prev = (a.velocity_enu_mps - base.velocity_enu_mps)[:-1]
    np.testing.assert_allclose(dp, dv_prev + 0.5 * dv, atol=1e-9)
    assert add_velocity_noise(base, 0.0, np.random.default_rng(1)) is base
