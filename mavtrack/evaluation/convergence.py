"""Table 2's measure: when does each error come within its tolerance and stay there?

All arrays are stacked over runs (N, T). A run has converged on a segment at the earliest time
from which the error stays within tolerance at every step up to the segment's end (the maneuver
start, or the end of the run). Times are counted from the start of the run, as in Table 2.
Steps without an estimate (NaN: before initiation, or an estimate lost on the way to the
station) say nothing either way: a run converges at the first step that has an estimate within
tolerance and after which every step that has one stays within it.

Quantities: Table 2's course, speed and elevation, and the vertical speed (the up component of
the target's velocity, which none of the three shows: a level course and speed hide a climb).
"total" is Table 2's: the time from which course, speed and elevation all hold, so it can be
set beside the paper's; the vertical speed is reported on its own row and is not part of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

TABLE2_QUANTITIES = ("course", "speed", "elevation")  # what Table 2's "total" is made of
QUANTITIES = (*TABLE2_QUANTITIES, "vertical_speed")


@dataclass(frozen=True)
class Errors:
    """Absolute errors per run and step: course and elevation in deg, speeds in m/s."""

    course_deg: Array
    speed_mps: Array
    elevation_deg: Array
    vertical_speed_mps: Array  # |estimated - true| up component of the target's velocity

    def by_quantity(self) -> dict[str, Array]:
        """quantity of :data:`QUANTITIES` -> its (N, T) absolute errors."""
        values = (self.course_deg, self.speed_mps, self.elevation_deg, self.vertical_speed_mps)
        return dict(zip(QUANTITIES, values, strict=True))


def course_deg(vel_enu_mps: Array) -> Array:
    """Course over ground, clockwise from north, in [0, 360)."""
    return np.asarray(
        np.mod(np.degrees(np.arctan2(vel_enu_mps[..., 0], vel_enu_mps[..., 1])), 360.0)
    )


def elevation_deg(rel_enu_m: Array) -> Array:
    """Line-of-sight elevation above the observer's horizontal."""
    return np.asarray(
        np.degrees(np.arctan2(rel_enu_m[..., 2], np.hypot(rel_enu_m[..., 0], rel_enu_m[..., 1])))
    )


def errors(
    est_vel_enu_mps: Array,
    est_rel_enu_m: Array,
    true_vel_enu_mps: Array,
    true_rel_enu_m: Array,
    min_course_speed_mps: float = 0.0,
) -> Errors:
    """Absolute errors; the course's NaN (not scored, as a step without an estimate) where the
    true horizontal speed is below ``min_course_speed_mps`` or zero: no course to miss."""
    d_course = (
        np.mod(course_deg(est_vel_enu_mps) - course_deg(true_vel_enu_mps) + 180.0, 360.0) - 180.0
    )
    true_horizontal = np.hypot(true_vel_enu_mps[..., 0], true_vel_enu_mps[..., 1])
    no_course = (true_horizontal < min_course_speed_mps) | (true_horizontal == 0.0)
    d_course = np.where(no_course, np.nan, d_course)
    d_speed = np.linalg.norm(est_vel_enu_mps, axis=-1) - np.linalg.norm(true_vel_enu_mps, axis=-1)
    d_elev = elevation_deg(est_rel_enu_m) - elevation_deg(true_rel_enu_m)
    d_up = est_vel_enu_mps[..., 2] - true_vel_enu_mps[..., 2]
    return Errors(np.abs(d_course), np.abs(d_speed), np.abs(d_elev), np.abs(d_up))


def convergence_times_s(
    within: BoolArray, times_s: Array, segment: BoolArray, present: BoolArray | None = None
) -> Array:
    """Per run, the earliest segment time from which ``within`` holds to the segment's end.

    within (N, T) bool; segment (T,) bool, one contiguous block; present (N, T): where an
    estimate exists (default: everywhere). inf where a run never converges (no estimate, or
    outside the tolerance at the last estimate of the segment).
    """
    idx = np.flatnonzero(segment)
    if idx.size == 0:
        return np.full(within.shape[0], np.inf)
    have = np.ones_like(within) if present is None else present
    seg, seg_have = within[:, idx], have[:, idx]
    ok = seg | ~seg_have  # a missing step does not break a run of good ones
    # holds_to_end[k]: within at every step with an estimate from k to the segment's end
    holds_to_end = np.flip(np.logical_and.accumulate(np.flip(ok, axis=1), axis=1), axis=1)
    start = holds_to_end & seg_have & seg
    first = np.argmax(start, axis=1)
    t = times_s[idx][first]
    return np.where(start.any(axis=1), t, np.inf)


def segment_convergence(
    err: Errors,
    tolerances: dict[str, float],
    times_s: Array,
    segment: BoolArray,
) -> dict[str, Array]:
    """Convergence times (N,) of every quantity ``tolerances`` names, and "total": Table 2's,
    course, speed and elevation at once (the vertical speed is not part of it)."""
    out = {
        q: convergence_times_s(e <= tolerances[q], times_s, segment, np.isfinite(e))
        for q, e in err.by_quantity().items()
        if q in tolerances
    }
    # from the latest of the three on, all three hold to the end; a quantity with nothing to
    # score in the segment (the course of a target at rest throughout) does not hold it back
    idx = np.flatnonzero(segment)
    by_q = err.by_quantity()
    scored = [np.isfinite(by_q[q][:, idx]).any(axis=1) for q in TABLE2_QUANTITIES]
    times = [
        np.where(has, out[q], -np.inf) for q, has in zip(TABLE2_QUANTITIES, scored, strict=True)
    ]
    total = np.maximum.reduce(times)
    out["total"] = np.where(np.logical_or.reduce(scored), total, np.inf)
    return out


@dataclass(frozen=True)
class Summary:
    """Median and 10th/90th percentiles over runs; None where that share never converged."""

    median_s: float | None
    p10_s: float | None
    p90_s: float | None
    converged_fraction: float


def summarize(times_s: Array) -> Summary:
    """Statistics over all runs, a run that never converged counting as 'never' (infinite):
    the median is None when fewer than half of the runs converged."""

    def pct(q: float) -> float | None:
        v = float(np.percentile(times_s, q, method="lower"))
        return None if not np.isfinite(v) else v

    return Summary(pct(50), pct(10), pct(90), float(np.mean(np.isfinite(times_s))))
