"""Scoring the station's estimates against the truth, with the Monte Carlo runs' evaluation.

What the station received is put into evaluation's plain arrays (one run): the truth file's
paths as a :class:`~mavtrack.evaluation.ScenarioTruth`, the estimates as
:class:`~mavtrack.evaluation.Estimates` (what the station never sees, the covariance, stays
None), then scored by the same :func:`~mavtrack.evaluation.evaluate`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from mavtrack.evaluation import Estimates, ScenarioResult, ScenarioTruth, evaluate
from mavtrack.geodesy import enu_rotation, geodetic_to_enu

from ..scenario import maneuver_intervals_s
from ..truth_csv import TruthRecord
from .estimate import DEG_E7, StationEstimate


@dataclass(frozen=True)
class TargetScore:
    """One target's scoring: its result, or why there is none."""

    target_id: int
    estimates: int  # of the target, as given
    on_truth_times: int  # truth measurement times with an estimate of the target
    result: ScenarioResult | None  # None when it could not be scored
    error: str | None = None  # then why


def score_targets(
    station_estimates: Iterable[StationEstimate],
    truth: TruthRecord,
    target_id: int | None = None,
) -> list[TargetScore]:
    """Score ``target_id``, or every target with an estimate on a truth time in the default
    order (:func:`score`'s): the first with a result is the main one.

    A target whose estimates cannot be scored (whoever sent them) carries its error and does
    not stop the others. Raises ValueError (as :func:`score`) only when there is nothing to
    score at all: no estimates, none on a truth time, nothing of a named ``target_id``, or
    no target that could be scored.
    """
    by_target = _by_target(station_estimates)
    step_of = _step_of(truth)
    on = _on_truth_times(by_target, step_of)
    if target_id is not None:
        mine = by_target.get(target_id, [])
        return [_target_score(mine, on.get(target_id, 0), truth, step_of, target_id)]
    order = _default_order(on)
    scoreable = [t for t in order if on[t] > 0]
    if not scoreable:  # raises: none at a truth time
        _evaluate(by_target[order[0]], truth, step_of, order[0])
    scores = [
        _target_score(by_target[t], on[t], truth, step_of, t, raising=False) for t in scoreable
    ]
    if all(s.result is None for s in scores):
        errors = "; ".join(f"target {s.target_id}: {s.error}" for s in scores[:3])
        raise ValueError(f"no target could be scored ({errors})")
    main = next(s for s in scores if s.result is not None)
    return [main, *(s for s in scores if s is not main)]


def score(
    station_estimates: Iterable[StationEstimate],
    truth: TruthRecord,
    target_id: int | None = None,
) -> ScenarioResult:
    """Table 2's convergence of one target's estimates (default: the target with the most
    estimates on truth times, ties to the lowest id).

    Estimates are aligned to the truth's measurement times by ``time_usec == round(t * 1e6)``
    (or, within :data:`NEAR_S`, the nearest truth time, the estimate taken back to it along
    its own velocity: the standard inputs are placed by the receiver's clock);
    a truth time without an estimate is NaN (it says nothing either way about convergence),
    an estimate off every truth time is left out, and of two estimates for one time the first
    counts. Raises ValueError when nothing can be scored (no estimates of the target, or none
    on a truth time).
    """
    by_target = _by_target(station_estimates)
    step_of = _step_of(truth)
    if target_id is None:
        target_id = _default_order(_on_truth_times(by_target, step_of))[0]
    return _evaluate(by_target.get(target_id, []), truth, step_of, target_id)


def _by_target(station_estimates: Iterable[StationEstimate]) -> dict[int, list[StationEstimate]]:
    """Each target's estimates, in arrival order; raises ValueError when there are none."""
    by_target: dict[int, list[StationEstimate]] = {}
    for e in station_estimates:
        by_target.setdefault(e.target_id, []).append(e)
    if not by_target:
        raise ValueError("no estimates were received: nothing to score")
    return by_target


# How far from a truth time an estimate may be and still stand for it: standard inputs with
# no time of their own are placed by the receiver's clock, a few milliseconds after the
# reading; 0.1 s is far above that, and below the 0.2 s between the ownship fixes that
# coasting estimates are placed at, so one of those is never taken for a reading's.
NEAR_S = 0.1


class Steps:
    """The truth's measurement step of a time: ``time_usec == round(t * 1e6)``, or the
    nearest truth time within :data:`NEAR_S`."""

    def __init__(self, truth: TruthRecord) -> None:
        self.times_usec = np.round(truth.times_s * 1e6).astype(np.int64)
        self._exact = {int(u): k for k, u in enumerate(self.times_usec)}

    def get(self, time_usec: int) -> int | None:
        k = self._exact.get(time_usec)
        if k is not None or not len(self.times_usec):
            return k
        i = int(np.searchsorted(self.times_usec, time_usec))
        near = [j for j in (i - 1, i) if 0 <= j < len(self.times_usec)]
        best = min(near, key=lambda j: abs(int(self.times_usec[j]) - time_usec))
        return best if abs(int(self.times_usec[best]) - time_usec) <= NEAR_S * 1e6 else None

    def offset_s(self, time_usec: int, k: int) -> float:
        """How long after truth step ``k`` an estimate at ``time_usec`` is."""
        return (time_usec - int(self.times_usec[k])) * 1e-6


def _step_of(truth: TruthRecord) -> Steps:
    return Steps(truth)


def _on_truth_times(by_target: dict[int, list[StationEstimate]], step_of: Steps) -> dict[int, int]:
    """Per target: how many truth measurement times have an estimate of it."""
    return {
        t: len({k for k in (step_of.get(e.time_usec) for e in mine) if k is not None})
        for t, mine in by_target.items()
    }


def _default_order(on_truth_times: dict[int, int]) -> list[int]:
    """The targets, the one with the most estimates on truth times first (ties: lowest id)."""
    return sorted(on_truth_times, key=lambda t: (-on_truth_times[t], t))


def _target_score(
    mine: list[StationEstimate],
    n_on: int,
    truth: TruthRecord,
    step_of: Steps,
    target_id: int,
    *,
    raising: bool = True,
) -> TargetScore:
    """``mine``: the estimates of ``target_id`` (``n_on`` of them on truth times); its error
    raised, or (not ``raising``) carried."""
    try:
        result = _evaluate(mine, truth, step_of, target_id)
    except (ValueError, ArithmeticError) as exc:  # LinAlgError is a ValueError
        if raising:
            raise ValueError(str(exc)) from exc
        return TargetScore(target_id, len(mine), n_on, None, str(exc))
    return TargetScore(target_id, len(mine), n_on, result)


def _evaluate(
    mine: list[StationEstimate], truth: TruthRecord, step_of: Steps, tid: int
) -> ScenarioResult:
    """:func:`score` of ``mine``, the estimates of target ``tid``."""
    if not mine:
        raise ValueError(f"no estimates of target {tid} were received: nothing to score")
    picked: dict[int, StationEstimate] = {}
    for e in mine:
        k = step_of.get(e.time_usec)
        if k is not None and k not in picked:
            picked[k] = e
    if not picked:
        raise ValueError(
            f"none of the {len(mine)} estimates of target {tid} is at a measurement time of "
            f"the truth (within {NEAR_S} s of round(time_s * 1e6), truth from "
            f"{truth.times_s[0]:g} s to {truth.times_s[-1]:g} s, estimates from "
            f"{mine[0].time_s:g} s): is it the right truth file?"
        )
    steps = np.array(sorted(picked), dtype=np.intp)
    chosen = [picked[int(k)] for k in steps]
    o = truth.scenario.origin

    lat = np.array([e.lat_deg_e7 for e in chosen], dtype=np.float64) * DEG_E7
    lon = np.array([e.lon_deg_e7 for e in chosen], dtype=np.float64) * DEG_E7
    alt = np.array([e.alt_m for e in chosen], dtype=np.float64)
    target_enu_m = geodetic_to_enu(lat, lon, alt, o.latitude_deg, o.longitude_deg, o.altitude_m)
    # v_origin = R_origin R_local^T v_local: the target's local ENU -> ECEF -> the origin's ENU
    # (over 100 km the two frames are turned by about a degree; no flat-earth shortcut).
    vel_local = np.array([e.vel_local_enu_mps for e in chosen], dtype=np.float64)
    r_local = enu_rotation(lat, lon)  # (K, 3, 3)
    r_origin = enu_rotation(o.latitude_deg, o.longitude_deg)  # (3, 3)
    vel_ecef = np.einsum("kji,kj->ki", r_local, vel_local)
    vel_origin = np.einsum("ij,kj->ki", r_origin, vel_ecef)

    n_steps = truth.times_s.shape[0]
    x = np.full((1, n_steps, 6), np.nan)
    x[0, steps, :3] = vel_origin
    # an estimate near a truth time (not on it) is taken back to it along its own velocity
    offset_s = np.array(
        [step_of.offset_s(e.time_usec, int(k)) for e, k in zip(chosen, steps, strict=True)]
    )
    target_enu_m = target_enu_m - vel_origin * offset_s[:, np.newaxis]
    x[0, steps, 3:] = target_enu_m - truth.observer_enu_m[steps]  # R = target - observer
    nis = np.full((1, n_steps), np.nan)
    nis[0, steps] = [e.nis for e in chosen]
    statistic = np.full((1, n_steps), np.nan)
    statistic[0, steps] = [e.window_statistic for e in chosen]
    maneuver = np.zeros((1, n_steps), dtype=bool)
    maneuver[0, steps] = [e.maneuver for e in chosen]
    accepted = np.zeros((1, n_steps), dtype=bool)
    accepted[0, steps] = True
    estimates = Estimates(
        x=x,
        p=None,
        nis=nis,
        statistic=statistic,
        maneuver=maneuver,
        accepted=accepted,
        gated=np.zeros((1, n_steps), dtype=bool),
    )
    scenario_truth = ScenarioTruth(
        times_s=truth.times_s,
        observer_enu_m=truth.observer_enu_m[np.newaxis],
        target_enu_m=truth.target_enu_m[np.newaxis],
        target_vel_enu_mps=truth.target_vel_enu_mps[np.newaxis],
        maneuver_intervals_s=_maneuver_intervals_s(truth),
    )
    return evaluate(truth.scenario, truth.seed, scenario_truth, estimates)


def _maneuver_intervals_s(truth: TruthRecord) -> tuple[tuple[float, float], ...]:
    """(start_s, end_s) of the target's true maneuvers, in time order: those the sim used, as
    the truth file carries them (a recorded target's were found from a tlog the station need
    not have); for a file without them, found from its scenario as the sim finds them."""
    if truth.maneuver_intervals_s is not None:
        return truth.maneuver_intervals_s
    return maneuver_intervals_s(truth.scenario)
