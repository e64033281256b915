"""Many runs at once through any estimator, for Monte Carlo: the one driver.

All runs share the measurement times (one scenario, many noise seeds); the per-run arrays are
stacked on the first axis. Each step is the estimator's ``predict`` and ``update`` on the whole
stack, the functions a one-track tracker calls, so a run here and a live track agree to rounding.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from .estimator import Estimator, Report
from .initiation import initiate_runs
from .measurement import Measurement, range_bearing_elevation
from .models import MEAS_DIM, STATE_DIM, Array, BoolArray


class Run(NamedTuple):
    """Per run and time step; NaN (or False) where no estimate exists yet."""

    x: Array  # (N, T, 6)
    p: Array | None  # (N, T, 6, 6), or None when not stored
    nis: Array  # (N, T)
    statistic: Array  # (N, T)
    test_ratio: Array  # (N, T)
    accepted: BoolArray  # (N, T)
    gated: BoolArray  # (N, T)
    maneuver: BoolArray  # (N, T): Report.maneuver
    mode_probabilities: Array  # (N, T, M); M = 0 for a single model
    structure_changed: BoolArray  # (N, T)
    mode_names: tuple[str, ...] = ()


_FLAGS = ("accepted", "gated", "maneuver", "structure_changed")
_VALUES = ("nis", "statistic", "test_ratio")


def run(
    estimator: Estimator[Any],
    times_s: Array,
    z: Array,
    r: Array,
    observer_enu_m: Array,
    store_covariance: bool = True,
    on_step: Callable[[int, int], None] | None = None,
) -> Run:
    """Filter N runs of T measurements of the paper's sensor.

    times_s (T,); z (N, T, 3) as [range_m, bearing_rad, elevation_rad]; r (N, T, 3, 3);
    observer_enu_m (N, T, 3): the observer's position at each measurement time. ``on_step``
    (a progress line) is called after each step with the steps done and T.
    """
    n_runs, n_steps = z.shape[0], z.shape[1]
    if z.shape[2] != MEAS_DIM or times_s.shape != (n_steps,):
        raise ValueError(f"shapes do not match: times {times_s.shape}, z {z.shape}")

    def measurement(k: int) -> Measurement:
        # R is often broadcast: products on contiguous copies are faster
        return range_bearing_elevation(np.ascontiguousarray(z[:, k]), np.ascontiguousarray(r[:, k]))

    # Filled time-major, one contiguous row per step (a run-major write per step scatters over
    # the whole array), and turned run-major once at the end.
    n_modes = len(estimator.mode_names)
    xs = np.full((n_steps, n_runs, STATE_DIM), np.nan)
    ps = np.full((n_steps, n_runs, STATE_DIM, STATE_DIM), np.nan) if store_covariance else None
    mus = np.full((n_steps, n_runs, n_modes), np.nan)
    values = {name: np.full((n_steps, n_runs), np.nan) for name in _VALUES}
    flags = {name: np.zeros((n_steps, n_runs), dtype=bool) for name in _FLAGS}

    first = [measurement(k) for k in range(min(2, n_steps))]
    k0, x0, p0 = initiate_runs(times_s, first, observer_enu_m, estimator.base)
    state = estimator.start(x0, p0)
    xs[k0] = x0
    if ps is not None:
        ps[k0] = p0
    mus[k0] = estimator.mode_probabilities(state)
    flags["accepted"][: k0 + 1] = True
    for k in range(k0 + 1, n_steps):
        dt_s = float(times_s[k] - times_s[k - 1])
        displacement = observer_enu_m[:, k] - observer_enu_m[:, k - 1]
        prior = estimator.predict(state, dt_s, displacement)
        state, rep = estimator.update(prior, measurement(k))
        xs[k] = state.x
        if ps is not None:
            ps[k] = state.p
        _record(rep, k, values, flags, mus)
        if on_step is not None:
            on_step(k + 1, n_steps)

    def run_major(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.swapaxes(a, 0, 1))

    return Run(
        run_major(xs),
        None if ps is None else run_major(ps),
        run_major(values["nis"]),
        run_major(values["statistic"]),
        run_major(values["test_ratio"]),
        run_major(flags["accepted"]),
        run_major(flags["gated"]),
        run_major(flags["maneuver"]),
        run_major(mus),
        run_major(flags["structure_changed"]),
        estimator.mode_names,
    )


def _record(
    rep: Report,
    k: int,
    values: dict[str, Array],
    flags: dict[str, np.ndarray],
    mus: Array,
) -> None:
    for name in _VALUES:
        values[name][k] = getattr(rep, name)
    for name in _FLAGS:
        flags[name][k] = getattr(rep, name)
    mus[k] = rep.mode_probabilities
