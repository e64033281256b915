"""One track's IMM cycle, the arithmetic of :func:`mavtrack.filter.imm.imm_step` without stacks.

The stacked cycle spends most of its time in numpy's per-call overhead on (M, 6, 6) arrays (a
few microseconds a call, some forty calls). For one track (the service, a replay) this runs the
same equations mode by mode: each mode's update is :func:`mavtrack.filter.ekf.update`'s
one-track path (plain floats for the 3-vectors and S^-1), the mixing and the moments are a few
small matrix products, the determinants and the 3x3 inverse are written out. Both paths agree
to rounding (tests/filter/test_imm.py); ``imm_step`` picks this one for a single track.
"""

from __future__ import annotations

import math

import numpy as np

from . import maneuver
from .ekf import _update_one
from .imm import CV, ImmParams, ImmReport, ImmState
from .models import Array, observer_control


def _moments(weights: Array, xs: Array, ps: Array) -> tuple[Array, Array]:
    """``x = sum w x_i``, ``P = sum w (P_i + (x_i - x)(x_i - x)^T)``, P symmetrized."""
    n = xs.shape[-1]
    x = weights.dot(xs)
    d = xs - x
    p = weights.dot(ps.reshape(-1, n * n)).reshape(n, n) + (d.T * weights).dot(d)
    return x, 0.5 * (p + p.T)


def _det3(s: Array) -> float:
    (a, b, c), (_, d, e), (_, _, f) = s.tolist()
    det: float = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d)
    return det


def _solve3(s: Array, v: Array) -> Array:
    """S^-1 v for a symmetric 3x3 S, by its cofactors (as ``inverse_symmetric_3x3``)."""
    (a, b, c), (_, d, e), (_, _, f) = s.tolist()
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    inv_det = 1.0 / (a * c00 + b * c01 + c * c02)
    v0, v1, v2 = v.tolist()
    return np.array(
        [
            (c00 * v0 + c01 * v1 + c02 * v2) * inv_det,
            (c01 * v0 + c11 * v1 + c12 * v2) * inv_det,
            (c02 * v0 + c12 * v1 + c22 * v2) * inv_det,
        ]
    )


def imm_step_one(
    state: ImmState,
    dt_s: float,
    z: Array,
    r: Array,
    observer_displacement_enu_m: Array,
    params: ImmParams,
    sensor_rotation: Array | None = None,
) -> tuple[ImmState, ImmReport]:
    """:func:`mavtrack.filter.imm.imm_step` for one track (x of shape (6,))."""
    pi, f, q = params.models(dt_s)
    mu = state.mode_probabilities
    n_modes = mu.shape[0]
    # 1-2. mixing probabilities and each mode's mixed start
    c = mu.dot(pi)
    w = mu[:, None] * pi / c[None, :]  # w[i, j] = mu_i|j
    u = observer_control(observer_displacement_enu_m)
    rotation = None if sensor_rotation is None else np.asarray(sensor_rotation)
    z = np.asarray(z, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    x_pred = np.empty((n_modes, 6))
    p_pred = np.empty((n_modes, 6, 6))
    x_upd = np.empty((n_modes, 6))
    p_upd = np.empty((n_modes, 6, 6))
    nu = np.empty((n_modes, 3))
    s = np.empty((n_modes, 3, 3))
    log_l = np.empty(n_modes)
    for j in range(n_modes):
        x0, p0 = _moments(w[:, j], state.mode_x, state.mode_p)
        # 3. the mode's prediction and the paper's update
        fj = f[j]
        xp = fj.dot(x0) + u
        pp = fj.dot(p0).dot(fj.T) + q[j]
        pp = 0.5 * (pp + pp.T)
        upd = _update_one(xp, pp, z, r, rotation)
        x_pred[j], p_pred[j], x_upd[j], p_upd[j] = xp, pp, upd.x, upd.p
        nu[j], s[j] = upd.innovation, upd.innovation_cov
        log_l[j] = -0.5 * (float(upd.nis) + math.log(_det3(upd.innovation_cov)))

    # the gate and the window, on the NIS of the mode-mixed prediction
    nu_bar, s_bar = _moments(c, nu, s)
    nis = float(nu_bar.dot(_solve3(s_bar, nu_bar)))
    gated = nis > params.base.gate_nis and not bool(state.gate_open)
    accepted = not gated

    # 4. mode probabilities, in logs; 5. the combination
    if accepted:
        weights = c * np.exp(log_l - log_l.max())
        mu_new, mode_x, mode_p = weights / weights.sum(), x_upd, p_upd
    else:
        mu_new, mode_x, mode_p = c, x_pred, p_pred
    x, p = _moments(mu_new, mode_x, mode_p)
    window, statistic, gate_open = maneuver.push_one(state.window, nis, params.base.thresholds)
    declared = np.asarray(gate_open)
    report = ImmReport(
        np.asarray(nis),
        np.asarray(statistic),
        np.asarray(mu_new[CV] < 0.5),
        np.asarray(accepted),
        np.asarray(gated),
        np.asarray(1.0),
        mu_new,
        declared,
    )
    return ImmState(x, p, mode_x, mode_p, mu_new, window, declared), report
