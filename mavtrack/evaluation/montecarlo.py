"""Estimates scored against truth: what N Monte Carlo runs (or a station's one run) measure.

Plain arrays in (:class:`.truth.ScenarioTruth`, :class:`.estimates.Estimates`), a
:class:`ScenarioResult` out. Who drew the truth and who produced the estimates is the
composition root's business (``mavtrack.scenario_runs``, the guidance station's scoring).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import EvaluationConfig, ScenarioConfig
from .convergence import Array, BoolArray, Errors, errors, segment_convergence
from .estimates import Estimates
from .phases import maneuver_phases, masks
from .truth import ScenarioTruth


@dataclass(frozen=True)
class ScenarioResult:
    cfg: ScenarioConfig
    seed: int
    truth: ScenarioTruth
    estimates: Estimates
    errors: Errors
    segments: dict[str, BoolArray]  # "before"/"after" -> (T,) mask (Table 2's segments)
    phases: dict[str, BoolArray]  # "before"/"during"/"after" the maneuvers -> (T,) mask
    maneuver_phases: dict[str, BoolArray]  # "maneuver_k"/"after_k" -> (T,) mask, k from 1
    convergence: dict[str, dict[str, Array]]  # segment -> quantity -> (N,) times, inf = never

    @property
    def runs(self) -> int:
        return self.estimates.runs

    @property
    def tolerances(self) -> dict[str, float]:
        return tolerances(self.cfg.evaluation)


def tolerances(ev: EvaluationConfig) -> dict[str, float]:
    """The acceptance tolerance of every quantity (deg for angles, m/s for speeds)."""
    return {
        "course": ev.course_tolerance_deg,
        "speed": ev.speed_tolerance_mps,
        "elevation": ev.elevation_tolerance_deg,
        "vertical_speed": ev.vertical_speed_tolerance_mps,
    }


def min_course_speed_mps(tol: dict[str, float]) -> float:
    """The true horizontal speed below which the course is not scored (a hover, a climb
    straight up, a target come to rest): where a velocity error of the speed tolerance alone
    could turn the course by its tolerance, ``speed_tol / sin(course_tol)`` (19.1 m/s for the
    paper's 1 m/s and 3 deg). At zero speed there is no course at all."""
    return tol["speed"] / math.sin(math.radians(tol["course"]))


def evaluate(
    cfg: ScenarioConfig, seed: int, truth: ScenarioTruth, estimates: Estimates
) -> ScenarioResult:
    """Score estimates (of the Monte Carlo runs, or received by the station) against truth."""
    if estimates.x.shape[:2] != truth.target_vel_enu_mps.shape[:2]:
        raise ValueError(
            f"estimates of {estimates.x.shape[:2]} (runs, steps) against a truth of "
            f"{truth.target_vel_enu_mps.shape[:2]}"
        )
    tol = tolerances(cfg.evaluation)
    err = errors(
        estimates.x[..., :3],
        estimates.x[..., 3:],
        truth.target_vel_enu_mps,
        truth.relative_enu_m,
        min_course_speed_mps(tol),
    )
    segments, phases = masks(truth.maneuver_intervals_s, truth.times_s)
    per_maneuver = maneuver_phases(truth.maneuver_intervals_s, truth.times_s)
    conv = {name: segment_convergence(err, tol, truth.times_s, m) for name, m in segments.items()}
    return ScenarioResult(cfg, seed, truth, estimates, err, segments, phases, per_maneuver, conv)


def rmse_over_time(result: ScenarioResult) -> tuple[Array, Array]:
    """Position (m) and velocity (m/s) RMSE over runs per step; NaN before the first estimate."""
    e = result.estimates.x - result.truth.state
    pos = np.sqrt(np.mean(np.sum(e[..., 3:] ** 2, axis=-1), axis=0))
    vel = np.sqrt(np.mean(np.sum(e[..., :3] ** 2, axis=-1), axis=0))
    return pos, vel


def detection_delays_s(result: ScenarioResult) -> Array:
    """Per run, seconds from the first maneuver's start to the first step flagged at or after
    it."""
    phases = result.phases
    if "during" not in phases:
        return np.full(result.runs, np.inf)
    after_start = ~phases["before"]
    t = result.truth.times_s
    flags = result.estimates.maneuver & after_start
    any_flag = flags.any(axis=1)
    t0 = t[after_start][0]
    return np.where(any_flag, t[np.argmax(flags, axis=1)] - t0, np.inf)
