from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtrack.filter.models import (
    innovation,
    measure,
    measurement_jacobian,
    noise_gain,
    observer_control,
    process_noise,
    relative_position_from_measurement,
    relative_position_jacobian,
    transition_matrix,
    wrap_angle_rad,
)
from tests.strategies import states


def numeric_jacobian(f, x: np.ndarray, rel_step: float = 1e-6) -> np.ndarray:
    """Central differences; steps scale with the range so round-off stays far below the slope."""
    cols = []
    scale = np.linalg.norm(x[3:])
    for i in range(x.size):
        h = rel_step * max(1.0, abs(x[i]), scale if i >= 3 else 0.0)
        dx = np.zeros_like(x)
        dx[i] = h
        d = f(x + dx) - f(x - dx)
        d[1] = wrap_angle_rad(d[1])  # the bearing may cross +-pi between the two points
        cols.append(d / (2 * h))
    return np.stack(cols, axis=-1)


@settings(max_examples=300)
@given(states())
def test_jacobian_matches_finite_differences(x: np.ndarray) -> None:
    analytic = measurement_jacobian(x)
    numeric = numeric_jacobian(measure, x)
    # each row to a tolerance relative to its own size (range ~1, angles ~1/R)
    row_scale = np.abs(analytic).max(axis=1, keepdims=True)
    assert np.all(np.abs(analytic - numeric) <= 1e-6 * row_scale)


def test_jacobian_matches_paper_rows_with_elevation_sign() -> None:
    # eq (40) with B the bearing and Theta the paper's angle from the vertical
    x = np.array([0, 0, 0, 3000.0, -4000.0, 1200.0])
    r = np.linalg.norm(x[3:])
    b = np.arctan2(x[3], x[4])
    theta = np.arctan2(np.hypot(x[3], x[4]), x[5])
    rxy = np.hypot(x[3], x[4])
    paper = np.array(
        [
            [0, 0, 0, np.sin(b) * np.sin(theta), np.cos(b) * np.sin(theta), np.cos(theta)],
            [0, 0, 0, np.cos(b) / rxy, -np.sin(b) / rxy, 0],
            [
                0,
                0,
                0,
                np.sin(b) * np.cos(theta) / r,
                np.cos(b) * np.cos(theta) / r,
                -np.sin(theta) / r,
            ],
        ]
    )
    h = measurement_jacobian(x)
    np.testing.assert_allclose(h[:2], paper[:2], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(h[2], -paper[2], rtol=1e-12, atol=1e-15)


def test_measure_quadrants_clockwise_from_north() -> None:
    def bearing_deg(east: float, north: float) -> float:
        return float(np.degrees(measure(np.array([0, 0, 0, east, north, 0.0]))[1]))

    assert bearing_deg(0, 1) == 0.0
    assert bearing_deg(1, 0) == 90.0
    assert bearing_deg(0, -1) == 180.0
    assert bearing_deg(-1, 0) == -90.0
    assert np.isclose(bearing_deg(-1, -1), -135.0)


def test_elevation_is_above_horizontal() -> None:
    z = measure(np.array([0, 0, 0, 0.0, 1000.0, 1000.0]))
    assert np.isclose(np.degrees(z[2]), 45.0)
    z = measure(np.array([0, 0, 0, 0.0, 1000.0, -1000.0]))
    assert np.isclose(np.degrees(z[2]), -45.0)


def test_bearing_innovation_wraps_across_north() -> None:
    z = np.array([1000.0, np.radians(359.0), 0.0])
    z_pred = np.array([1000.0, np.radians(1.0), 0.0])
    assert np.isclose(np.degrees(innovation(z, z_pred)[1]), -2.0)
    assert np.isclose(np.degrees(innovation(z_pred, z)[1]), 2.0)


@given(st.floats(-50.0, 50.0))
def test_wrap_angle_range(angle: float) -> None:
    w = float(wrap_angle_rad(angle))
    assert -np.pi < w <= np.pi
    assert np.isclose(np.cos(w), np.cos(angle)) and np.isclose(np.sin(w), np.sin(angle))


def test_transition_and_control_move_relative_position() -> None:
    dt = 2.5
    x = np.array([10.0, -20.0, 1.0, 100.0, 200.0, 300.0])
    observer_step = np.array([50.0, 0.0, -5.0])
    x1 = transition_matrix(dt) @ x + observer_control(observer_step)
    np.testing.assert_allclose(x1[:3], x[:3])
    np.testing.assert_allclose(x1[3:], x[3:] + dt * x[:3] - observer_step)


def test_process_noise_entries() -> None:
    # Q = sigma^2 Gamma Gamma^T: dt^2 on velocity, dt^3/2 across, dt^4/4 on position
    dt, sigma = 3.0, 0.5
    q = process_noise(dt, sigma)
    s2 = sigma**2
    np.testing.assert_allclose(np.diag(q), s2 * np.array([dt**2] * 3 + [dt**4 / 4] * 3))
    assert np.isclose(q[0, 3], s2 * dt**3 / 2) and np.isclose(q[4, 1], s2 * dt**3 / 2)
    assert q[0, 1] == 0.0 and q[0, 4] == 0.0
    assert noise_gain(dt).shape == (6, 3)


@given(states())
def test_measurement_inverse_round_trip(x: np.ndarray) -> None:
    z = measure(x)
    np.testing.assert_allclose(relative_position_from_measurement(z), x[3:], atol=1e-6)


@given(states())
def test_inverse_jacobian_matches_finite_differences(x: np.ndarray) -> None:
    z = measure(x)
    analytic = relative_position_jacobian(z)
    cols = []
    for i, h in enumerate([1e-3, 1e-6, 1e-6]):  # round-off R eps / h stays below 1e-4
        dz = np.zeros(3)
        dz[i] = h
        d = relative_position_from_measurement(z + dz) - relative_position_from_measurement(z - dz)
        cols.append(d / (2 * h))
    np.testing.assert_allclose(analytic, np.stack(cols, axis=-1), rtol=1e-4, atol=1e-3)


def rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * k + (1 - np.cos(angle_rad)) * k @ k


@settings(max_examples=100)
@given(states(), st.floats(-0.05, 0.05), st.integers(0, 2))
def test_rotated_sensor_model_chain_rule(x: np.ndarray, angle: float, axis: int) -> None:
    from mavtrack.filter.models import sensor_model

    c = rotation(np.eye(3)[axis] + 0.3, angle)

    def h_rot(v: np.ndarray) -> np.ndarray:
        return measure(np.r_[v[:3], c @ v[3:]])

    z, h = sensor_model(x, c)
    np.testing.assert_allclose(z, h_rot(x))
    row_scale = np.abs(h).max(axis=1, keepdims=True)
    assert np.all(np.abs(h - numeric_jacobian(h_rot, x)) <= 1e-6 * row_scale)
    z0, h0 = sensor_model(x, None)
    np.testing.assert_array_equal(z0, measure(x))
    np.testing.assert_array_equal(h0, measurement_jacobian(x))


def test_rotated_initiation_inverts_the_rotation() -> None:
    from mavtrack.filter import range_bearing_elevation
    from mavtrack.filter.initiation import single_point

    c = rotation(np.array([1.0, 2.0, 3.0]), 0.02)
    rel_state = np.array([30_000.0, -80_000.0, 500.0])
    z = measure(np.r_[0, 0, 0, c @ rel_state])
    x, _ = single_point(range_bearing_elevation(z, np.diag([100.0, 1e-6, 1e-6]), c), 300.0)
    np.testing.assert_allclose(x[3:], rel_state, rtol=1e-12)
