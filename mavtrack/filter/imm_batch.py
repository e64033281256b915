"""Many runs at once through the IMM, for Monte Carlo: the counterpart of :mod:`.batch`.

The initiation is the paper's (:func:`mavtrack.filter.batch.initiate`) and the step is
:func:`mavtrack.filter.imm.imm_step`, the function a one-track IMM would use.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .batch import BatchResult, initiate
from .imm import ImmParams, ImmState, imm_start, imm_step
from .models import MEAS_DIM, STATE_DIM, Array


class ImmBatchResult(NamedTuple):
    batch: BatchResult  # the same arrays as the paper's filter gives; maneuver: P(cv) < 0.5
    mode_probabilities: Array  # (N, T, M) in the order of params.modes; NaN before the first
    gate_open: Array  # (N, T) bool: the window declared a maneuver (the gate is open)


def run_imm(
    times_s: Array,
    z: Array,
    r: Array,
    observer_enu_m: Array,
    params: ImmParams,
    store_covariance: bool = True,
) -> ImmBatchResult:
    """Filter N runs of T measurements with the IMM; arguments as :func:`.batch.run`."""
    n_runs, n_steps = z.shape[0], z.shape[1]
    if z.shape[2] != MEAS_DIM or times_s.shape != (n_steps,):
        raise ValueError(f"shapes do not match: times {times_s.shape}, z {z.shape}")
    xs = np.full((n_runs, n_steps, STATE_DIM), np.nan)
    ps = np.full((n_runs, n_steps, STATE_DIM, STATE_DIM), np.nan) if store_covariance else None
    mus = np.full((n_runs, n_steps, params.n_modes), np.nan)
    nis = np.full((n_runs, n_steps), np.nan)
    stat = np.full((n_runs, n_steps), np.nan)
    flags = {
        name: np.zeros((n_runs, n_steps), dtype=bool)
        for name in ("maneuver", "accepted", "gated", "gate_open")
    }

    k0, x0, p0 = initiate(times_s, z, r, observer_enu_m, params.base)
    state: ImmState = imm_start(x0, p0, params)
    xs[:, k0] = state.x
    mus[:, k0] = state.mode_probabilities
    if ps is not None:
        ps[:, k0] = state.p
    flags["accepted"][:, : k0 + 1] = True
    for k in range(k0 + 1, n_steps):
        dt_s = float(times_s[k] - times_s[k - 1])
        displacement = observer_enu_m[:, k] - observer_enu_m[:, k - 1]
        state, rep = imm_step(state, dt_s, z[:, k], r[:, k], displacement, params)
        xs[:, k] = state.x
        mus[:, k] = rep.mode_probabilities
        if ps is not None:
            ps[:, k] = state.p
        nis[:, k], stat[:, k] = rep.nis, rep.statistic
        for name in flags:
            flags[name][:, k] = getattr(rep, name)
    batch = BatchResult(xs, ps, nis, stat, flags["maneuver"], flags["accepted"], flags["gated"])
    return ImmBatchResult(batch, mus, flags["gate_open"])
