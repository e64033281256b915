"""Figure 6: one IMM cycle (three modes) in mavtrack and in FilterPy's ``IMMEstimator``.

The same inputs as figure 1 (scenario 2's measurements, its R, the observer's displacement,
one X(0|0), P(0|0)), the IMM of ``[filter.imm]``'s defaults (cv, right, left), its switching
matrix over the scenario's constant step and its stationary start. FilterPy's
``IMMEstimator`` mixes, predicts and combines three of its ``ExtendedKalmanFilter``s (each with
the mode's F and Q, the control input b = -displacement, and figure 1's h, H and wrapped
bearing residual); mavtrack runs its IMM's ``predict`` and ``update``
(:class:`mavtrack.filter.Imm`) for one track, the service's path, with the outlier gate kept
open (as in figure 1) since FilterPy has none; each library's measurements are made before the
timing, in its own form. Their estimates, covariances and mode probabilities are compared at
every step before anything is timed. Stone Soup has no IMM.

Beside them, the VSIMM's one-track step (:class:`mavtrack.filter.Vsimm`, the scenario's own
configuration with ``method = "vsimm"``, given to :func:`run_imm_step`): its ``predict`` and
``update`` over the same measurements, the straight model alone until its test fires at the
turn, then the IMM's group and a re-run of the last steps. It has no peer of its own (FilterPy
has no VSIMM); its time is reported beside the IMMEstimator's, with no target, and its
estimates are not compared (another estimator).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mavtrack.filter import Imm, ImmParams, Vsimm
from mavtrack.filter.models import Array

from .filterstep import Agreement, agreement, measurements, plain_params
from .interleave import interleaved
from .peers import (
    StepInputs,
    _filterpy_h_jacobian,
    _filterpy_hx,
    _filterpy_residual,
    filterpy_ekf,
)
from .timing import Timing

MU_TOLERANCE = 1e-6  # mode probabilities: absolute


def imm_params(inputs: StepInputs) -> ImmParams:
    return ImmParams(base=plain_params(inputs.sigma_w_mps2))


class MavtrackImmRunner:
    name = "mavtrack"

    def __init__(self, inputs: StepInputs) -> None:
        self.inputs = inputs
        self.params = imm_params(inputs)
        self.estimator = Imm(self.params)
        self.dts = inputs.dts
        self.measurements = measurements(inputs)

    def run(self) -> tuple[Array, Array, Array]:
        inp, est = self.inputs, self.estimator
        n = inp.z.shape[0]
        xs, ps = np.full((n, 6), np.nan), np.full((n, 6, 6), np.nan)
        mus = np.full((n, self.params.n_modes), np.nan)
        state = est.start(inp.x0, inp.p0)
        for k in inp.steps:
            prior = est.predict(state, self.dts[k], inp.displacement_enu_m[k])
            state, rep = est.update(prior, self.measurements[k])
            if not bool(rep.accepted):
                raise AssertionError(f"step {k} was gated: the gate should be open")
            xs[k], ps[k], mus[k] = state.x, state.p, state.mode_probabilities
        return xs, ps, mus

    def time_all(self) -> None:
        _run_steps(self.inputs, self.estimator, self.dts, self.measurements)


class MavtrackVsimmRunner:
    """The VSIMM's one-track ``predict`` + ``update`` over the inputs (timed, not compared)."""

    name = "mavtrack_vsimm"

    def __init__(self, inputs: StepInputs, estimator: Vsimm) -> None:
        self.inputs = inputs
        self.estimator = estimator
        self.dts = inputs.dts
        self.measurements = measurements(inputs)

    def switches(self) -> int:
        """How many times the structure changed over the inputs (the group is exercised)."""
        inp, est, n = self.inputs, self.estimator, 0
        state = est.start(inp.x0, inp.p0)
        for k in inp.steps:
            prior = est.predict(state, self.dts[k], inp.displacement_enu_m[k])
            state, rep = est.update(prior, self.measurements[k])
            n += bool(rep.structure_changed)
        return n

    def time_all(self) -> None:
        _run_steps(self.inputs, self.estimator, self.dts, self.measurements)


def _run_steps(inputs: StepInputs, est: Any, dts: Any, ms: Any) -> None:
    """One-track ``predict`` + ``update`` of ``est`` over every step (what both mavtrack
    runners time)."""
    state = est.start(inputs.x0, inputs.p0)
    for k in inputs.steps:
        state, _ = est.update(est.predict(state, dts[k], inputs.displacement_enu_m[k]), ms[k])


class FilterPyImmRunner:
    name = "filterpy"

    def __init__(self, inputs: StepInputs) -> None:
        from filterpy.kalman import ExtendedKalmanFilter

        class _Ekf(ExtendedKalmanFilter):  # type: ignore[misc]
            """IMMEstimator calls update(z): give it our h, H and residual."""

            def update(self, z: Array) -> None:
                super().update(
                    z, _filterpy_h_jacobian, _filterpy_hx, R=self.R, residual=_filterpy_residual
                )

        dts = set(np.diff(inputs.times_s).tolist())
        if len(dts) != 1:
            raise ValueError("FilterPy's IMMEstimator takes one switching matrix: a constant step")
        self.dt_s = dts.pop()
        self.inputs = inputs
        self.params = imm_params(inputs)
        self._ekf_class = _Ekf
        self.zs, self.us = inputs.columns()

    def new_estimator(self) -> Any:
        from filterpy.kalman import IMMEstimator

        f, q = self.params.transitions(self.dt_s)
        filters = []
        for j in range(self.params.n_modes):
            kf = filterpy_ekf(self._ekf_class, self.inputs)
            kf.F, kf.Q = f[j].copy(), q[j].copy()
            filters.append(kf)
        mu = self.params.stationary.copy()
        return IMMEstimator(filters, mu, self.params.switching(self.dt_s))

    def run(self) -> tuple[Array, Array, Array]:
        imm = self.new_estimator()
        n = self.inputs.z.shape[0]
        xs, ps = np.full((n, 6), np.nan), np.full((n, 6, 6), np.nan)
        mus = np.full((n, self.params.n_modes), np.nan)
        for k in self.inputs.steps:
            imm.predict(self.us[k])
            imm.update(self.zs[k])
            xs[k], ps[k], mus[k] = imm.x[:, 0], imm.P, imm.mu
        return xs, ps, mus

    def time_all(self) -> None:
        imm = self.new_estimator()
        for k in self.inputs.steps:
            imm.predict(self.us[k])
            imm.update(self.zs[k])


@dataclass(frozen=True)
class ImmStepFigure:
    steps: int
    timings: dict[str, Timing]
    agreement: Agreement
    max_abs_mu: float
    vsimm_switches: int | None = None  # structure changes of the timed VSIMM run, if any

    def per_step_us(self, name: str) -> float:
        return self.timings[name].median_s / self.steps * 1e6


def run_imm_step(inputs: StepInputs, repeats: int, vsimm: Vsimm | None = None) -> ImmStepFigure:
    """Check that the two agree, then time each over the same steps (and ``vsimm``'s, if
    given, as ``mavtrack_vsimm``)."""
    mt, fp = MavtrackImmRunner(inputs), FilterPyImmRunner(inputs)
    (x_ref, p_ref, mu_ref), (x, p, mu) = mt.run(), fp.run()
    agree = agreement((x_ref, p_ref), (x, p))
    done = ~np.isnan(mu_ref[:, 0])
    max_mu = float(np.max(np.abs(mu[done] - mu_ref[done])))
    if not agree.ok or max_mu > MU_TOLERANCE:
        raise AssertionError(f"FilterPy's IMM disagrees with mavtrack's: {agree}, mu {max_mu}")
    runners = {"mavtrack": mt.time_all, "filterpy": fp.time_all}
    vs = None if vsimm is None else MavtrackVsimmRunner(inputs, vsimm)
    if vs is not None:
        runners["mavtrack_vsimm"] = vs.time_all
    # in rounds, one repeat of each per round: the ratios compare times under the same load
    found = interleaved([(fn, repeats, 1) for fn in runners.values()])
    timings = dict(zip(runners, found, strict=True))
    switches = None if vs is None else vs.switches()
    return ImmStepFigure(len(inputs.steps), timings, agree, max_mu, switches)
