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
(``filterpy_runs``); the figure says how many runs each peer made. mavtrack and its peers
are timed in rounds, one repeat of each per round (:mod:`mavtrack.bench.interleave`), so that
the ratio compares times taken under the same load of the shared machine.

Every estimator has its batched figure (:func:`run_monte_carlo_estimators`), each beside a
FilterPy loop over the same runs:

- the IMM (:class:`mavtrack.filter.Imm`, ``[filter.imm]``'s modes) beside FilterPy's
  ``IMMEstimator`` over the same modes (:mod:`mavtrack.bench.immstep`'s peer), the outlier gate
  kept open as in figure 6; every peer run is checked against the batch's, to 1e-6;
- the VSIMM (:class:`mavtrack.filter.Vsimm`, the scenario's own configuration with
  ``method = "vsimm"``) beside the same FilterPy ``IMMEstimator`` loop. FilterPy has no
  variable-structure IMM; what a FilterPy user runs to follow the same maneuvers with the same
  modes is that IMM on every step, so it is the peer. The two are different estimators (the
  VSIMM runs the straight model alone until its test fires, then the IMM's group and a re-run
  of the last steps): their estimates are not compared, only their times, and the figure says
  so. The IMMEstimator loop is slow (a few hundred microseconds a step), so it runs a few runs
  and is scaled to the full count, as Stone Soup is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtrack.config import ScenarioConfig
from mavtrack.filter import Imm, PaperFilter, run
from mavtrack.filter.models import Array

from .filterstep import Agreement, agreement, inputs_from, plain_params
from .immstep import FilterPyImmRunner, imm_params
from .interleave import interleaved
from .peers import FilterPyRunner, StepInputs, StoneSoupRunner
from .timing import Timing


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

    def batched() -> None:
        run(estimator, times, z, r_all, obs, store_covariance=False)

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

    t_batch, t_fp, t_ss = interleaved(
        [(batched, repeats, 1), (filterpy_loop, peer_repeats, 0), (stonesoup_loop, peer_repeats, 0)]
    )
    return MonteCarloFigure(runs, int(times.shape[0]), t_batch, t_fp, t_ss, n_fp, n_ss, worst)


@dataclass(frozen=True)
class EstimatorMonteCarlo:
    """One estimator's batched runs beside its FilterPy loop."""

    name: str  # the estimator's ("imm", "vsimm")
    peer: str  # what the peer loop is, in words
    runs: int
    steps: int
    mavtrack: Timing  # seconds for all runs
    peer_timing: Timing  # seconds for ``peer_runs`` runs
    peer_runs: int
    agreement: Agreement | None  # None: the peer is another estimator (not compared)

    def scaled_peer_s(self) -> float:
        """The peer's median seconds scaled to all ``runs``."""
        return self.peer_timing.median_s * self.runs / self.peer_runs


IMM_PEER = "FilterPy IMMEstimator loop"
VSIMM_PEER = "FilterPy IMMEstimator loop, same modes (another estimator)"


def run_monte_carlo_estimators(
    cfg: ScenarioConfig,
    runs: int,
    repeats: int,
    peer_runs: int,
    seed: int = 1,
    peer_repeats: int | None = None,
) -> list[EstimatorMonteCarlo]:
    """The IMM's and the VSIMM's batched runs of the scenario, each beside FilterPy's
    ``IMMEstimator`` looping over ``peer_runs`` of the same runs (see the module)."""
    from mavtrack.scenario_runs import measurement_covariances
    from mavtrack.sim.scenario import monte_carlo

    data = monte_carlo(cfg, runs, seed)
    r_all = measurement_covariances(data)
    times, z, obs = data.times_s, data.z, data.observer_enu_m
    sigma = cfg.filter.sigma_w_mps2
    r0 = np.ascontiguousarray(r_all[0, 0])
    n_peer = min(runs, peer_runs)
    inputs = [inputs_from(times, z[i], r0, obs[i], sigma) for i in range(n_peer)]
    peers = [FilterPyImmRunner(inp) for inp in inputs]
    imm = Imm(imm_params(inputs[0]))
    vsimm = cfg.filter.model_copy(update={"method": "vsimm"}).estimator()

    # the IMM's batch against every peer run, estimates and mode probabilities
    result = run(imm, times, z, r_all, obs, store_covariance=True)
    assert result.p is not None
    found = []
    for i, fp in enumerate(peers):
        x, p, mu = fp.run()
        found.append(agreement((result.x[i], result.p[i]), (x, p)))
        done = ~np.isnan(mu[:, 0])
        mu_err = float(np.max(np.abs(mu[done] - result.mode_probabilities[i][done])))
        if mu_err > 1e-6:
            raise AssertionError(f"FilterPy's IMM disagrees with the batch's on run {i}: {mu_err}")
    imm_agreement = _worst(found)
    if not imm_agreement.ok:
        raise AssertionError(f"FilterPy's IMM disagrees with the batch's: {imm_agreement}")

    def peer_loop() -> None:
        for fp in peers:
            fp.time_all()

    def imm_batch() -> None:
        run(imm, times, z, r_all, obs, store_covariance=False)

    def vsimm_batch() -> None:
        run(vsimm, times, z, r_all, obs, store_covariance=False)

    reps = repeats if peer_repeats is None else peer_repeats
    t_imm, t_vsimm, peer = interleaved([(imm_batch, repeats, 1), (vsimm_batch, repeats, 1),
                                        (peer_loop, reps, 0)])  # fmt: skip
    n_steps = int(times.shape[0])
    return [
        EstimatorMonteCarlo("imm", IMM_PEER, runs, n_steps, t_imm, peer, n_peer, imm_agreement),
        EstimatorMonteCarlo("vsimm", VSIMM_PEER, runs, n_steps, t_vsimm, peer, n_peer, None),
    ]


def _worst(agreements: list[Agreement]) -> Agreement:
    return Agreement(
        sum(a.steps for a in agreements),
        max(a.max_abs_x for a in agreements),
        max(a.max_rel_x for a in agreements),
        max(a.max_rel_p for a in agreements),
    )


__all__ = [
    "EstimatorMonteCarlo",
    "MonteCarloFigure",
    "StepInputs",
    "run_monte_carlo",
    "run_monte_carlo_estimators",
]
