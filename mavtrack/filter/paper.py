"""The paper's filter as an estimator: predict, gate, update, maneuver test, eqs (42)-(53).

The state is the EKF's and the paper's sliding window; a declared maneuver multiplies the next
prediction's Q by the fudge factor. The gate protects the state, the window watches the sensor:
every NIS enters the window, gated or not, so that the onset of a turn (a run of large
innovations) is declared a maneuver instead of being rejected measurement after measurement.
While a maneuver is declared the gate is open and the inflated Q lets the estimate follow.

One track takes Python scalars for the flags and the window (numpy's per-call overhead on 0-d
arrays would be most of the step's time); a stack takes whole-array operations. Both compute the
same equations and agree to rounding (tests/filter/test_batch.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from . import maneuver
from .ekf import predict_relative, update
from .estimator import FALSE, TRUE, Report
from .measurement import Measurement
from .models import Array, BoolArray
from .params import FilterParams

_NO_MODES = np.zeros(0)
_NO_MODES.setflags(write=False)


class FilterState(NamedTuple):
    x: Array  # (..., 6) [vx, vy, vz, Rx, Ry, Rz], m/s and m, ENU
    p: Array  # (..., 6, 6)
    window: maneuver.Window  # last NIS values
    maneuver: BoolArray  # (...) declared after the last update (scales the next Q)


@dataclass(frozen=True)
class PaperFilter:
    """The paper's EKF with its maneuver detector; ``params`` as :class:`FilterParams`."""

    params: FilterParams = field(default_factory=FilterParams)
    name: str = "paper"

    @property
    def base(self) -> FilterParams:
        return self.params

    @property
    def mode_names(self) -> tuple[str, ...]:
        return ()

    def without_fudge(self) -> PaperFilter:
        """The same filter with Q never inflated: the straight-flight model alone."""
        return PaperFilter(replace(self.params, fudge_factor=1.0), self.name)

    def start(self, x: Array, p: Array) -> FilterState:
        """An empty window, no maneuver."""
        shape = x.shape[:-1]
        window = maneuver.empty_window(self.params.window, shape)
        return FilterState(x, p, window, np.zeros(shape, dtype=bool))

    def predict(
        self, state: FilterState, dt_s: float, observer_displacement_enu_m: Array
    ) -> FilterState:
        """(42)-(43) with the paper's F, b and Q; Q times the fudge factor while declared."""
        displacement = np.asarray(observer_displacement_enu_m, dtype=np.float64)
        params = self.params
        if state.x.ndim == 1:
            q_weight: Array | float = params.sigma_w_mps2**2 * (
                params.fudge_factor if bool(state.maneuver) else 1.0
            )
        else:
            q_weight = params.sigma_w_mps2**2 * np.where(state.maneuver, params.fudge_factor, 1.0)
        x, p = predict_relative(state.x, state.p, dt_s, q_weight, displacement)
        return FilterState(x, p, state.window, state.maneuver)

    def update(self, prior: FilterState, measurement: Measurement) -> tuple[FilterState, Report]:
        """(44)-(46), the outlier gate, and the window's test (52)-(53)."""
        if prior.x.ndim == 1:
            return self._update_one(prior, measurement)
        params = self.params
        upd = update(prior.x, prior.p, measurement)
        gated = (upd.nis > params.gate_nis) & ~prior.maneuver
        accepted = ~gated
        x = np.where(accepted[..., None], upd.x, prior.x)
        p = np.where(accepted[..., None, None], upd.p, prior.p)
        window = maneuver.push(prior.window, upd.nis)
        statistic = maneuver.statistic(window)
        ratio = maneuver.threshold_ratio(window, params.thresholds)
        declared = maneuver.declared(window, params.thresholds)
        modes = np.zeros((*declared.shape, 0))
        report = Report(
            upd.nis, statistic, ratio, accepted, gated, declared, modes, np.zeros_like(declared)
        )
        return FilterState(x, p, window, declared), report

    def _update_one(
        self, prior: FilterState, measurement: Measurement
    ) -> tuple[FilterState, Report]:
        params = self.params
        upd = update(prior.x, prior.p, measurement)
        nis = float(upd.nis)
        gated = nis > params.gate_nis and not bool(prior.maneuver)
        x, p = (prior.x, prior.p) if gated else (upd.x, upd.p)
        window, statistic, declared, ratio = maneuver.push_one(prior.window, nis, params.thresholds)
        flag = TRUE if declared else FALSE
        report = Report(
            upd.nis,
            np.array(statistic),
            np.array(ratio),
            FALSE if gated else TRUE,
            TRUE if gated else FALSE,
            flag,
            _NO_MODES,
            FALSE,
        )
        return FilterState(x, p, window, flag), report

    def mode_probabilities(self, state: FilterState) -> Array:
        return _NO_MODES if state.x.ndim == 1 else np.zeros((*state.x.shape[:-1], 0))
