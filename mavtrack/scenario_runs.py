"""Monte Carlo runs of a configured scenario, composed: the simulator draws the truth and the
measurements, the estimator estimates, evaluation scores.

A composition root like ``cli``, ``demo`` and ``bench``: besides them, the one module of
``mavtrack`` that imports ``sim`` (``tests/evaluation/test_dependencies.py`` keeps it so).
``mavtrack scenario``, ``mavtrack compare`` (and ``--sweep``) and the tests run scenarios
through here; :mod:`mavtrack.evaluation` itself only sees plain arrays
(:class:`~mavtrack.evaluation.ScenarioTruth`, :class:`~mavtrack.evaluation.Estimates`).

Estimates are produced in one place, :func:`estimate`: plain arrays and the filter's
configuration in, plain arrays out.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from mavtrack.sim import scenario
from mavtrack.sim.scenario import (
    MonteCarloData,
    measurement_times_s,
    monte_carlo,
    sensor_noise,
    truth,
)

from .config import FilterConfig, ScenarioConfig
from .evaluation.compare import Comparison, MethodRun, method_run
from .evaluation.convergence import Array
from .evaluation.crb import Bound, posterior_crb
from .evaluation.estimates import Estimates
from .evaluation.montecarlo import ScenarioResult, evaluate
from .evaluation.truth import ScenarioTruth
from .filter import run

__all__ = [
    "DRAW",
    "METHODS",
    "StepReport",
    "bound",
    "compare",
    "estimate",
    "maneuver_intervals_s",
    "measurement_covariances",
    "run_scenario",
    "scenario_truth",
]

METHODS = ("paper", "imm", "vsimm")  # what `mavtrack compare` runs on the same measurements

# how far a run is, for a progress line: (stage, done, total); stage DRAW counts the runs
# drawn, a method's name ("paper", "imm", ...) the filter's steps over all runs at once
StepReport = Callable[[str, int, int], None]
DRAW = "draw"


def maneuver_intervals_s(cfg: ScenarioConfig) -> tuple[tuple[float, float], ...]:
    """(start_s, end_s) of every true target maneuver, in time order."""
    return scenario.maneuver_intervals_s(cfg)


def scenario_truth(cfg: ScenarioConfig, data: MonteCarloData) -> ScenarioTruth:
    """The simulated runs' truth as evaluation takes it (the data are one, with the
    scenario's maneuvers)."""
    if data.maneuver_intervals_s == maneuver_intervals_s(cfg):
        return data
    return dataclasses.replace(data, maneuver_intervals_s=maneuver_intervals_s(cfg))


def measurement_covariances(data: MonteCarloData) -> Array:
    """R (N, T, 3, 3) for every run and step from the sensor's 1-sigma values."""
    r: Array = np.broadcast_to(np.diag(data.sigmas**2), (*data.z.shape[:2], 3, 3))
    return r


def estimate(
    filter_cfg: FilterConfig,
    times_s: Array,
    z: Array,
    r: Array,
    observer_enu_m: Array,
    store_covariance: bool = False,
    on_step: Callable[[int, int], None] | None = None,
) -> Estimates:
    """The estimates of N runs: the one place they are produced.

    times_s (T,); z (N, T, 3) [range_m, bearing_rad, elevation_rad]; r (N, T, 3, 3);
    observer_enu_m (N, T, 3). The estimator is the one ``filter_cfg`` configures
    (:meth:`FilterConfig.estimator`); ``store_covariance`` keeps P (for NEES) at the cost of
    memory; ``on_step`` is called after each step (steps done, steps in all).
    """
    out = run(
        filter_cfg.estimator(), times_s, z, r, observer_enu_m,
        store_covariance=store_covariance, on_step=on_step,
    )  # fmt: skip
    return Estimates(
        out.x, out.p, out.nis, out.statistic, out.maneuver, out.accepted, out.gated,
        mode_probabilities=out.mode_probabilities if out.mode_names else None,
        mode_names=out.mode_names,
    )  # fmt: skip


def _estimate_runs(
    filter_cfg: FilterConfig,
    data: MonteCarloData,
    store_covariance: bool,
    on_step: StepReport | None = None,
) -> Estimates:
    method = filter_cfg.method
    steps = None if on_step is None else lambda done, total: on_step(method, done, total)
    return estimate(
        filter_cfg, data.times_s, data.z, measurement_covariances(data), data.observer_enu_m,
        store_covariance, steps,
    )  # fmt: skip


def _draw(cfg: ScenarioConfig, runs: int, seed: int, on_step: StepReport | None) -> MonteCarloData:
    drawn = None if on_step is None else lambda done, total: on_step(DRAW, done, total)
    return monte_carlo(cfg, runs, seed, on_run=drawn)


def run_scenario(
    cfg: ScenarioConfig,
    runs: int,
    seed: int,
    store_covariance: bool = False,
    *,
    on_step: StepReport | None = None,
) -> ScenarioResult:
    """``runs`` Monte Carlo runs of ``cfg`` (run i seeded by (seed, i)), estimated and scored;
    ``on_step`` is told how far (see :data:`StepReport`)."""
    data = _draw(cfg, runs, seed, on_step)
    estimates = _estimate_runs(cfg.filter, data, store_covariance, on_step)
    return evaluate(cfg, seed, scenario_truth(cfg, data), estimates)


def bound(cfg: ScenarioConfig, sigma_w_mps2: float | None = None) -> Bound:
    """The PCRB along the scenario's noise-free truth, with the sensor's sigmas.

    ``sigma_w_mps2``: the plant noise (1 sigma, per axis); by default the truth's own,
    ``target.velocity_noise_mps2``.
    """
    sigma = cfg.target.velocity_noise_mps2 if sigma_w_mps2 is None else float(sigma_w_mps2)
    tr = truth(cfg)
    range_m, bearing_rad, elevation_rad = (float(v) for v in sensor_noise(cfg).sigmas())
    return posterior_crb(
        measurement_times_s(cfg),
        tr.target.velocity_enu_mps,
        tr.relative_enu_m,
        (range_m, bearing_rad, elevation_rad),
        sigma,
    )


def compare(
    cfg: ScenarioConfig,
    runs: int,
    seed: int,
    methods: tuple[str, ...] = METHODS,
    *,
    on_step: StepReport | None = None,
) -> Comparison:
    """Every method on the same ``runs`` Monte Carlo runs of ``cfg`` (drawn once); ``on_step``
    is told how far (see :data:`StepReport`)."""
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}: expected some of {list(METHODS)}")
    data = _draw(cfg, runs, seed, on_step)
    scenario = scenario_truth(cfg, data)
    out: dict[str, MethodRun] = {}
    for method in methods:
        method_cfg = cfg.model_copy(
            update={"filter": cfg.filter.model_copy(update={"method": method})}
        )
        estimates = _estimate_runs(method_cfg.filter, data, True, on_step)
        out[method] = method_run(method, evaluate(method_cfg, seed, scenario, estimates))
    limit = bound(cfg)
    same = cfg.filter.sigma_w_mps2 == limit.sigma_w_mps2  # the filters' plant noise is the truth's
    model_limit = limit if same else bound(cfg, cfg.filter.sigma_w_mps2)
    return Comparison(cfg, seed, limit, model_limit, out)
