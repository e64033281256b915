"""The paper's Figs. 4-7 for one Monte Carlo run, with the spread over all runs beside it.

``write_figures`` draws one run (``run_index``) of a :class:`ScenarioResult` against its truth
and writes six PNGs:

- ``paths.png``: true and estimated target path and the observer path, east-north in km (Fig. 4);
  the estimated path is the observer's position plus the estimated relative position R.
- ``speed.png``, ``course.png``, ``elevation.png``: truth and estimate against time (Figs. 5-7),
  the Monte Carlo median and 10-90% band of the estimate, and below, the error against the
  acceptance tolerance of Table 2 (the paper gives none for elevation; ours is configured).
- ``maneuver.png``: the sliding-window statistic d (52) against the threshold c, the steps
  declared maneuvering, and the share of runs declaring one at each step.
- ``rmse.png``: position and velocity RMSE over the runs.

The true turn is shaded grey, its start dashed and its end dotted, in every time plot.
Course is plotted continuously (unwrapped) and the estimate drawn within 180 deg of the truth,
so crossing north does not draw a spurious 360 deg jump. Elevation is the conventional angle
above the observer's horizontal (see the reading notes; the paper's angle is 90 deg minus it).

matplotlib is optional (``pip install 'mavtrack[plots]'``); it is imported only here, and only
its object API is used (``matplotlib.figure.Figure`` rendered by Agg): no pyplot, no global
state, nothing left open.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .convergence import Array, BoolArray, course_deg, elevation_deg
from .montecarlo import ScenarioResult, rmse_over_time

__all__ = ["FIGURES", "write_figures"]

FIGURES = ("paths", "speed", "course", "elevation", "maneuver", "rmse")

_TRUTH = {"color": "black", "linewidth": 1.6, "label": "truth"}
_ESTIMATE = {"color": "tab:blue", "linewidth": 1.0, "label": "estimate"}
_MEDIAN = {"color": "tab:orange", "linewidth": 1.0, "linestyle": ":"}
_BAND = {"color": "tab:orange", "alpha": 0.25, "linewidth": 0}
TURN_SHADE = {"color": "0.5", "alpha": 0.15, "linewidth": 0}  # a true maneuver, in every figure
_TURN_LINE = {"color": "0.3", "linestyle": "--", "linewidth": 1.0}
_DPI = 120


@dataclass(frozen=True)
class _Run:
    """What every figure needs: the scenario, the chosen run, the turn and a title."""

    result: ScenarioResult
    index: int
    times_s: Array  # (T,)
    has_estimate: BoolArray  # (T,): steps where every run has an estimate
    turn_s: tuple[float, float] | None  # the true turn's (start, end)

    @property
    def title(self) -> str:
        r = self.result
        return f"{r.cfg.name}, run {self.index} (of {r.runs} Monte Carlo runs, seed {r.seed})"

    def estimated(self, values: Array) -> Array:
        """(N, T) values with NaN wherever any run has no estimate yet."""
        return np.where(self.has_estimate, values, np.nan)


def _figure_class() -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise RuntimeError("figures need matplotlib: pip install 'mavtrack[plots]'") from exc
    return Figure


def missing_matplotlib() -> str | None:
    """Why no figure can be drawn (matplotlib is not installed: ``mavtrack[plots]``), or None.
    A command given ``--plots`` without it says this in one line and does the rest."""
    try:
        _figure_class()
    except RuntimeError:
        return "matplotlib is not installed (pip install matplotlib, or the extra mavtrack[plots])"
    return None


def new_figure(**kwargs: Any) -> Any:
    """A matplotlib Figure (object API, no pyplot state), constrained layout; RuntimeError
    when matplotlib is not installed."""
    return _figure_class()(layout="constrained", **kwargs)


def save_figure(fig: Any, path: Path) -> None:
    """Write ``fig`` as a PNG at this project's resolution and free what it drew."""
    fig.savefig(path, dpi=_DPI)
    fig.clear()


def write_figures(result: ScenarioResult, outdir: Path, run_index: int = 0) -> list[Path]:
    """Write the six figures for run ``run_index`` into ``outdir`` (created if needed).

    Returns the paths written, in the order of :data:`FIGURES`. Raises RuntimeError when
    matplotlib is not installed and IndexError for a run the result does not hold.
    """
    _figure_class()  # fail early without matplotlib
    if not 0 <= run_index < result.runs:
        raise IndexError(f"run_index {run_index} is outside 0..{result.runs - 1}")
    x = result.estimates.x
    intervals = result.truth.maneuver_intervals_s
    run = _Run(
        result=result,
        index=run_index,
        times_s=result.truth.times_s,
        has_estimate=np.asarray(np.isfinite(x).all(axis=(0, 2))),
        turn_s=(min(a for a, _ in intervals), max(b for _, b in intervals)) if intervals else None,
    )
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written = []
    for name in FIGURES:
        fig = new_figure(figsize=(9.0, 6.0))
        _DRAW[name](fig, run)
        fig.suptitle(run.title)
        path = outdir / f"{name}.png"
        save_figure(fig, path)
        written.append(path)
    return written


# --- helpers shared by the time plots ---------------------------------------------------------


def _mark_turn(ax: Any, run: _Run, label: bool = True) -> None:
    """Shade each true maneuver and draw its start and end (the straight legs between them
    are left clear)."""
    last_s = float(run.times_s[-1])
    for n, (start_s, end_s) in enumerate(run.result.truth.maneuver_intervals_s):
        first = label and n == 0
        end_s = min(end_s, last_s)
        ax.axvspan(start_s, end_s, **TURN_SHADE, label="true maneuver" if first else None)
        ax.axvline(start_s, **_TURN_LINE, label="maneuver starts" if first else None)
        if end_s > start_s:
            style = _TURN_LINE | {"linestyle": ":"}
            ax.axvline(end_s, **style, label="maneuver ends" if first else None)


def _spread(ax: Any, run: _Run, t: Array, values: Array, what: str) -> None:
    """Monte Carlo median and 10-90% band of ``values`` (N, T) over runs."""
    has = run.has_estimate
    lo, med, hi = np.full((3, t.size), np.nan)
    lo[has], med[has], hi[has] = np.percentile(values[:, has], [10.0, 50.0, 90.0], axis=0)
    n = run.result.runs
    ax.fill_between(t, lo, hi, **_BAND, label=f"{what}: 10-90% of {n} runs")
    ax.plot(t, med, **_MEDIAN, label=f"{what}: median of {n} runs")


def _value_and_error(
    fig: Any,
    run: _Run,
    truth: Array,
    estimate: Array,
    error: Array,
    quantity: str,
    unit: str,
    tolerance: float,
) -> None:
    """Top: truth, this run's estimate and the Monte Carlo spread. Bottom: error vs tolerance."""
    t, i = run.times_s, run.index
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    _mark_turn(top, run)
    _spread(top, run, t, estimate, "estimate")
    top.plot(t, truth[i], **_TRUTH)
    top.plot(t, run.estimated(estimate)[i], **_ESTIMATE)
    top.set_ylabel(f"{quantity} ({unit})")
    top.legend(loc="best", fontsize="small")
    top.grid(True, alpha=0.3)

    err = run.estimated(error)
    _mark_turn(bottom, run, label=False)
    _spread(bottom, run, t, err, "error")
    bottom.plot(t, err[i], color="tab:blue", linewidth=0.8, label=f"run {i}")
    bottom.axhline(0.0, color="black", linewidth=0.6)
    for sign in (1.0, -1.0):
        bottom.axhline(
            sign * tolerance,
            color="tab:red",
            linestyle="-.",
            linewidth=0.9,
            label=f"tolerance ±{tolerance:g} {unit}" if sign > 0 else None,
        )
    if np.nanmax(np.abs(err[i]), initial=0.0) > 10.0 * tolerance:
        # linear within the tolerance, logarithmic beyond: both the acceptance band and the
        # large errors of the initial transient or the turn stay readable
        bottom.set_yscale("symlog", linthresh=tolerance)
        bottom.yaxis.set_major_formatter(lambda v, _pos: f"{v:g}")
    bottom.set_ylabel(f"{quantity} error ({unit})")
    bottom.set_xlabel("time (s)")
    bottom.legend(loc="best", fontsize="small")
    bottom.grid(True, alpha=0.3)


def _flagged_spans_s(times_s: Array, flags: BoolArray) -> list[tuple[float, float]]:
    """(start, end) of each block of consecutive flagged steps, each step half a step wide
    either side, so a single flagged step still shows."""
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    half_s = 0.5 * float(np.median(np.diff(times_s))) if times_s.size > 1 else 0.5
    return [
        (float(times_s[a]) - half_s, float(times_s[b]) + half_s)
        for a, b in zip(starts, ends, strict=True)
    ]


def _wrap_deg(angle_deg: Array) -> Array:
    """Into [-180, 180)."""
    return np.asarray(np.mod(angle_deg + 180.0, 360.0) - 180.0)


# --- the six figures ----------------------------------------------------------------------------


def _paths(fig: Any, run: _Run) -> None:
    d, i = run.result.truth, run.index
    observer_km = d.observer_enu_m[i] / 1000.0
    target_km = d.target_enu_m[i] / 1000.0
    estimate_km = (d.observer_enu_m[i] + run.result.estimates.x[i, :, 3:]) / 1000.0
    ax = fig.subplots()
    ax.plot(target_km[:, 0], target_km[:, 1], **_TRUTH | {"label": "target, truth"})
    ax.plot(estimate_km[:, 0], estimate_km[:, 1], **_ESTIMATE | {"label": "target, estimate"})
    ax.plot(
        observer_km[:, 0], observer_km[:, 1], color="tab:green", linewidth=1.6, label="observer"
    )
    ax.plot(*target_km[0, :2], "o", color="black", markersize=5, label="start (t = 0 s)")
    ax.plot(*observer_km[0, :2], "o", color="tab:green", markersize=5)
    if run.turn_s is not None:
        k = int(np.searchsorted(run.times_s, run.turn_s[0]))
        if k < run.times_s.size:
            ax.plot(*target_km[k, :2], "v", color="tab:red", markersize=8, label="maneuver starts")
            ax.plot(*observer_km[k, :2], "v", color="tab:red", markersize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    ax.set_title("target and observer paths (Fig. 4)")


def _speed(fig: Any, run: _Run) -> None:
    r = run.result
    truth = np.linalg.norm(r.truth.target_vel_enu_mps, axis=-1)
    estimate = np.linalg.norm(r.estimates.x[..., :3], axis=-1)
    tol = r.cfg.evaluation.speed_tolerance_mps
    _value_and_error(fig, run, truth, estimate, estimate - truth, "speed", "m/s", tol)
    fig.axes[0].set_title("target speed (Fig. 5)")


def _course(fig: Any, run: _Run) -> None:
    r = run.result
    truth = np.degrees(np.unwrap(np.radians(course_deg(r.truth.target_vel_enu_mps)), axis=-1))
    error = _wrap_deg(course_deg(r.estimates.x[..., :3]) - truth)
    # the estimate drawn within 180 deg of the (continuous) truth: no jumps across north
    estimate = truth + error
    tol = r.cfg.evaluation.course_tolerance_deg
    _value_and_error(fig, run, truth, estimate, error, "course", "deg", tol)
    fig.axes[0].set_title("target course, clockwise from north (Fig. 6)")
    fig.axes[0].set_ylabel("course (deg, unwrapped)")


def _elevation(fig: Any, run: _Run) -> None:
    r = run.result
    truth = elevation_deg(r.truth.relative_enu_m)
    estimate = elevation_deg(r.estimates.x[..., 3:])
    tol = r.cfg.evaluation.elevation_tolerance_deg
    _value_and_error(fig, run, truth, estimate, estimate - truth, "elevation", "deg", tol)
    fig.axes[0].set_title("line-of-sight elevation above the observer's horizontal (Fig. 7)")


def _maneuver(fig: Any, run: _Run) -> None:
    r, t, i = run.result, run.times_s, run.index
    params = r.cfg.filter.params()
    c = float(params.thresholds[-1])
    flags = r.estimates.maneuver
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    _mark_turn(top, run)
    for n, (start_s, end_s) in enumerate(_flagged_spans_s(t, flags[i])):
        top.axvspan(
            start_s,
            end_s,
            color="tab:orange",
            alpha=0.35,
            linewidth=0,
            label="the estimator's maneuver flag" if n == 0 else None,
        )
    top.semilogy(
        t, r.estimates.statistic[i], color="tab:blue", linewidth=1.0, label="window statistic d"
    )
    top.axhline(
        c,
        color="tab:red",
        linestyle="-.",
        linewidth=1.0,
        label=f"threshold c = {c:.2f} (χ², {3 * params.window} dof, {params.confidence:.0%})",
    )
    top.set_ylabel(f"d: NIS summed over {params.window} steps (dimensionless)")
    top.legend(loc="upper left", fontsize="small")
    top.grid(True, alpha=0.3)
    top.set_title("maneuver detection, eqs (49)-(53)")

    _mark_turn(bottom, run, label=False)
    share = np.mean(flags, axis=0) * 100.0
    bottom.fill_between(t, 0.0, share, step="mid", color="tab:orange", alpha=0.6, linewidth=0)
    bottom.set_ylim(0.0, 100.0)
    bottom.set_ylabel(f"runs declaring (% of {r.runs})")
    bottom.set_xlabel("time (s)")
    bottom.grid(True, alpha=0.3)


def _rmse(fig: Any, run: _Run) -> None:
    t = run.times_s
    position_m, velocity_mps = rmse_over_time(run.result)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for ax, values, label, unit in (
        (top, position_m, "position", "m"),
        (bottom, velocity_mps, "velocity", "m/s"),
    ):
        _mark_turn(ax, run, label=ax is top)
        ax.semilogy(t, values, color="tab:blue", linewidth=1.0, label=f"{label} RMSE")
        ax.set_ylabel(f"{label} RMSE ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    top.set_title(f"RMSE over {run.result.runs} runs")
    bottom.set_xlabel("time (s)")


_DRAW: dict[str, Callable[[Any, _Run], None]] = {
    "paths": _paths,
    "speed": _speed,
    "course": _course,
    "elevation": _elevation,
    "maneuver": _maneuver,
    "rmse": _rmse,
}
