"""Many runs at once: the paper's filter over stacked arrays, for Monte Carlo.

All runs share the measurement times (one scenario, many noise seeds); the per-run arrays are
stacked on the first axis. The step is :func:`mavtrack.filter.step.step`, the same function the
one-track path calls (on a stack it takes its whole-array branch), so the two agree to rounding.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import initiation
from .models import MEAS_DIM, STATE_DIM, Array, BoolArray
from .params import FilterParams
from .step import FilterState, start, step


class BatchResult(NamedTuple):
    """Per run and time step; NaN (or False) where no estimate exists yet."""

    x: Array  # (N, T, 6)
    p: Array | None  # (N, T, 6, 6), or None when not stored
    nis: Array  # (N, T)
    statistic: Array  # (N, T)
    maneuver: BoolArray  # (N, T)
    accepted: BoolArray  # (N, T)
    gated: BoolArray  # (N, T)


def initiate(
    times_s: Array, z: Array, r: Array, observer_enu_m: Array, params: FilterParams
) -> tuple[int, Array, Array]:
    """X(0|0), P(0|0) from the first measurement(s): (index of the estimate, x, P)."""
    if params.initiation == "two_point":
        x, p = initiation.two_point(
            z[..., 0, :],
            r[..., 0, :, :],
            z[..., 1, :],
            r[..., 1, :, :],
            float(times_s[1] - times_s[0]),
            observer_enu_m[..., 1, :] - observer_enu_m[..., 0, :],
        )
        return 1, x, p
    x, p = initiation.single_point(z[..., 0, :], r[..., 0, :, :], params.init_speed_sigma_mps)
    return 0, x, p


def run(
    times_s: Array,
    z: Array,
    r: Array,
    observer_enu_m: Array,
    params: FilterParams,
    store_covariance: bool = True,
) -> BatchResult:
    """Filter N runs of T measurements.

    times_s (T,); z (N, T, 3) as [range_m, bearing_rad, elevation_rad]; r (N, T, 3, 3);
    observer_enu_m (N, T, 3): the observer's position at each measurement time.
    """
    n_runs, n_steps = z.shape[0], z.shape[1]
    if z.shape[2] != MEAS_DIM or times_s.shape != (n_steps,):
        raise ValueError(f"shapes do not match: times {times_s.shape}, z {z.shape}")
    # Filled time-major, one contiguous row per step (a run-major write per step scatters over
    # the whole array), and turned run-major once at the end.
    xs = np.full((n_steps, n_runs, STATE_DIM), np.nan)
    ps = np.full((n_steps, n_runs, STATE_DIM, STATE_DIM), np.nan) if store_covariance else None
    nis = np.full((n_steps, n_runs), np.nan)
    stat = np.full((n_steps, n_runs), np.nan)
    flags = {
        name: np.zeros((n_steps, n_runs), dtype=bool) for name in ("maneuver", "accepted", "gated")
    }

    k0, x0, p0 = initiate(times_s, z, r, observer_enu_m, params)
    state: FilterState = start(x0, p0, params)
    xs[k0] = state.x
    if ps is not None:
        ps[k0] = state.p
    flags["accepted"][: k0 + 1] = True
    for k in range(k0 + 1, n_steps):
        dt_s = float(times_s[k] - times_s[k - 1])
        displacement = observer_enu_m[:, k] - observer_enu_m[:, k - 1]
        r_k = np.ascontiguousarray(r[:, k])  # R is often broadcast: products on copies are faster
        state, rep = step(state, dt_s, np.ascontiguousarray(z[:, k]), r_k, displacement, params)
        xs[k] = state.x
        if ps is not None:
            ps[k] = state.p
        nis[k], stat[k] = rep.nis, rep.statistic
        flags["maneuver"][k], flags["accepted"][k], flags["gated"][k] = (
            rep.maneuver,
            rep.accepted,
            rep.gated,
        )

    def run_major(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.swapaxes(a, 0, 1))

    return BatchResult(
        run_major(xs),
        None if ps is None else run_major(ps),
        run_major(nis),
        run_major(stat),
        run_major(flags["maneuver"]),
        run_major(flags["accepted"]),
        run_major(flags["gated"]),
    )
