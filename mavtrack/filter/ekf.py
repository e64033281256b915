"""Extended Kalman filter predict and update, eqs (42)-(46), as pure functions.

Every function takes and returns arrays; nothing is stored. They work on one state ``x`` (6,)
with ``P`` (6, 6) or on a stack of states (N, 6) with (N, 6, 6), which is how
:mod:`mavtrack.filter.monte_carlo` runs many Monte Carlo runs at once.

Speed (``mavtrack bench``): numpy's per-call overhead (about a microsecond) dominates on 6x6
arrays, so one track takes the float kernels of :mod:`.scalar` (the structure of F and H written
out, the Joseph form on the upper triangle), and a stack uses the structure of the model: H's
velocity columns are zero, S is 3x3 and inverted by its cofactors (``np.linalg.solve`` loops a
LAPACK call per matrix), and the paper's transition is applied as block formulas. The stacked
path is the reference: both compute the same equations and agree to rounding over whole
scenario runs (tests/filter/test_one_track_path.py, tests/filter/test_scalar.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import scalar
from .linalg import inverse_symmetric_3x3, symmetrize
from .measurement import Measurement
from .models import STATE_DIM, Array

_EYE6 = np.eye(STATE_DIM)
_EYE6.setflags(write=False)
# where Q (26)-(30) is not zero, in a flattened 6x6: the diagonals of its four 3x3 blocks
_Q_FLAT_INDEX = np.array(
    [
        6 * i + j
        for rows, cols in ((0, 0), (0, 3), (3, 0), (3, 3))
        for i, j in ((rows + k, cols + k) for k in range(3))
    ]
)


def predict(x: Array, p: Array, f: Array, q: Array, u: Array | None = None) -> tuple[Array, Array]:
    """Time update (42)-(43): ``x = F x + b``, ``P = F P F^T + Q``."""
    x_pred = x @ f.T
    if u is not None:
        x_pred = x_pred + u
    p_pred = symmetrize(f @ p @ f.T + q)
    return x_pred, p_pred


def predict_relative(
    x: Array, p: Array, dt_s: float, q_weight: Array | float, displacement_enu_m: Array
) -> tuple[Array, Array]:
    """:func:`predict` for the paper's own F (24), b (25) and Q (26)-(30), without forming them.

    F = [[I, 0], [dt I, I]]; ``Q = w Gamma Gamma^T`` adds ``w dt^2``, ``w dt^3 / 2`` and
    ``w dt^4 / 4`` on the diagonals of its 3x3 blocks, ``w`` being ``sigma_w^2`` times the
    maneuver's fudge factor (``q_weight``, a scalar or one per track); ``x = [v, R + dt v - d]``.
    """
    if x.ndim == 1:
        return _predict_relative_one(x, p, dt_s, float(q_weight), displacement_enu_m)
    x_pred = x.copy()
    x_pred[..., 3:] = (x[..., 3:] + dt_s * x[..., :3]) - displacement_enu_m
    f = _EYE6.copy()
    f[3, 0] = f[4, 1] = f[5, 2] = dt_s
    p_pred = f @ p @ np.ascontiguousarray(f.T)  # a stack of 6x6 products beats block slices
    half_dt2 = 0.5 * dt_s**2
    w = np.asarray(q_weight, dtype=np.float64)[..., None]
    q_diagonals = np.array([dt_s * dt_s, dt_s * half_dt2, dt_s * half_dt2, half_dt2 * half_dt2])
    flat = p_pred.reshape((*p_pred.shape[:-2], STATE_DIM * STATE_DIM))
    flat[..., _Q_FLAT_INDEX] += w * np.repeat(q_diagonals, 3)
    return x_pred, symmetrize(p_pred)


def _predict_relative_one(
    x: Array, p: Array, dt_s: float, w: float, displacement_enu_m: Array
) -> tuple[Array, Array]:
    """:func:`predict_relative` for one track, in floats (:func:`.scalar.predict_paper`)."""
    d0, d1, d2 = displacement_enu_m.tolist()
    xs, ps = scalar.floats(x, p, None)
    out = scalar.arrays(*scalar.predict_paper(xs, ps, dt_s, w, (d0, d1, d2)))
    return out.x_array, out.p_array


class Update(NamedTuple):
    """The posterior of a measurement update and the quantities that judge it."""

    x: Array  # posterior state
    p: Array  # posterior covariance (Joseph form)
    innovation: Array  # nu = z - h(x_pred), bearing wrapped (50)
    innovation_cov: Array  # S = H P H^T + R (51)
    nis: Array  # nu^T S^-1 nu (49): chi-square, 3 dof, when the filter is consistent


def update(x_pred: Array, p_pred: Array, measurement: Measurement) -> Update:
    """Measurement update (44)-(46) with the Jacobian evaluated at the prediction.

    G = P H^T S^-1 with S = H P H^T + R (44, whose printed Phi^T is H^T);
    x = x_pred + G nu (45); P = (I - G H) P (I - G H)^T + G R G^T (46, in Joseph form, which
    stays symmetric positive definite where the short form (I - G H) P loses it to rounding).
    The model (:mod:`.measurement`) gives h(x) and H = [0 | H_R]: no measurement depends on the
    velocity, so only P's position columns enter P H^T.
    """
    if x_pred.ndim == 1:
        return _update_one(x_pred, p_pred, measurement)
    z, r, model = measurement
    z_pred, h_pos = model.linearize(x_pred)
    nu = model.residual(z, z_pred)
    ph_t = p_pred[..., 3:] @ np.ascontiguousarray(np.swapaxes(h_pos, -1, -2))  # P H^T
    s = symmetrize(h_pos @ ph_t[..., 3:, :] + r)
    s_inv = inverse_symmetric_3x3(s)  # S is 3x3: the adjugate, not a LAPACK call per matrix
    gain = ph_t @ s_inv
    nis = np.einsum("...i,...ij,...j->...", nu, s_inv, nu)
    x_post = x_pred + np.einsum("...ij,...j->...i", gain, nu)
    # Joseph form (46) by blocks: with G H = [0 | K], K = G H_R (6x3), (I - G H) A = A - K A_R
    # where A_R are A's position rows, so neither I - G H nor a 6x6 product is formed.
    k = gain @ h_pos
    k_t = np.ascontiguousarray(np.swapaxes(k, -1, -2))
    left = p_pred - k @ p_pred[..., 3:, :]  # (I - G H) P
    joseph = left - left[..., 3:] @ k_t  # ((I - G H) P) (I - G H)^T
    gain_t = np.ascontiguousarray(np.swapaxes(gain, -1, -2))
    p_post = symmetrize(joseph + (gain @ r) @ gain_t)
    return Update(x_post, p_post, nu, s, np.asarray(nis, dtype=np.float64))


def _update_one(x_pred: Array, p_pred: Array, measurement: Measurement) -> Update:
    """:func:`update` for one track, in floats (:func:`.scalar.update`)."""
    z, r, model = measurement
    z0, z1, z2 = z.tolist()
    xs, ps = scalar.floats(x_pred, p_pred, None)
    x, p, nu, (a, b, c, d, e, f), nis, _ = scalar.update(xs, ps, (z0, z1, z2), r, model)
    s = np.array([[a, b, c], [b, d, e], [c, e, f]])
    out = scalar.arrays(x, p)
    return Update(out.x_array, out.p_array, np.array(nu), s, np.asarray(nis))
