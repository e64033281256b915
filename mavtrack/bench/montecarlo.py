"""Figure 2: Monte Carlo, scenario 2's runs through mavtrack's batched path and through peers.

mavtrack filters all runs at once (the Monte Carlo driver :func:`mavtrack.filter.run` with the
paper's filter, :class:`mavtrack.filter.PaperFilter`, covariances not stored, as
``mavtrack scenario`` runs it); FilterPy and Stone Soup filter them one after another, one
filter object per run, as their users would. Every run starts from the same X(0|0), P(0|0)
(mavtrack's two-point start) and all use the plain-EKF parameters of
:mod:`mavtrack.bench.filterstep`, so the results can be checked to be the same: every
FilterPy run, and every Stone Soup run made, against the batch's, to 1e-6.

Stone Soup is too slow for a thousand runs here: it runs a few and its time is scaled to the
full count (a loop of independent runs scales linearly). FilterPy can be scaled the same way
(``filterpy_runs``); the figure says how many runs each peer made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtrack.config import ScenarioConfig
from mavtrack.filter import PaperFilter, run
from mavtrack.filter.models import Array

from .filterstep import Agreement, agreement, inputs_from, plain_params
from .peers import FilterPyRunner, StepInputs, StoneSoupRunner
from .timing import Timing, measure


@dataclass(frozen=True)
class MonteCarloFigure:
    runs: int
    steps: int  # measurements per run
    mavtrack: Timing  # seconds for all runs
    filterpy: Timing  # seconds for ``filterpy_runs`` runs
    stonesoup: Timing  # seconds for ``stonesoup_runs`` runs
    filterpy_runs: int
    stonesoup_runs: int
    agreements: dict[str, Agreement]

    def scaled_s(self, name: str) -> float:
        """Median seconds for all ``runs`` (a peer's time scaled from the runs it made)."""
        if name == "mavtrack":
            return self.mavtrack.median_s
        timing, made = {
            "filterpy": (self.filterpy, self.filterpy_runs),
            "stonesoup": (self.stonesoup, self.stonesoup_runs),
        }[name]
        return timing.median_s * self.runs / made


def run_monte_carlo(
    cfg: ScenarioConfig,
    runs: int,
    repeats: int,
    filterpy_runs: int | None = None,
    stonesoup_runs: int = 5,
    seed: int = 1,
    peer_repeats: int | None = None,
) -> MonteCarloFigure:
    from mavtrack.scenario_runs import measurement_covariances
    from mavtrack.sim.scenario import monte_carlo

    data = monte_carlo(cfg, runs, seed)
    r_all = measurement_covariances(data)
    estimator = PaperFilter(plain_params(cfg.filter.sigma_w_mps2))
    times, z, obs = data.times_s, data.z, data.observer_enu_m

    def batched() -> object:
        return run(estimator, times, z, r_all, obs, store_covariance=False)

    result = run(estimator, times, z, r_all, obs, store_covariance=True)
    n_fp = runs if filterpy_runs is None else min(runs, filterpy_runs)
    n_ss = min(runs, stonesoup_runs)
    sigma = cfg.filter.sigma_w_mps2
    r0 = np.ascontiguousarray(r_all[0, 0])
    inputs = [inputs_from(times, z[i], r0, obs[i], sigma) for i in range(max(n_fp, n_ss))]
    fp_runners = [FilterPyRunner(inp) for inp in inputs[:n_fp]]
    ss_runners = [StoneSoupRunner(inp) for inp in inputs[:n_ss]]

    def ref(i: int) -> tuple[Array, Array]:
        assert result.p is not None
        return result.x[i], result.p[i]

    worst = {
        "filterpy": _worst([agreement(ref(i), fp.run()) for i, fp in enumerate(fp_runners)]),
        "stonesoup": _worst([agreement(ref(i), ss.run()) for i, ss in enumerate(ss_runners)]),
    }
    for name, a in worst.items():
        if not a.ok:
            raise AssertionError(f"{name} disagrees with mavtrack's batch: {a}")
    peer_repeats = repeats if peer_repeats is None else peer_repeats

    def filterpy_loop() -> None:
        for fp in fp_runners:
            fp.time_all()

    def stonesoup_loop() -> None:
        for ss in ss_runners:
            ss.time_all()

    return MonteCarloFigure(
        runs,
        int(times.shape[0]),
        measure(batched, repeats),
        measure(filterpy_loop, peer_repeats, warmup=0),
        measure(stonesoup_loop, peer_repeats, warmup=0),
        n_fp,
        n_ss,
        worst,
    )


def _worst(agreements: list[Agreement]) -> Agreement:
    return Agreement(
        sum(a.steps for a in agreements),
        max(a.max_abs_x for a in agreements),
        max(a.max_rel_x for a in agreements),
        max(a.max_rel_p for a in agreements),
    )


__all__ = ["MonteCarloFigure", "StepInputs", "run_monte_carlo"]
