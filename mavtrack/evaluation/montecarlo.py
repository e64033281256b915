"""Monte Carlo runs of a scenario through the batched filter, and what they measure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.scenario import MonteCarloData, monte_carlo, target_mover

from ..config import ScenarioConfig
from ..filter import BatchResult, run, run_imm
from .convergence import Array, BoolArray, Errors, errors, segment_convergence


@dataclass(frozen=True)
class ScenarioResult:
    cfg: ScenarioConfig
    seed: int
    data: MonteCarloData
    filtered: BatchResult
    errors: Errors
    segments: dict[str, BoolArray]  # "before"/"after" -> (T,) mask (Table 2's segments)
    phases: dict[str, BoolArray]  # "before"/"during"/"after" the turn -> (T,) mask
    convergence: dict[str, dict[str, Array]]  # segment -> quantity -> (N,) times, inf = never

    @property
    def runs(self) -> int:
        return int(self.data.z.shape[0])


def measurement_covariances(data: MonteCarloData) -> Array:
    """R for every run and step from the sensor's 1-sigma values."""
    r: Array = np.broadcast_to(np.diag(data.sigmas**2), (*data.z.shape[:2], 3, 3))
    return r


def masks(cfg: ScenarioConfig, times_s: Array) -> tuple[dict[str, BoolArray], dict[str, BoolArray]]:
    turn = target_mover(cfg).turn_interval_s()
    if turn is None:
        everything = np.ones(times_s.shape, dtype=bool)
        return {"before": everything}, {"before": everything}
    start_s, end_s = turn
    before = times_s < start_s
    segments = {"before": before, "after": ~before}
    phases = {"before": before, "during": ~before & (times_s < end_s), "after": times_s >= end_s}
    return segments, phases


def run_scenario(
    cfg: ScenarioConfig, runs: int, seed: int, store_covariance: bool = False
) -> ScenarioResult:
    data = monte_carlo(cfg, runs, seed)
    filtered, _ = run_filter(cfg, data, store_covariance)
    return evaluate(cfg, seed, data, filtered)


def run_filter(
    cfg: ScenarioConfig, data: MonteCarloData, store_covariance: bool = False
) -> tuple[BatchResult, Array | None]:
    """The batched filter of ``cfg.filter.method`` ("paper" or "imm") over the data, and the
    IMM's mode probabilities (N, T, M) (None for the paper's filter)."""
    args = (data.times_s, data.z, measurement_covariances(data), data.observer_enu_m)
    if cfg.filter.method == "imm":
        imm = run_imm(*args, cfg.filter.imm_params(), store_covariance=store_covariance)
        return imm.batch, imm.mode_probabilities
    return run(*args, cfg.filter.params(), store_covariance=store_covariance), None


def evaluate(
    cfg: ScenarioConfig, seed: int, data: MonteCarloData, filtered: BatchResult
) -> ScenarioResult:
    """Score estimates (from the batch filter, or received by the station) against truth."""
    err = errors(
        filtered.x[..., :3],
        filtered.x[..., 3:],
        data.target_vel_enu_mps,
        data.relative_enu_m,
    )
    ev = cfg.evaluation
    tol = {
        "course": ev.course_tolerance_deg,
        "speed": ev.speed_tolerance_mps,
        "elevation": ev.elevation_tolerance_deg,
    }
    segments, phases = masks(cfg, data.times_s)
    conv = {name: segment_convergence(err, tol, data.times_s, m) for name, m in segments.items()}
    return ScenarioResult(cfg, seed, data, filtered, err, segments, phases, conv)


def rmse_over_time(result: ScenarioResult) -> tuple[Array, Array]:
    """Position (m) and velocity (m/s) RMSE over runs per step; NaN before the first estimate."""
    e = result.filtered.x - result.data.state
    pos = np.sqrt(np.mean(np.sum(e[..., 3:] ** 2, axis=-1), axis=0))
    vel = np.sqrt(np.mean(np.sum(e[..., :3] ** 2, axis=-1), axis=0))
    return pos, vel


def detection_delays_s(result: ScenarioResult) -> Array:
    """Per run, seconds from the turn's start to the first step flagged at or after it."""
    phases = result.phases
    if "during" not in phases:
        return np.full(result.runs, np.inf)
    after_start = ~phases["before"]
    t = result.data.times_s
    flags = result.filtered.maneuver & after_start
    any_flag = flags.any(axis=1)
    t0 = t[after_start][0]
    return np.where(any_flag, t[np.argmax(flags, axis=1)] - t0, np.inf)
