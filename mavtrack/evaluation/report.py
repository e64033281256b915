"""Table 2 side by side with the paper: as text for people and as JSON for tools.

The JSON shape (stable, read by other tools; keys are only ever added)::

    {"scenario": str, "runs": int, "seed": int,
     "convergence": {"before"|"after": {"course"|"speed"|"elevation"|"total"|"vertical_speed":
         {"median_s": float|null, "p10_s": ..., "p90_s": ..., "converged_fraction": float,
          "paper_s": float|null}}},
     "rmse": {"time_s": [...], "position_m": [...], "velocity_mps": [...],
              "mean": {"before"|"during"|"after": {"position_m": float, "velocity_mps": float}}},
     "maneuver_flags": {"before"|"during"|"after": float|null (share of steps flagged),
                        "detection_delay_s": {"median_s", "p10_s", "p90_s", "converged_fraction"}},
     "tolerances": {QUANTITY: float},
     "maneuver_intervals_s": [[start_s, end_s], ...] (maneuver_1, maneuver_2, ...),
     "within_tolerance": {PHASE: {QUANTITY: float|null (share of estimated steps)}},
     "error_percentiles": {PHASE: {QUANTITY: {"p50": float|null, "p90": ..., "p99": ...}}}}

QUANTITY is course (deg), speed (m/s), elevation (deg) or vertical_speed (m/s); "total" is
Table 2's (course, speed and elevation at once: the vertical speed is on its own row). PHASE is
before, during, after (as in "rmse") and then maneuver_1, after_1, maneuver_2, ... (see
:mod:`.phases`); the last two keys pool every run and estimated step of the phase
(:mod:`.accuracy`).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np

from .convergence import QUANTITIES, TABLE2_QUANTITIES, Array, summarize
from .montecarlo import ScenarioResult
from .phases import merged
from .stats import ScenarioStats, stats_of

ROWS = (*TABLE2_QUANTITIES, "total", "vertical_speed")


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def series(values: Array) -> list[float | None]:
    """A per-step array as JSON: floats, None where not finite."""
    return [_finite_or_none(v) for v in values.tolist()]


def to_json(result: ScenarioResult | ScenarioStats) -> dict[str, Any]:
    """The report of a result held whole or of a study's statistics (the same numbers)."""
    stats = stats_of(result) if isinstance(result, ScenarioResult) else result
    paper = stats.cfg.paper
    convergence: dict[str, Any] = {}
    for seg, times in stats.convergence.items():
        paper_seg = getattr(paper, seg) if paper is not None else None
        convergence[seg] = {
            q: {**asdict(summarize(times[q])), "paper_s": getattr(paper_seg, f"{q}_s", None)}
            for q in ROWS
        }
    pos, vel = stats.rmse_position_m, stats.rmse_velocity_mps
    mean = {
        phase: {
            "position_m": _finite_or_none(float(np.nanmean(pos[m])))
            if np.isfinite(pos[m]).any()
            else None,
            "velocity_mps": _finite_or_none(float(np.nanmean(vel[m])))
            if np.isfinite(vel[m]).any()
            else None,
        }
        for phase, m in stats.phases.items()
    }
    counts, n = stats.counts, stats.runs
    flags: dict[str, Any] = {  # None for a phase with no step (a run that ends in the turn)
        phase: _share(counts["maneuver"], m, n * int(m.sum())) if m.any() else None
        for phase, m in stats.phases.items()
    }
    flags["detection_delay_s"] = asdict(summarize(stats.detection_delays_s))
    all_phases = {**stats.phases, **stats.maneuver_phases}
    tol = stats.tolerances
    return {
        "scenario": stats.cfg.name,
        "runs": n,
        "seed": stats.seed,
        "convergence": convergence,
        "rmse": {
            "time_s": stats.times_s.tolist(),
            "position_m": series(pos),
            "velocity_mps": series(vel),
            "mean": mean,
        },
        "maneuver_flags": flags,
        "tolerances": tol,
        "maneuver_intervals_s": [list(m) for m in merged(stats.maneuver_intervals_s)],
        "within_tolerance": {
            phase: {q: _within(counts[f"within/{q}"], counts[f"finite/{q}"], m) for q in QUANTITIES}
            for phase, m in all_phases.items()
        },
        "error_percentiles": {
            phase: {q: stats.error_percentiles[phase][q] for q in QUANTITIES}
            for phase in all_phases
        },
    }


def _share(count: np.ndarray, mask: np.ndarray, of: int) -> float:
    """A count over runs summed over the steps of ``mask``, as a share of ``of``."""
    return float(int(count[mask].sum()) / of)


def _within(within: np.ndarray, finite: np.ndarray, mask: np.ndarray) -> float | None:
    """The share of estimated (run, step) pairs of a phase within tolerance (as
    :func:`.accuracy.within_share`), None when it has none."""
    have = int(finite[mask].sum())
    return _share(within, mask, have) if have else None


def fmt_s(v: float | None) -> str:
    """A time in whole seconds, "never" for None."""
    return "never" if v is None else f"{v:.0f}"


def format_table(report: dict[str, Any]) -> str:
    """The convergence table beside the paper's single run, plus RMSE and maneuver flags."""
    lines = [
        f"{report['scenario']}: "
        + (f"{report['runs']} Monte Carlo runs" if report["runs"] > 1 else "1 run")
        + f", seed {report['seed']}",
        "convergence time (s from the start of the run): median [p10, p90], share converged",
        f"{'segment':<8} {'quantity':<14} {'median':>7} {'p10':>7} {'p90':>7} "
        f"{'conv.':>6} {'paper':>6}",
    ]
    for seg, rows in report["convergence"].items():
        for q, s in rows.items():
            paper = "-" if s["paper_s"] is None else f"{s['paper_s']:.0f}"
            lines.append(
                f"{seg:<8} {q:<14} {fmt_s(s['median_s']):>7} {fmt_s(s['p10_s']):>7} "
                f"{fmt_s(s['p90_s']):>7} {s['converged_fraction']:>6.0%} {paper:>6}"
            )
    lines.append("mean RMSE over the phase: position (m), velocity (m/s); share of steps flagged")
    for phase, m in report["rmse"]["mean"].items():
        pos = "-" if m["position_m"] is None else f"{m['position_m']:.1f}"
        vel = "-" if m["velocity_mps"] is None else f"{m['velocity_mps']:.2f}"
        share = report["maneuver_flags"][phase]
        flagged = "-" if share is None else f"{share:.1%}"
        lines.append(f"{phase:<8} position {pos:>9}  velocity {vel:>8}  flagged {flagged:>6}")
    delay = report["maneuver_flags"]["detection_delay_s"]
    if delay["converged_fraction"] > 0:
        lines.append(
            f"maneuver detected after {fmt_s(delay['median_s'])} s (median; "
            f"p10 {fmt_s(delay['p10_s'])}, p90 {fmt_s(delay['p90_s'])}) "
            f"in {delay['converged_fraction']:.0%} of runs"
        )
    return "\n".join(lines + accuracy_lines(report))


_UNITS = {"course": "deg", "speed": "m/s", "elevation": "deg", "vertical_speed": "m/s"}
_CELL = 22


def _num(v: float) -> str:
    return f"{v:.0f}" if v >= 100 else f"{v:.1f}" if v >= 10 else f"{v:.2f}"


def _cell(share: float | None, pct: dict[str, float | None]) -> str:
    if share is None or None in pct.values():
        return "-"
    return f"{share:.0%} " + "/".join(_num(v) for v in pct.values() if v is not None)


def accuracy_lines(report: dict[str, Any]) -> list[str]:
    """Per phase and quantity: the share of estimated steps within tolerance, then the
    absolute error's p50/p90/p99 (none for a report without them)."""
    within, pct = report.get("within_tolerance"), report.get("error_percentiles")
    if not within or pct is None:
        return []
    tol = report["tolerances"]
    quantities = list(next(iter(within.values())))
    heads = [f"{q} ({tol[q]:g} {_UNITS.get(q, '')})" for q in quantities]
    lines = [
        "share of estimated steps within tolerance, then the error's p50/p90/p99 (runs pooled)",
        f"{'phase':<12}" + "".join(f"{h:<{_CELL}}" for h in heads).rstrip(),
    ]
    for phase, shares in within.items():
        cells = "".join(f"{_cell(shares[q], pct[phase][q]):<{_CELL}}" for q in quantities)
        lines.append(f"{phase:<12}{cells}".rstrip())
    return lines
