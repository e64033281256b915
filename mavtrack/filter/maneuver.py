"""The paper's maneuver detector, eqs (49)-(53): NIS summed over a sliding window.

Each step contributes its normalized innovation squared (3 dof); the sum over the last
``window`` steps is chi-square with ``3 * window`` dof while the filter is consistent. At or
above the threshold ``c`` (52) a maneuver is declared and the process noise is multiplied by the
fudge factor ("fledge factor", 10 in the paper) until the statistic falls back.

The window is kept as an array of the last ``window`` NIS values (oldest first) and a count of
how many are real; before the window is full, the sum is compared with the threshold for the
degrees of freedom it has so far, so the detector works from the first update.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import chi_square
from .models import MEAS_DIM, Array, BoolArray


def window_thresholds(window: int, confidence: float, dof_per_step: int = MEAS_DIM) -> Array:
    """c for 1..window values in the window: ``chi2.ppf(confidence, dof_per_step * n)``.

    For the paper's window of 5 at 99% the last entry is chi2.ppf(0.99, 15) = 30.58.
    """
    if window < 1:
        raise ValueError(f"window must be at least 1, got {window}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    dof = [dof_per_step * n for n in range(1, window + 1)]
    return np.array([chi_square.ppf(confidence, d) for d in dof], dtype=np.float64)


class Window(NamedTuple):
    """Sliding window: ``values`` (..., window) oldest first; ``filled`` (...) how many are real."""

    values: Array
    filled: NDArray[np.int64]


def empty_window(window: int, shape: tuple[int, ...] = ()) -> Window:
    return Window(np.zeros((*shape, window)), np.zeros(shape, dtype=np.int64))


def push(state: Window, nis: Array) -> Window:
    """Drop the oldest NIS, append the newest (53)."""
    values = np.concatenate([state.values[..., 1:], np.asarray(nis)[..., None]], axis=-1)
    filled = np.minimum(state.filled + 1, state.values.shape[-1])
    return Window(values, filled)


def push_one(state: Window, nis: float, thresholds: Array) -> tuple[Window, float, bool, float]:
    """:func:`push`, :func:`statistic`, :func:`declared` and :func:`test_ratio` for one track,
    in Python scalars (numpy's per-call overhead on 0-d arrays would be most of a one-track
    step's time)."""
    old = state.values.tolist()
    size = len(old)
    values = [*old[1:], nis]
    filled = min(int(state.filled) + 1, size)
    total = sum(values)  # in order, as np.sum adds so few values
    c = thresholds.item(max(filled, 1) - 1)
    values_array = np.array(values)
    values_array.setflags(write=False)  # a window is never written to: shared counts below
    window = tuple.__new__(Window, (values_array, _count(filled)))  # Window(...), faster
    return window, total, total >= c, total / c


_COUNTS: list[NDArray[np.int64]] = []


def _count(n: int) -> NDArray[np.int64]:
    """A read-only 0-d count, made once per value."""
    while len(_COUNTS) <= n:
        a = np.array(len(_COUNTS), dtype=np.int64)
        a.setflags(write=False)
        _COUNTS.append(a)
    return _COUNTS[n]


def statistic(state: Window) -> Array:
    """d (52): the sum of the NIS values in the window."""
    return np.asarray(np.sum(state.values, axis=-1), dtype=np.float64)


def declared(state: Window, thresholds: Array) -> BoolArray:
    """True where ``d >= c`` for the degrees of freedom the window holds."""
    return evaluate(state, thresholds)[2]


def evaluate(state: Window, thresholds: Array) -> tuple[Array, Array, BoolArray]:
    """(:func:`statistic`, :func:`threshold_ratio`, :func:`declared`), the sum taken once."""
    d = statistic(state)
    c = thresholds[np.maximum(state.filled, 1) - 1]
    real = state.filled > 0
    ratio = np.asarray(np.where(real, d / c, 0.0), dtype=np.float64)
    return d, ratio, np.asarray((d >= c) & real)


def threshold_ratio(state: Window, thresholds: Array) -> Array:
    """d / c: at or above 1 the test declares (PX4's test ratio); 0 for an empty window."""
    return evaluate(state, thresholds)[1]
