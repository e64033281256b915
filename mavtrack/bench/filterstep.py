"""Figure 1: one predict+update of the paper's filter, in mavtrack, FilterPy and Stone Soup.

Inputs: scenario 2's measurements (Monte Carlo run 0 of the seed), its R, the observer's
displacement over each step, and one X(0|0), P(0|0) (mavtrack's two-point start at the second
measurement) given to all three. Each library then runs predict+update over the same
sequence, and their estimates are compared, every step, before anything is timed.

What is compared with what, fairly:

- The peers run the plain EKF with nominal Q. mavtrack runs its whole one-track cycle, the
  paper's filter's ``predict`` and ``update`` (:class:`mavtrack.filter.PaperFilter`: predict,
  gate, update, window push and test, the report), with parameters under which that is the
  plain EKF: ``fudge_factor = 1`` (a declared maneuver leaves Q nominal) and a window
  confidence so low that a maneuver is declared after every update, which keeps the outlier
  gate open (the gate applies only while none is declared). mavtrack does all of its extra
  work and gets the peers' numbers; the turn at 300 s is then filtered badly by all three
  alike (nominal Q), which is what makes the comparison sensitive.
- ``mavtrack core`` is the bare ``ekf.predict_relative`` + ``ekf.update``, the same work as a
  peer's predict+update, for reference.
- FilterPy reuses its F and Q (built once, the step being constant), its best case; mavtrack
  builds F and Q every step as the service must (the step varies there). Each library's
  measurements are made before the timing, in its own form (FilterPy's columns, Stone Soup's
  ``Detection``s, mavtrack's :class:`~mavtrack.filter.Measurement`).
- Stone Soup's own ``CartesianToElevationBearingRange`` linearizes by finite differences; over
  the unmodelled turn that drifts from the analytic Jacobian by metres (reported as
  ``stonesoup_finite_difference``), so the timed Stone Soup has the analytic Jacobian (40) as a
  ``jacobian`` method on a subclass of that model, which is also faster than its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavtrack.config import ScenarioConfig, load_scenario
from mavtrack.filter import FilterParams, Measurement, PaperFilter, range_bearing_elevation
from mavtrack.filter.ekf import predict_relative, update
from mavtrack.filter.initiation import initiate_runs
from mavtrack.filter.models import Array
from mavtrack.shipped import DEFAULT_SCENARIO, shipped_scenario

from .interleave import interleaved
from .peers import FilterPyRunner, StepInputs, StoneSoupRunner
from .timing import Timing

SCENARIO = shipped_scenario(DEFAULT_SCENARIO)  # installed or not, from any directory
AGREEMENT_RTOL = 1e-6


def plain_params(sigma_w_mps2: float) -> FilterParams:
    """The paper's filter reduced to the plain EKF with nominal Q (see the module docstring)."""
    return FilterParams(
        sigma_w_mps2=sigma_w_mps2,
        fudge_factor=1.0,  # a declared maneuver leaves Q as it is
        confidence=1e-12,  # c = chi2.ppf(1e-12, 3 n): declared after every update: gate open
        gate_confidence=1.0 - 1e-15,  # the first update, before any declaration: NIS < 73
    )


def load_config(path: Path | None = None) -> ScenarioConfig:
    return load_scenario(path if path is not None else SCENARIO)


def scenario_inputs(cfg: ScenarioConfig, seed: int = 1, run: int = 0) -> StepInputs:
    """One run's measurements of the scenario, as every library is given them."""
    from mavtrack.scenario_runs import measurement_covariances
    from mavtrack.sim.scenario import monte_carlo

    data = monte_carlo(cfg, run + 1, seed)
    return inputs_from(
        data.times_s,
        data.z[run],
        np.ascontiguousarray(measurement_covariances(data)[run, 0]),
        data.observer_enu_m[run],
        cfg.filter.sigma_w_mps2,
    )


def inputs_from(
    times_s: Array, z: Array, r: Array, observer_enu_m: Array, sigma_w_mps2: float
) -> StepInputs:
    params = plain_params(sigma_w_mps2)
    first = [range_bearing_elevation(z[k], r) for k in range(min(2, z.shape[0]))]
    k0, x0, p0 = initiate_runs(times_s, first, observer_enu_m, params)
    displacement = np.vstack([np.zeros((1, 3)), np.diff(observer_enu_m, axis=0)])
    return StepInputs(times_s, z, r, displacement, x0, p0, k0, sigma_w_mps2)


def measurements(inputs: StepInputs) -> list[Measurement]:
    """Every step's measurement as mavtrack takes it (made once, as the peers' are)."""
    return [range_bearing_elevation(zk, inputs.r) for zk in inputs.z]


class MavtrackRunner:
    """mavtrack's paper filter, ``predict`` + ``update`` (the whole cycle), over the inputs."""

    name = "mavtrack"

    def __init__(self, inputs: StepInputs) -> None:
        self.inputs = inputs
        self.estimator = PaperFilter(plain_params(inputs.sigma_w_mps2))
        self.dts = inputs.dts
        self.measurements = measurements(inputs)

    def run(self) -> tuple[Array, Array]:
        inp, est = self.inputs, self.estimator
        n = inp.z.shape[0]
        xs, ps = np.full((n, 6), np.nan), np.full((n, 6, 6), np.nan)
        state = est.start(inp.x0, inp.p0)
        for k in inp.steps:
            prior = est.predict(state, self.dts[k], inp.displacement_enu_m[k])
            state, rep = est.update(prior, self.measurements[k])
            if not bool(rep.accepted):
                raise AssertionError(f"step {k} was gated: the plain-EKF parameters do not hold")
            xs[k], ps[k] = state.x, state.p
        return xs, ps

    def time_all(self) -> None:
        inp, est, dts, ms = self.inputs, self.estimator, self.dts, self.measurements
        state = est.start(inp.x0, inp.p0)
        for k in inp.steps:
            state, _ = est.update(est.predict(state, dts[k], inp.displacement_enu_m[k]), ms[k])


class MavtrackCoreRunner:
    """mavtrack's bare ``ekf.predict_relative`` + ``ekf.update``: no gate, no window."""

    name = "mavtrack_core"

    def __init__(self, inputs: StepInputs) -> None:
        self.inputs = inputs
        self.w = inputs.sigma_w_mps2**2
        self.dts = inputs.dts
        self.measurements = measurements(inputs)

    def run(self) -> tuple[Array, Array]:
        inp = self.inputs
        n = inp.z.shape[0]
        xs, ps = np.full((n, 6), np.nan), np.full((n, 6, 6), np.nan)
        x, p = inp.x0, inp.p0
        for k in inp.steps:
            x_pred, p_pred = predict_relative(x, p, self.dts[k], self.w, inp.displacement_enu_m[k])
            upd = update(x_pred, p_pred, self.measurements[k])
            x, p = upd.x, upd.p
            xs[k], ps[k] = x, p
        return xs, ps

    def time_all(self) -> None:
        inp, w, dts, ms = self.inputs, self.w, self.dts, self.measurements
        x, p = inp.x0, inp.p0
        for k in inp.steps:
            x_pred, p_pred = predict_relative(x, p, dts[k], w, inp.displacement_enu_m[k])
            x, p, *_ = update(x_pred, p_pred, ms[k])


@dataclass(frozen=True)
class Agreement:
    """How far a peer's estimates are from mavtrack's, over every compared step."""

    steps: int
    max_abs_x: float  # m or m/s
    max_rel_x: float  # |dx| / max(|x|, 1), per component
    max_rel_p: float  # |dP| / max|P| of that step

    @property
    def ok(self) -> bool:
        return self.max_rel_x <= AGREEMENT_RTOL and self.max_rel_p <= AGREEMENT_RTOL

    def as_dict(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "max_abs_x": self.max_abs_x,
            "max_rel_x": self.max_rel_x,
            "max_rel_p": self.max_rel_p,
            "tolerance": AGREEMENT_RTOL,
            "ok": self.ok,
        }


def agreement(
    reference: tuple[Array, Array], other: tuple[Array, Array], stop: int | None = None
) -> Agreement:
    (x_ref, p_ref), (x, p) = reference, other
    done = ~np.isnan(x[:, 0])
    if stop is not None:
        done[stop:] = False
    if not done.any():
        raise ValueError("no step to compare")
    dx = np.abs(x[done] - x_ref[done])
    rel_x = dx / np.maximum(np.abs(x_ref[done]), 1.0)
    scale = np.abs(p_ref[done]).max(axis=(1, 2), keepdims=True)
    rel_p = np.abs(p[done] - p_ref[done]) / scale
    return Agreement(int(done.sum()), float(dx.max()), float(rel_x.max()), float(rel_p.max()))


@dataclass(frozen=True)
class StepFigure:
    steps: int
    timings: dict[str, Timing]  # name -> seconds for ``steps`` (or ``steps_of`` for a peer)
    steps_of: dict[str, int]  # how many steps each timing covers
    agreements: dict[str, Agreement]

    def per_step_us(self, name: str) -> float:
        return self.timings[name].median_s / self.steps_of[name] * 1e6


def run_filter_step(
    inputs: StepInputs, repeats: int, turn_s: float, stonesoup_steps: int | None = None
) -> StepFigure:
    """Check that the three agree, then time each over the same steps.

    ``turn_s``: the scenario's turn, before which the finite-difference Stone Soup is compared.
    ``stonesoup_steps`` times Stone Soup over only the first so many steps (it is slow);
    every figure is per step.
    """
    mt = MavtrackRunner(inputs)
    core = MavtrackCoreRunner(inputs)
    fp = FilterPyRunner(inputs)
    ss = StoneSoupRunner(inputs, analytic_jacobian=True)
    ss_fd = StoneSoupRunner(inputs, analytic_jacobian=False)
    ref = mt.run()
    turn = int(np.searchsorted(inputs.times_s, turn_s))
    agreements = {
        "mavtrack_core": agreement(ref, core.run()),
        "filterpy": agreement(ref, fp.run()),
        "stonesoup": agreement(ref, ss.run()),
        "stonesoup_finite_difference_before_turn": agreement(ref, ss_fd.run(stop=turn), turn),
    }
    for name in ("mavtrack_core", "filterpy", "stonesoup"):
        if not agreements[name].ok:
            raise AssertionError(f"{name} disagrees with mavtrack: {agreements[name]}")
    n = len(inputs.steps)
    n_ss = n if stonesoup_steps is None else min(n, stonesoup_steps)
    runners = {
        "mavtrack": mt.time_all,
        "mavtrack_core": core.time_all,
        "filterpy": fp.time_all,
        "stonesoup": lambda: ss.time_all(inputs.k0 + 1 + n_ss),
    }
    # in rounds, one repeat of each per round: the ratios compare times under the same load
    found = interleaved([(fn, repeats, 1) for fn in runners.values()])
    timings = dict(zip(runners, found, strict=True))
    steps_of = {"mavtrack": n, "mavtrack_core": n, "filterpy": n, "stonesoup": n_ss}
    return StepFigure(n, timings, steps_of, agreements)
