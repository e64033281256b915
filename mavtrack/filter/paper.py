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

import functools
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from . import maneuver, scalar
from .ekf import predict_relative, update
from .estimator import FALSE, TRUE, Report
from .measurement import Measurement
from .models import Array, BoolArray
from .params import FilterParams

_NO_MODES = np.zeros(0)
_NO_MODES.setflags(write=False)
# a NamedTuple made from its tuple of fields without its Python-level __new__ (one-track path)
_new = tuple.__new__


class FilterState(NamedTuple):
    x: Array  # (..., 6) [vx, vy, vz, Rx, Ry, Rz], m/s and m, ENU
    p: Array  # (..., 6, 6)
    window: maneuver.Window  # last NIS values
    maneuver: BoolArray  # (...) declared after the last update (scales the next Q)
    # one track: x and P as floats, beside the arrays made of them (None: read the arrays)
    floats: scalar.Floats | None = None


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

    @functools.cached_property
    def _q_weights(self) -> tuple[float, float]:
        """Q's weight ``sigma_w^2``, nominal and times the fudge factor (one track)."""
        nominal = self.params.sigma_w_mps2**2
        return nominal, nominal * self.params.fudge_factor

    def start(self, x: Array, p: Array) -> FilterState:
        """An empty window, no maneuver."""
        shape = x.shape[:-1]
        window = maneuver.empty_window(self.params.window, shape)
        return FilterState(x, p, window, np.zeros(shape, dtype=bool))

    def predict(
        self, state: FilterState, dt_s: float, observer_displacement_enu_m: Array
    ) -> FilterState:
        """(42)-(43) with the paper's F, b and Q; Q times the fudge factor while declared."""
        x = state.x
        if x.ndim == 1:
            nominal, inflated = self._q_weights
            w = inflated if _flag(state.maneuver) else nominal
            d = observer_displacement_enu_m
            d0, d1, d2 = (d if type(d) is np.ndarray else np.asarray(d, dtype=np.float64)).tolist()
            xs, ps = scalar.floats(x, state.p, state.floats)
            kept = scalar.arrays(*scalar.predict_paper(xs, ps, dt_s, w, (d0, d1, d2)))
            return _new(
                FilterState, (kept.x_array, kept.p_array, state.window, state.maneuver, kept)
            )
        params = self.params
        displacement = np.asarray(observer_displacement_enu_m, dtype=np.float64)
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
        statistic, ratio, declared = maneuver.evaluate(window, params.thresholds)
        modes = np.zeros((*declared.shape, 0))
        report = Report(
            upd.nis, statistic, ratio, accepted, gated, declared, modes, np.zeros_like(declared)
        )
        return FilterState(x, p, window, declared), report

    def _update_one(
        self, prior: FilterState, measurement: Measurement
    ) -> tuple[FilterState, Report]:
        """:meth:`update` for one track, in floats (:func:`.scalar.update`)."""
        params = self.params
        z, r, model = measurement
        z0, z1, z2 = z.tolist()
        xs, ps = scalar.floats(prior.x, prior.p, prior.floats)
        x1, p1, _, _, nis, _ = scalar.update(xs, ps, (z0, z1, z2), r, model)
        gated = nis > params.gate_nis and not _flag(prior.maneuver)
        window, statistic, declared, ratio = maneuver.push_one(prior.window, nis, params.thresholds)
        flag = TRUE if declared else FALSE
        report = _new(
            Report,
            (
                np.array(nis),
                np.array(statistic),
                np.array(ratio),
                FALSE if gated else TRUE,
                TRUE if gated else FALSE,
                flag,
                _NO_MODES,
                FALSE,
            ),
        )
        if gated:
            return _new(FilterState, (prior.x, prior.p, window, flag, prior.floats)), report
        kept = scalar.arrays(x1, p1)
        return _new(FilterState, (kept.x_array, kept.p_array, window, flag, kept)), report

    def mode_probabilities(self, state: FilterState) -> Array:
        return _NO_MODES if state.x.ndim == 1 else np.zeros((*state.x.shape[:-1], 0))


def _flag(value: BoolArray) -> bool:
    """bool() of a one-track flag, the shared TRUE and FALSE recognized without numpy."""
    if value is TRUE:
        return True
    if value is FALSE:
        return False
    return bool(value)
