"""The parts of a run that are scored apart, made of the true maneuvers' (start_s, end_s).

- Table 2's segments: "before" the first maneuver starts, and "after" (from that start to the
  run's end); convergence is measured on each.
- The phases: "before" the first maneuver, "during" (from the first maneuver's start to the
  last one's end, the straight legs between maneuvers included, as it has always been, so the
  numbers of a scenario with several maneuvers stay comparable), "after" the last one ends.
- The per-maneuver phases, for several maneuvers: "maneuver_k" (k from 1, in time order)
  from the k-th maneuver's start to its end, and "after_k" from its end to the next one's start
  (the run's end for the last). Overlapping maneuvers (a turn during a climb) are one.

A scenario without a maneuver has one segment and one phase, "before", the whole run, and no
per-maneuver phases. Every mask is (T,) over the measurement times.
"""

from __future__ import annotations

import numpy as np

from .convergence import Array, BoolArray

Intervals = tuple[tuple[float, float], ...]


def masks(
    maneuver_intervals_s: Intervals, times_s: Array
) -> tuple[dict[str, BoolArray], dict[str, BoolArray]]:
    """(Table 2's segments, the before/during/after phases)."""
    if not maneuver_intervals_s:
        everything = np.ones(times_s.shape, dtype=bool)
        return {"before": everything}, {"before": everything}
    start_s = min(a for a, _ in maneuver_intervals_s)
    end_s = max(b for _, b in maneuver_intervals_s)
    before = times_s < start_s
    segments = {"before": before, "after": ~before}
    phases = {"before": before, "during": ~before & (times_s < end_s), "after": times_s >= end_s}
    return segments, phases


def merged(maneuver_intervals_s: Intervals, end_s: float = np.inf) -> Intervals:
    """The intervals in time order: overlapping or touching ones joined (no straight flight
    between them), zero-length ones (a change to the value held) and those starting at or
    after ``end_s`` (the run's end) dropped, starts clipped at 0; an end past ``end_s`` is
    kept, so that no step counts as after a maneuver still under way. The one rule for
    simulated and recorded maneuvers alike (``sim.scenario`` calls it)."""
    out: list[tuple[float, float]] = []
    for a, b in sorted((max(a, 0.0), b) for a, b in maneuver_intervals_s):
        if b <= a or a >= end_s:
            continue
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return tuple(out)


def maneuver_phases(maneuver_intervals_s: Intervals, times_s: Array) -> dict[str, BoolArray]:
    """The per-maneuver phases maneuver_1, after_1, maneuver_2, ... as (T,) masks."""
    intervals = merged(maneuver_intervals_s)
    out: dict[str, BoolArray] = {}
    for k, (start_s, end_s) in enumerate(intervals, start=1):
        next_s = intervals[k][0] if k < len(intervals) else np.inf
        out[f"maneuver_{k}"] = (times_s >= start_s) & (times_s < end_s)
        out[f"after_{k}"] = (times_s >= end_s) & (times_s < next_s)
    return out
