"""Quaternion math against rotation matrices written out by hand, and the attitude history."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtrack.attitude import conjugate, from_euler, multiply, rotate, slerp, unit, yaw_rad
from mavtrack.attitude_history import NO_ATTITUDE, OUT_OF_ORDER, STALE, AttitudeHistory


def dcm(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body to NED, ZYX: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


ANGLES = [(0.0, 0.0, 0.0), (0.3, -0.2, 1.1), (-1.0, 0.7, -2.9), (0.0, -1.5, 3.1), (2.5, 0.1, 0.2)]


@pytest.mark.parametrize("roll, pitch, yaw", ANGLES)
def test_rotate_by_an_euler_attitude_is_the_direction_cosine_matrix(roll, pitch, yaw) -> None:
    q = from_euler(roll, pitch, yaw)
    assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)
    m = dcm(roll, pitch, yaw)
    for v in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.3, -2.0, 5.0)):
        assert np.allclose(rotate(q, v), m @ v, atol=1e-12)
        assert np.allclose(rotate(conjugate(q), v), m.T @ v, atol=1e-12)
    assert math.isclose(yaw_rad(q), math.atan2(m[1, 0], m[0, 0]), abs_tol=1e-12)


def test_multiply_composes_rotations_right_first() -> None:
    a, b = from_euler(0.2, 0.1, 0.5), from_euler(-0.4, 0.3, -1.0)
    m = dcm(0.2, 0.1, 0.5) @ dcm(-0.4, 0.3, -1.0)
    v = (1.0, 2.0, -0.5)
    assert np.allclose(rotate(multiply(a, b), v), m @ v, atol=1e-12)
    # a gimbal's vehicle-frame attitude turned by the vehicle's heading: yaws add
    assert math.isclose(yaw_rad(multiply(from_euler(0, 0, 0.7), from_euler(0, -0.3, 0.4))), 1.1)


def test_unit_refuses_what_is_not_a_rotation() -> None:
    assert unit((0.0, 0.0, 0.0, 0.0)) is None  # common.xml's "invalid"
    assert unit((math.nan, 0.0, 0.0, 1.0)) is None
    assert unit((2.0, 0.0, 0.0, 0.0)) is None
    q = unit((1.0 + 5e-4, 0.0, 0.0, 0.0))  # float32 rounding and renormalization: accepted
    assert q == (1.0, 0.0, 0.0, 0.0)


def test_slerp_turns_at_a_constant_rate_along_the_short_arc() -> None:
    a, b = from_euler(0, 0, 0.0), from_euler(0, 0, 1.0)
    for f in (0.0, 0.25, 0.5, 1.0):
        assert math.isclose(yaw_rad(slerp(a, b, f)), f, abs_tol=1e-12)
    # -b is b: still the short way
    neg = tuple(-c for c in b)
    assert math.isclose(yaw_rad(slerp(a, neg, 0.5)), 0.5, abs_tol=1e-12)  # type: ignore[arg-type]
    # across +-pi: from 3.0 to -3.0 goes through pi, not through 0
    mid = yaw_rad(slerp(from_euler(0, 0, 3.0), from_euler(0, 0, -3.0), 0.5))
    assert math.isclose(abs(mid), math.pi, abs_tol=1e-9)


def test_the_history_interpolates_holds_and_refuses() -> None:
    h = AttitudeHistory(4, max_age_s=0.2, restart_jump_s=5.0)
    assert h.at(1.0) == NO_ATTITUDE
    assert h.add(1.0, from_euler(0, 0, 0.0)) is None
    assert h.add(1.2, from_euler(0, 0, 0.4)) is None
    q = h.at(1.1)  # between: interpolated
    assert not isinstance(q, str) and math.isclose(yaw_rad(q), 0.2, abs_tol=1e-12)
    q = h.at(1.35)  # past the newest, within max_age: held
    assert not isinstance(q, str) and math.isclose(yaw_rad(q), 0.4, abs_tol=1e-12)
    assert h.at(1.41) == STALE and h.at(0.79) == STALE
    assert h.add(1.1, from_euler(0, 0, 9.0)) == OUT_OF_ORDER
    assert h.add(1.2, from_euler(0, 0, 0.5)) is None  # the same time again: the newer copy
    assert math.isclose(yaw_rad(h.at(1.2)), 0.5)  # type: ignore[arg-type]
    assert h.add(2.0, from_euler(0, 0, 1.0)) is None  # 0.8 s after: too far to interpolate
    assert h.at(1.6) == STALE
    for k in range(10):  # bounded
        h.add(3.0 + k, from_euler(0, 0, 0.0))
    assert len(h) == 4
    assert h.add(0.5, from_euler(0, 0, 0.0)) is None  # far back: the sender restarted
    assert len(h) == 1 and h.last_time_s == 0.5
