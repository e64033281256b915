"""Monte Carlo runs of a configured scenario, composed: the simulator draws the truth and the
measurements, the estimator estimates, evaluation scores.

A composition root like ``cli``, ``demo`` and ``bench``: besides them, the one module of
``mavtrack`` that imports ``sim`` (``tests/evaluation/test_dependencies.py`` keeps it so).
``mavtrack scenario``, ``mavtrack compare`` (and ``--sweep``) and the tests run scenarios
through here; :mod:`mavtrack.evaluation` itself only sees plain arrays
(:class:`~mavtrack.evaluation.ScenarioTruth`, :class:`~mavtrack.evaluation.Estimates`).

Estimates are produced in one place, :func:`estimate`: plain arrays and the filter's
configuration in, plain arrays out.

A study is run whole (:func:`run_scenario`, :func:`compare`: every run's arrays kept, for the
figures) or a chunk of runs at a time (:func:`scenario_stats`, ``compare(keep_runs=False)``:
memory flat in the number of runs, here or on a Dask cluster), with the same numbers
(:mod:`mavtrack.evaluation.chunks`).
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
from .evaluation.chunks import chunk_bounds, chunk_runs, run_in_order
from .evaluation.compare import Comparison, MethodRun, method_run
from .evaluation.convergence import Array
from .evaluation.crb import Bound, posterior_crb
from .evaluation.estimates import Estimates
from .evaluation.montecarlo import ScenarioResult, evaluate
from .evaluation.stats import ScenarioStats, finish
from .evaluation.tally import Accumulator, Tally, tally_of
from .evaluation.truth import ScenarioTruth
from .filter import run

__all__ = [
    "DRAW",
    "METHODS",
    "RUNS",
    "StepReport",
    "bound",
    "compare",
    "estimate",
    "maneuver_intervals_s",
    "measurement_covariances",
    "run_chunk",
    "run_scenario",
    "scenario_stats",
    "scenario_truth",
]

METHODS = ("paper", "imm", "vsimm")  # what `mavtrack compare` runs on the same measurements

# how far a run is, for a progress line: (stage, done, total); stage DRAW counts the runs
# drawn, a method's name ("paper", "imm", ...) the filter's steps over all runs at once, RUNS
# the runs of a chunked study done
StepReport = Callable[[str, int, int], None]
DRAW = "draw"
RUNS = "runs"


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


def _method_cfg(cfg: ScenarioConfig, method: str) -> ScenarioConfig:
    return cfg.model_copy(update={"filter": cfg.filter.model_copy(update={"method": method})})


def _study_cfgs(cfg: ScenarioConfig, methods: tuple[str, ...] | None) -> list[ScenarioConfig]:
    """What each estimation of a study runs: ``cfg`` itself (None), or each method's."""
    return [cfg] if methods is None else [_method_cfg(cfg, m) for m in methods]


def run_chunk(
    cfg: ScenarioConfig, seed: int, first: int, runs: int, methods: tuple[str, ...] | None
) -> list[Tally]:
    """Runs ``first`` .. ``first + runs - 1`` of a study, estimated and tallied: by ``cfg``'s
    own filter without covariances (``methods`` None: ``mavtrack scenario``), or by each
    method with them (``compare``). One chunk's task, here or on a Dask worker."""
    data = monte_carlo(cfg, runs, seed, first=first)
    truth_ = scenario_truth(cfg, data)
    tallies = []
    for study_cfg in _study_cfgs(cfg, methods):
        estimates = _estimate_runs(study_cfg.filter, data, methods is not None)
        tallies.append(tally_of(evaluate(study_cfg, seed, truth_, estimates)))
    return tallies


def _chunked(
    cfg: ScenarioConfig,
    runs: int,
    seed: int,
    methods: tuple[str, ...] | None,
    size: int | None,
    scheduler: str | None,
    on_step: StepReport | None,
) -> list[ScenarioStats]:
    """A study a chunk at a time (``size`` runs, by default :func:`chunk_runs`'s), the
    chunks' tallies merged in run order and finished, one per estimation."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    cfgs = _study_cfgs(cfg, methods)
    times_s = measurement_times_s(cfg)
    mode_names = [c.filter.estimator().mode_names for c in cfgs]
    if size is None:
        size = chunk_runs(times_s.size, max(map(len, mode_names)), covariance=methods is not None)
    tasks = ((cfg, seed, first, n, methods) for first, n in chunk_bounds(runs, size))
    study = [Accumulator() for _ in cfgs]
    done = chunk_bounds(runs, size)  # the same bounds again, as the results come in
    for (first, n), tallies in zip(done, run_in_order(run_chunk, tasks, scheduler), strict=True):
        for acc, t in zip(study, tallies, strict=True):
            acc.add(t)
        del tallies
        if on_step is not None:
            on_step(RUNS, first + n, runs)
    intervals = maneuver_intervals_s(cfg)
    return [
        finish(acc.tally(), c, seed, times_s, intervals, names)
        for acc, c, names in zip(study, cfgs, mode_names, strict=True)
    ]


def scenario_stats(
    cfg: ScenarioConfig,
    runs: int,
    seed: int,
    *,
    chunk: int | None = None,
    scheduler: str | None = None,
    on_step: StepReport | None = None,
) -> ScenarioStats:
    """:func:`run_scenario`'s statistics, a chunk of ``chunk`` runs at a time (by default
    :func:`~mavtrack.evaluation.chunks.chunk_runs`'s), in this process or on the Dask
    scheduler at ``scheduler``: the same numbers, in memory flat in ``runs``."""
    (stats,) = _chunked(cfg, runs, seed, None, chunk, scheduler, on_step)
    return stats


def compare(
    cfg: ScenarioConfig,
    runs: int,
    seed: int,
    methods: tuple[str, ...] = METHODS,
    *,
    on_step: StepReport | None = None,
    keep_runs: bool = True,
    chunk: int | None = None,
    scheduler: str | None = None,
) -> Comparison:
    """Every method on the same ``runs`` Monte Carlo runs of ``cfg`` (drawn once); ``on_step``
    is told how far (see :data:`StepReport`). ``keep_runs``: every run's arrays kept (the
    figures need them); else a chunk at a time as :func:`scenario_stats`, the same numbers."""
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}: expected some of {list(METHODS)}")
    out: dict[str, MethodRun] = {}
    if keep_runs:
        data = _draw(cfg, runs, seed, on_step)
        scenario = scenario_truth(cfg, data)
        for method in methods:
            method_cfg = _method_cfg(cfg, method)
            estimates = _estimate_runs(method_cfg.filter, data, True, on_step)
            out[method] = method_run(method, evaluate(method_cfg, seed, scenario, estimates))
    else:
        stats = _chunked(cfg, runs, seed, methods, chunk, scheduler, on_step)
        out = {m: MethodRun(m, s) for m, s in zip(methods, stats, strict=True)}
    limit = bound(cfg)
    same = cfg.filter.sigma_w_mps2 == limit.sigma_w_mps2  # the filters' plant noise is the truth's
    model_limit = limit if same else bound(cfg, cfg.filter.sigma_w_mps2)
    return Comparison(cfg, seed, limit, model_limit, out)
