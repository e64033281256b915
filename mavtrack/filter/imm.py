"""The interacting multiple model (IMM) estimator: a straight mode and maneuvering modes.

Blom and Bar-Shalom's IMM (IEEE TAC 33(8), 1988; Bar-Shalom, Li and Kirubarajan, *Estimation
with Applications to Tracking and Navigation*, 2001, section 11.6.6) over the modes of
:class:`~mavtrack.filter.imm_params.ImmParams`. The measurement model, the outlier gate and the
initiation are the paper's: the gate rejects a measurement whose NIS (against the mode-mixed
prediction) exceeds ``chi2.ppf(gate_confidence, 3)`` unless the paper's sliding chi-square
window on the same NIS has fired, which opens the gate. No Q is inflated: following the turn is
the mode probabilities' job.

One cycle (the book's eqs. 11.6.6-8 to 11.6.6-28), ``predict`` doing 1-3 and ``update`` 3-5:
1. mixing probabilities ``mu_i|j = Pi_ij mu_i / c_j`` with ``c_j = sum_i Pi_ij mu_i``;
2. each mode's mixed initial condition ``x0_j = sum_i mu_i|j x_i`` and its covariance with the
   spread of the means;
3. mode-matched Kalman predict and EKF update; likelihood ``L_j = N(nu_j; 0, S_j)``;
4. mode probabilities ``mu_j = c_j L_j / sum_l c_l L_l``;
5. the combined estimate and covariance (moment matching), which is what is reported.
A prior is an :class:`ImmState` whose modes are the mode-matched predictions and whose
probabilities are the predicted ``c``; its x, P are their combination (what a coast reports).

One track loops over the modes with the one-track EKF update (numpy's per-call overhead on
(M, 6, 6) stacks would dominate); a stack works on whole arrays. Both agree to rounding
(tests/filter/test_imm.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import maneuver, scalar
from .ekf import update
from .estimator import FALSE, TRUE, Report
from .imm_params import CV, OverModes
from .linalg import (
    inverse_symmetric_3x3_one,
    log_det_spd,
    mahalanobis_sq,
    moments,
    quadratic_form_3,
    symmetrize,
)
from .measurement import Measurement
from .models import Array, BoolArray, observer_control


class ImmState(NamedTuple):
    x: Array  # (..., 6) combined estimate [vx, vy, vz, Rx, Ry, Rz], m/s and m, ENU
    p: Array  # (..., 6, 6) combined covariance
    mode_x: Array  # (..., M, 6) mode-conditioned estimates, in the order of params.modes
    mode_p: Array  # (..., M, 6, 6)
    mode_probabilities: Array  # (..., M)
    window: maneuver.Window  # the paper's sliding window on the IMM's NIS
    gate_open: BoolArray  # (...) the window fired after the last update


@dataclass(frozen=True)
class Imm(OverModes):
    """The IMM over ``params.modes``."""

    name: str = "imm"

    def start(self, x: Array, p: Array, gate_open: bool = False) -> ImmState:
        """Every mode at the initial estimate, mu at the chain's stationary probabilities;
        ``gate_open`` starts with the gate open (a restart inside a maneuver)."""
        shape, n = x.shape[:-1], self.params.n_modes
        return ImmState(
            x,
            p,
            np.repeat(x[..., None, :], n, axis=-2),
            np.repeat(p[..., None, :, :], n, axis=-3),
            np.broadcast_to(self.params.stationary, (*shape, n)).copy(),
            maneuver.empty_window(self.params.base.window, shape),
            np.full(shape, gate_open, dtype=bool),
        )

    def predict(self, state: ImmState, dt_s: float, observer_displacement_enu_m: Array) -> ImmState:
        """Steps 1-3 up to the prediction: each mode's from its mixed start, with its F and Q."""
        pi, f, q = self.params.models(dt_s)
        mu = state.mode_probabilities
        u = observer_control(np.asarray(observer_displacement_enu_m, dtype=np.float64))
        if state.x.ndim == 1:
            c = mu.dot(pi)
            w = mu[:, None] * pi / c[None, :]  # w[i, j] = mu_i|j
            x_pred = np.empty_like(state.mode_x)
            p_pred = np.empty_like(state.mode_p)
            for j in range(mu.shape[0]):
                x0, p0 = moments(w[:, j], state.mode_x, state.mode_p)
                fj = f[j]
                x_pred[j] = fj.dot(x0) + u
                pp = fj.dot(p0).dot(fj.T) + q[j]
                p_pred[j] = 0.5 * (pp + pp.T)
        else:
            c = mu @ pi  # c_j = sum_i mu_i Pi_ij
            w = mu[..., :, None] * pi / c[..., None, :]
            wt = np.swapaxes(w, -1, -2)  # (..., j, i): one mixture per target mode j
            x0, p0 = moments(wt, state.mode_x[..., None, :, :], state.mode_p[..., None, :, :, :])
            x_pred = np.einsum("jmn,...jn->...jm", f, x0) + u[..., None, :]
            p_pred = symmetrize(f @ p0 @ np.swapaxes(f, -1, -2) + q)
        x, p = moments(c, x_pred, p_pred)
        return ImmState(x, p, x_pred, p_pred, c, state.window, state.gate_open)

    def update(self, prior: ImmState, measurement: Measurement) -> tuple[ImmState, Report]:
        state, report, _ = self.update_modes(prior, measurement)
        return state, report

    def update_modes(
        self, prior: ImmState, measurement: Measurement
    ) -> tuple[ImmState, Report, Array]:
        """:meth:`update`, and each mode's own NIS (..., M) against its prediction."""
        if prior.x.ndim == 1:
            return self._update_one(prior, measurement)
        c = prior.mode_probabilities
        per_mode = Measurement(
            np.asarray(measurement.z)[..., None, :],
            np.asarray(measurement.r)[..., None, :, :],
            measurement.model.expand(),
        )
        upd = update(prior.mode_x, prior.mode_p, per_mode)
        # the paper's gate and window, on the NIS of the mixed prediction
        nu_bar, s_bar = moments(c, upd.innovation, upd.innovation_cov)
        nis = mahalanobis_sq(nu_bar, s_bar)
        gated = (nis > self.params.base.gate_nis) & ~prior.gate_open
        accepted = ~gated
        # 4. mode probabilities, in logs (the likelihoods of a wrong mode underflow)
        log_l = -0.5 * (upd.nis + log_det_spd(upd.innovation_cov))
        weights = c * np.exp(log_l - np.max(log_l, axis=-1, keepdims=True))
        mu = np.where(accepted[..., None], weights / np.sum(weights, axis=-1, keepdims=True), c)
        mode_x = np.where(accepted[..., None, None], upd.x, prior.mode_x)
        mode_p = np.where(accepted[..., None, None, None], upd.p, prior.mode_p)
        # 5. combination
        x, p = moments(mu, mode_x, mode_p)
        window = maneuver.push(prior.window, nis)
        thresholds = self.params.base.thresholds
        statistic, ratio, declared = maneuver.evaluate(window, thresholds)
        report = Report(
            nis,
            statistic,
            ratio,
            accepted,
            gated,
            np.asarray(mu[..., CV] < 0.5),
            mu,
            np.zeros_like(declared),
        )
        return ImmState(x, p, mode_x, mode_p, mu, window, declared), report, upd.nis

    def _update_one(
        self, prior: ImmState, measurement: Measurement
    ) -> tuple[ImmState, Report, Array]:
        c = prior.mode_probabilities
        n_modes = c.shape[0]
        # each mode's EKF update in floats (:func:`.scalar.update`), the arrays made once
        z0, z1, z2 = measurement.z.tolist()
        r, model = measurement.r, measurement.model
        mode_xs = prior.mode_x.tolist()
        mode_ps = prior.mode_p.reshape(n_modes, 36).tolist()
        xs, ps, nus, ss, nises, log_ls = [], [], [], [], [], []
        for j in range(n_modes):
            xj, pj, nuj, (a, b, cc, d, e, f), nis_j, det = scalar.update(
                tuple(mode_xs[j]), tuple(mode_ps[j]), (z0, z1, z2), r, model
            )
            xs.append(xj)
            ps.append(pj)
            nus.append(nuj)
            ss.append(((a, b, cc), (b, d, e), (cc, e, f)))
            nises.append(nis_j)
            log_ls.append(-0.5 * (nis_j + _log(det)))
        x_upd = np.array(xs)
        p_upd = np.array(ps).reshape(n_modes, 6, 6)
        nu, s = np.array(nus), np.array(ss)
        mode_nis, log_l = np.array(nises), np.array(log_ls)
        nu_bar, s_bar = moments(c, nu, s)
        (a, b, cc), (_, d, e), (_, _, f) = s_bar.tolist()
        nis = quadratic_form_3(inverse_symmetric_3x3_one(a, b, cc, d, e, f), *nu_bar.tolist())
        gated = nis > self.params.base.gate_nis and not bool(prior.gate_open)
        if gated:
            mu, mode_x, mode_p = c, prior.mode_x, prior.mode_p
        else:
            weights = c * np.exp(log_l - log_l.max())
            mu, mode_x, mode_p = weights / weights.sum(), x_upd, p_upd
        x, p = moments(mu, mode_x, mode_p)
        window, statistic, declared, ratio = maneuver.push_one(
            prior.window, nis, self.params.base.thresholds
        )
        flag = TRUE if declared else FALSE
        report = Report(
            np.asarray(nis),
            np.asarray(statistic),
            np.asarray(ratio),
            TRUE if not gated else FALSE,
            TRUE if gated else FALSE,
            TRUE if mu[CV] < 0.5 else FALSE,
            mu,
            FALSE,
        )
        return ImmState(x, p, mode_x, mode_p, mu, window, flag), report, mode_nis

    def mode_probabilities(self, state: ImmState) -> Array:
        return state.mode_probabilities


def _log(value: float) -> float:
    """``np.log`` for one float: -inf at 0 and NaN below (a singular S), never ValueError."""
    if value > 0.0:
        return math.log(value)
    return -math.inf if value == 0.0 else math.nan
