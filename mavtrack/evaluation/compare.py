"""Every method on the same Monte Carlo runs: convergence, RMSE against the bound, consistency.

A :class:`Comparison` holds, for each method run on the same measurements (the composition
root ``mavtrack.scenario_runs.compare`` draws them once and estimates with each), the
:class:`ScenarioResult` Table 2 is made of, the average NEES and NIS with their bands, and the
bounds its RMSE is set against: the posterior Cramer-Rao bound of :mod:`.crb` for the
scenario's truth (its plant noise; the paper's targets have none, so there it is the
deterministic CRB) and, for reference, the same bound with the filters' own nominal plant noise
``filter.sigma_w_mps2``.

Efficiency is RMSE / bound, averaged over the steps of a phase (before the first maneuver,
during the maneuvers, after the last), for position and velocity: 1 is the limit; on a straight
leg a filter within 1.5 is close to it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import ScenarioConfig
from .consistency import Average, Consistency
from .convergence import Array
from .crb import Bound
from .montecarlo import ScenarioResult
from .report import fmt_s, format_table, series, to_json
from .stats import ScenarioStats, stats_of


@dataclass(frozen=True)
class MethodRun:
    method: str
    stats: ScenarioStats  # with NEES (the covariances were stored)
    result: ScenarioResult | None = None  # every run's arrays, when kept (for the figures)

    @property
    def consistency(self) -> Consistency:
        return self.stats.consistency

    @property
    def mode_probabilities(self) -> Array | None:
        """(N, T, M) of a multiple-model estimator (the IMM), else None (the runs kept)."""
        return self.whole().estimates.mode_probabilities

    @property
    def mode_means(self) -> Array | None:
        """(T, M) mean over runs of a multiple-model estimator's (the IMM's), else None."""
        return self.stats.mode_means

    @property
    def mode_names(self) -> tuple[str, ...]:
        """Its modes, in the order of the probabilities."""
        return self.stats.mode_names

    def whole(self) -> ScenarioResult:
        """Every run's arrays (a comparison made with them kept), for the figures."""
        if self.result is None:
            raise ValueError(f"{self.method}: the runs were not kept (only their statistics)")
        return self.result


def method_run(method: str, result: ScenarioResult) -> MethodRun:
    """A method's scored result, kept whole, with its statistics (it must hold covariances)."""
    return MethodRun(method, stats_of(result), result)


@dataclass(frozen=True)
class Comparison:
    cfg: ScenarioConfig
    seed: int
    bound: Bound  # with the truth's plant noise: the information limit
    model_bound: Bound  # with the filters' nominal plant noise sigma_w
    methods: dict[str, MethodRun]

    @property
    def runs(self) -> int:
        return next(iter(self.methods.values())).stats.runs

    @property
    def maneuver_intervals_s(self) -> tuple[tuple[float, float], ...]:
        """The true maneuvers, the same for every method (the same runs)."""
        return next(iter(self.methods.values())).stats.maneuver_intervals_s

    @functools.cached_property
    def reports(self) -> dict[str, dict[str, Any]]:
        """:func:`method_json` of every method, in the order run, computed once (the text and
        the JSON are both made of it)."""
        return {name: method_json(self, name) for name in self.methods}


def efficiency(
    result: ScenarioResult | ScenarioStats, bound: Bound
) -> dict[str, dict[str, float | None]]:
    """Per phase: the mean over its steps of RMSE / bound, for position and velocity."""
    stats = stats_of(result) if isinstance(result, ScenarioResult) else result
    pos, vel = stats.rmse_position_m, stats.rmse_velocity_mps
    out: dict[str, dict[str, float | None]] = {}
    for phase, mask in stats.phases.items():
        row: dict[str, float | None] = {}
        for name, rmse, limit in (
            ("position", pos, bound.position_m),
            ("velocity", vel, bound.velocity_mps),
        ):
            ratio = rmse[mask] / limit[mask]
            ratio = ratio[np.isfinite(ratio)]
            row[name] = float(np.mean(ratio)) if ratio.size else None
        out[phase] = row
    return out


def _average_json(avg: Average) -> dict[str, Any]:
    return {**avg.summary(), "values": series(avg.values)}


def _bound_json(bound: Bound) -> dict[str, Any]:
    return {
        "sigma_w_mps2": bound.sigma_w_mps2,
        "position_m": series(bound.position_m),
        "velocity_mps": series(bound.velocity_mps),
    }


def method_json(comp: Comparison, method: str) -> dict[str, Any]:
    """``mavtrack scenario --json``'s object plus method, bound, efficiency, consistency, modes."""
    m = comp.methods[method]
    modes = None
    if m.mode_means is not None:
        modes = {name: series(m.mode_means[:, i]) for i, name in enumerate(m.mode_names)}
    return {
        **to_json(m.stats),
        "method": method,
        "scenario": comp.cfg.name,
        "bound": _bound_json(comp.bound),
        "model_bound": _bound_json(comp.model_bound),
        "efficiency": efficiency(m.stats, comp.bound),
        "model_efficiency": efficiency(m.stats, comp.model_bound),
        "consistency": {
            "nees": _average_json(m.consistency.nees),
            "nis": _average_json(m.consistency.nis),
        },
        "mode_probabilities": modes,
    }


def comparison_json(comp: Comparison) -> list[dict[str, Any]]:
    """One object per method, in the order they were run."""
    return list(comp.reports.values())


def _ratio(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def _share(v: float | None) -> str:
    return "-" if v is None else f"{v:.0%}"


def _median_s(report: dict[str, Any], segment: str) -> str:
    seg = report["convergence"].get(segment)
    if seg is None:
        return "-"
    return fmt_s(seg["total"]["median_s"])


def _sigma(bound: Bound) -> str:
    return f"plant noise {bound.sigma_w_mps2:g} m/s^2" + (
        " (the deterministic CRB)" if bound.sigma_w_mps2 == 0 else ""
    )


def format_comparison(comp: Comparison) -> str:
    """The text `mavtrack compare` prints for one scenario: each method, then a summary."""
    reports = comp.reports
    lines = [f"=== {comp.cfg.name}: {comp.cfg.description}".rstrip(": ")]
    same_bound = comp.bound.sigma_w_mps2 == comp.model_bound.sigma_w_mps2
    for name, report in reports.items():
        m = comp.methods[name]
        lines += ["", f"--- method: {name}", format_table(report)]
        lines.append(f"RMSE / bound (efficiency), bound with the truth's {_sigma(comp.bound)}")
        if not same_bound:
            lines[-1] += f"; [with the filters' {_sigma(comp.model_bound)}]"
        for phase, row in report["efficiency"].items():
            text = (
                f"{phase:<8} position {_ratio(row['position']):>6}  "
                f"velocity {_ratio(row['velocity']):>6}"
            )
            if not same_bound:
                mrow = report["model_efficiency"][phase]
                text += f"   [{_ratio(mrow['position'])}, {_ratio(mrow['velocity'])}]"
            lines.append(text)
        for label, avg in (("NEES", m.consistency.nees), ("NIS", m.consistency.nis)):
            inside = ", ".join(
                f"{k} {_share(v)}" for k, v in avg.inside.items() if k != "all" and v is not None
            )
            m_value = avg.summary()["median"]
            median = "-" if m_value is None else f"{m_value:.2f}"
            lines.append(
                f"average {label} ({avg.dof} dof): inside [{avg.band[0]:.2f}, {avg.band[1]:.2f}] "
                f"on {_share(avg.inside['all'])} of steps ({inside}); median {median}"
            )
    lines += ["", f"summary: {comp.cfg.name}, {comp.runs} runs, seed {comp.seed}"]
    lines += summary_lines(comp)
    return "\n".join(lines)


SUMMARY_HEADER = (
    f"{'method':<7} {'total before':>12} {'total after':>11} {'detected':>8} "
    f"{'eff. pos/vel before':>19} {'eff. pos/vel after':>18} {'NEES in':>7} {'NIS in':>6}"
)


def summary_lines(comp: Comparison, prefix: str = "") -> list[str]:
    """The summary table: a header, then a line per method, each after ``prefix``.

    Columns: median total convergence before and after the turn (s from the start), median
    delay from the turn's start to its detection (s), efficiency (RMSE / bound) of position
    and velocity before and after, and the share of steps whose average NEES and NIS are
    inside their 95% bands.
    """
    lines = [" " * len(prefix) + SUMMARY_HEADER]
    for name, report in comp.reports.items():
        eff = report["efficiency"]
        before = eff.get("before", {})
        after = eff.get("after", {})
        m = comp.methods[name]
        lines.append(
            f"{prefix}{name:<7} {_median_s(report, 'before'):>12} "
            f"{_median_s(report, 'after'):>11} {_delay_s(report):>8} "
            f"{_ratio(before.get('position')) + ' / ' + _ratio(before.get('velocity')):>19} "
            f"{_ratio(after.get('position')) + ' / ' + _ratio(after.get('velocity')):>18} "
            f"{_share(m.consistency.nees.inside['all']):>7} "
            f"{_share(m.consistency.nis.inside['all']):>6}"
        )
    return lines


def _delay_s(report: dict[str, Any]) -> str:
    if "during" not in report["maneuver_flags"]:
        return "-"  # no maneuver in the scenario
    return fmt_s(report["maneuver_flags"]["detection_delay_s"]["median_s"])
