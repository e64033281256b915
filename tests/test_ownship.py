from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavtrack.ownship import (
    FixRejection,
    OwnshipFix,
    OwnshipHistory,
    OwnshipRefusal,
    OwnshipState,
)


def fix(t: float, pos: list[float], vel: list[float]) -> OwnshipFix:
    return OwnshipFix(t, np.array(pos, dtype=float), np.array(vel, dtype=float))


def state(h: OwnshipHistory, t: float) -> OwnshipState:
    s = h.at(t)
    assert isinstance(s, OwnshipState), s
    return s


def test_constant_velocity_is_exact() -> None:
    h = OwnshipHistory(10, max_gap_s=1.0, max_extrapolation_s=0.5)
    for t in np.arange(0.0, 2.01, 0.2):
        assert h.add(fix(t, [20.0 * t, 5.0, 1000.0 - t], [20.0, 0.0, -1.0])) is None
    s = state(h, 1.37)
    np.testing.assert_allclose(s.position_enu_m, [27.4, 5.0, 998.63], atol=1e-12)
    np.testing.assert_allclose(s.velocity_enu_mps, [20.0, 0.0, -1.0], atol=1e-12)


def test_turning_observer_beats_a_chord() -> None:
    # a 20 m/s circle of radius 200 m sampled at 1 Hz
    w, r = 0.1, 200.0
    h = OwnshipHistory(50, max_gap_s=2.0, max_extrapolation_s=0.5)
    for t in range(0, 20):
        a = w * t
        h.add(fix(t, [r * np.sin(a), r * np.cos(a), 0], [r * w * np.cos(a), -r * w * np.sin(a), 0]))
    t = 7.5
    truth = np.array([r * np.sin(w * t), r * np.cos(w * t), 0])
    err = np.linalg.norm(state(h, t).position_enu_m - truth)
    chord = 0.5 * (
        np.array([r * np.sin(0.7), r * np.cos(0.7), 0])
        + np.array([r * np.sin(0.8), r * np.cos(0.8), 0])
    )
    assert err < 1e-3 and err < np.linalg.norm(chord - truth) / 100


def test_refusals() -> None:
    h = OwnshipHistory(4, max_gap_s=1.0, max_extrapolation_s=0.5)
    assert h.at(0.0) is OwnshipRefusal.NO_FIX
    h.add(fix(0.0, [0, 0, 0], [1, 0, 0]))
    h.add(fix(3.0, [3, 0, 0], [1, 0, 0]))
    assert h.at(1.0) is OwnshipRefusal.GAP_TOO_LONG
    assert h.at(-0.1) is OwnshipRefusal.BEFORE_HISTORY
    assert h.at(3.6) is OwnshipRefusal.BEYOND_EXTRAPOLATION
    np.testing.assert_allclose(state(h, 3.5).position_enu_m, [3.5, 0, 0])
    assert h.add(fix(3.0, [0, 0, 0], [0, 0, 0])) is FixRejection.DUPLICATE
    assert len(h) == 2


def test_a_late_fix_goes_in_its_place() -> None:
    h = OwnshipHistory(4, max_gap_s=1.0, max_extrapolation_s=0.5)
    for t in (0.0, 1.0, 3.0):
        assert h.add(fix(t, [t, 0, 0], [1, 0, 0])) is None
    assert h.at(2.0) is OwnshipRefusal.GAP_TOO_LONG
    assert h.add(fix(2.0, [2, 0, 0], [1, 0, 0])) is None  # late: between 1 and 3
    np.testing.assert_allclose(state(h, 2.5).position_enu_m, [2.5, 0, 0])
    assert h.last_time_s == 3.0 and len(h) == 4
    # full: a late fix newer than the oldest takes the oldest's room, an older one is refused
    assert h.add(fix(0.5, [0.5, 0, 0], [1, 0, 0])) is None
    assert len(h) == 4 and h.at(0.2) is OwnshipRefusal.BEFORE_HISTORY
    np.testing.assert_allclose(state(h, 0.75).position_enu_m, [0.75, 0, 0])
    assert h.add(fix(0.2, [0.2, 0, 0], [1, 0, 0])) is FixRejection.BEFORE_WINDOW
    assert h.add(fix(2.0, [9, 9, 9], [0, 0, 0])) is FixRejection.DUPLICATE
    assert h.add(fix(float("nan"), [0, 0, 0], [0, 0, 0])) is FixRejection.NOT_FINITE
    np.testing.assert_allclose(state(h, 2.0).position_enu_m, [2.0, 0, 0])  # the first kept


def test_history_is_bounded() -> None:
    h = OwnshipHistory(3, max_gap_s=1.0, max_extrapolation_s=0.5)
    for t in range(10):
        h.add(fix(float(t), [t, 0, 0], [1, 0, 0]))
    assert len(h) == 3 and h.at(6.5) is OwnshipRefusal.BEFORE_HISTORY
    with pytest.raises(ValueError):
        OwnshipHistory(1, 1.0, 1.0)


@given(
    order=st.permutations(list(range(12))),
    window=st.integers(2, 14),
)
def test_fixes_in_any_order_keep_a_sorted_window(order: list[int], window: int) -> None:
    """Whatever order the fixes come in, the history is time-ordered and bounded, holds only
    fixes it was given, and once it has room for all of them it is the in-order history."""
    h = OwnshipHistory(window, max_gap_s=10.0, max_extrapolation_s=0.5)
    for k in order:
        h.add(fix(0.5 * k, [k, 0, 0], [2, 0, 0]))
        times = list(h.times_s)
        assert times == sorted(set(times)) and len(times) <= window
        assert all(t / 0.5 in order for t in times)
    if window >= len(order):
        assert list(h.times_s) == [0.5 * k for k in range(12)]
        np.testing.assert_allclose(state(h, 2.25).position_enu_m, [4.5, 0, 0])
    else:
        assert h.last_time_s == 5.5  # the newest is always kept
