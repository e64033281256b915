"""Figures of a :class:`~mavtrack.evaluation.compare.Comparison`, method beside method.

``write_comparison_figures(comparison, outdir)`` writes into ``outdir/<scenario>/``:

- ``rmse_bound.png``: position and velocity RMSE of each method against the posterior
  Cramer-Rao bound (truth's plant noise, solid) and the bound with the filters' own plant noise
  (dashed, when it differs);
- ``consistency.png``: average NEES (6 dof) and NIS (3 dof) of each method with the two-sided
  95% band;
- ``modes.png``: the IMM's mode probabilities, mean over the runs, and the share of runs in which
  the straight mode has less than half the probability;
- ``<method>/``: the six single-run figures of :func:`mavtrack.evaluation.plots.write_figures`.

``write_sweep_figure(key, labels, comparisons, outdir)`` (``compare --sweep --plots``) writes
``outdir/<scenario>/sweep_<key>.png``: the velocity RMSE and the average NEES of each method at
each value of the swept setting (colour the value, line style the method), each on its own time
grid, with the bound (once if the same for every value) and the band; a method the setting does
not change is drawn once.

Every true maneuver is shaded. matplotlib's object API only (see :mod:`.plots`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .compare import Comparison
from .plots import TURN_SHADE, new_figure, save_figure, write_figures

__all__ = ["COMPARISON_FIGURES", "write_comparison_figures", "write_sweep_figure"]

COMPARISON_FIGURES = ("rmse_bound", "consistency", "modes")
_COLORS = {"paper": "tab:blue", "imm": "tab:orange", "vsimm": "tab:green"}


def _shade_maneuvers(ax: Any, comp: Comparison, label: bool = True) -> None:
    for n, (start_s, end_s) in enumerate(comp.maneuver_intervals_s):
        ax.axvspan(
            start_s,
            max(end_s, start_s + 0.5),
            **TURN_SHADE,
            label="true maneuver" if label and n == 0 else None,
        )


def _rmse_bound(fig: Any, comp: Comparison) -> None:
    top, bottom = fig.subplots(2, 1, sharex=True)
    t = comp.bound.time_s
    bounds = [(comp.bound, "-")]
    if comp.model_bound.sigma_w_mps2 != comp.bound.sigma_w_mps2:
        bounds.append((comp.model_bound, "--"))
    rmse = {
        name: (m.stats.rmse_position_m, m.stats.rmse_velocity_mps)
        for name, m in comp.methods.items()
    }
    for ax, index, unit, quantity in ((top, 0, "m", "position"), (bottom, 1, "m/s", "velocity")):
        _shade_maneuvers(ax, comp, label=ax is top)
        for name, values in rmse.items():
            ax.semilogy(
                t, values[index], color=_COLORS.get(name), linewidth=1.0, label=f"{name} RMSE"
            )
        for bound, style in bounds:
            limit = bound.position_m if index == 0 else bound.velocity_mps
            ax.semilogy(
                t,
                limit,
                color="black",
                linestyle=style,
                linewidth=1.0,
                label=f"PCRB, plant noise {bound.sigma_w_mps2:g} m/s²",
            )
        ax.set_ylabel(f"{quantity} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    top.set_title(f"{comp.cfg.name}: RMSE over {comp.runs} runs against the information limit")
    bottom.set_xlabel("time (s)")


def _consistency(fig: Any, comp: Comparison) -> None:
    top, bottom = fig.subplots(2, 1, sharex=True)
    t = comp.bound.time_s
    for ax, label in ((top, "NEES"), (bottom, "NIS")):
        _shade_maneuvers(ax, comp, label=ax is top)
        band = None
        for name, m in comp.methods.items():
            avg = m.consistency.nees if label == "NEES" else m.consistency.nis
            band = avg
            ax.semilogy(
                t,
                avg.values,
                color=_COLORS.get(name),
                linewidth=1.0,
                label=f"{name}: {avg.inside['all']:.0%} of steps inside"
                if avg.inside["all"] is not None
                else name,
            )
        if band is not None:
            ax.axhspan(*band.band, color="tab:green", alpha=0.25, linewidth=0, label="95% band")
            ax.set_ylabel(f"average {label} ({band.dof} dof)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    top.set_title(f"{comp.cfg.name}: consistency over {comp.runs} runs")
    bottom.set_xlabel("time (s)")


def _with_modes(comp: Comparison) -> list[tuple[str, Any]]:
    """The methods whose estimates carry mode probabilities, in the order run."""
    return [(n, m) for n, m in comp.methods.items() if m.mode_means is not None]


def _modes(fig: Any, comp: Comparison) -> None:
    methods = _with_modes(comp)
    axes = np.atleast_1d(fig.subplots(len(methods), 1, sharex=True, squeeze=False)[:, 0])
    t = comp.bound.time_s
    for ax, (method, m) in zip(axes, methods, strict=True):
        _shade_maneuvers(ax, comp, label=ax is axes[0])
        mu = m.whole().estimates.mode_probabilities
        for i, name in enumerate(m.mode_names):
            ax.plot(t, np.mean(mu[..., i], axis=0), linewidth=1.2, label=f"P({name}), mean")
        turning = np.mean(mu[..., 0] < 0.5, axis=0)
        ax.fill_between(
            t,
            0.0,
            turning,
            step="mid",
            color="tab:red",
            alpha=0.2,
            linewidth=0,
            label="share of runs: P(cv) < 0.5",
        )
        ax.set_ylim(0.0, 1.0)
        ax.set_ylabel(f"{method}: probability")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[0].set_title(f"{comp.cfg.name}: mode probabilities over {comp.runs} runs")
    axes[-1].set_xlabel("time (s)")


_DRAW = {"rmse_bound": _rmse_bound, "consistency": _consistency, "modes": _modes}


def write_comparison_figures(comp: Comparison, outdir: Path) -> list[Path]:
    """Write the figures of one scenario into ``outdir/<scenario>/``; returns the paths."""
    folder = Path(outdir) / comp.cfg.name
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name in COMPARISON_FIGURES:
        if name == "modes" and not _with_modes(comp):
            continue
        fig = new_figure(figsize=(9.0, 6.0))
        _DRAW[name](fig, comp)
        path = folder / f"{name}.png"
        save_figure(fig, path)
        written.append(path)
    for method, m in comp.methods.items():
        written += write_figures(m.whole(), folder / method)
    return written


def write_sweep_figure(
    key: str, labels: list[str], comparisons: list[Comparison], outdir: Path
) -> Path:
    """One figure of a sweep over ``key`` (one comparison per value, labelled ``labels``).

    Colour is the value, line style the method (paper dashed); each value is drawn on its own
    time grid and with its own bound, drawn once if every value has the same one.
    """
    first = comparisons[0]
    fig = new_figure(figsize=(9.0, 7.0))
    top, bottom = fig.subplots(2, 1, sharex=True)
    cmap = _colormap()
    for ax in (top, bottom):
        _shade_maneuvers(ax, first, label=ax is top)
    for name in first.methods:
        runs = [c.methods[name] for c in comparisons]
        same = all(_same_result(r, runs[0]) for r in runs)
        style = "--" if name == "paper" else "-"
        drawn = [(runs[0], f"{name}, every value", "black")] if same else [
            (r, f"{name}, {label}", cmap(0.8 * i / max(len(runs) - 1, 1)))  # no pale yellow
            for i, (r, label) in enumerate(zip(runs, labels, strict=True))
        ]  # fmt: skip
        for run, text, color in drawn:
            t = run.stats.times_s
            kw = {"color": color, "linestyle": style, "linewidth": 1.0}
            top.semilogy(t, run.stats.rmse_velocity_mps, label=text, **kw)
            bottom.semilogy(t, run.consistency.nees.values, **kw)
    one_bound = all(_same_bound(c.bound, first.bound) for c in comparisons)
    for i, (comp, label) in enumerate(zip(comparisons, labels, strict=True)):
        if one_bound and i > 0:
            break
        text = f"PCRB, plant noise {comp.bound.sigma_w_mps2:g} m/s²"
        text += "" if one_bound else f", {label}"
        color = "black" if one_bound else cmap(0.8 * i / max(len(comparisons) - 1, 1))
        top.semilogy(comp.bound.time_s, comp.bound.velocity_mps, color=color, linestyle=":",
                     linewidth=1.5, label=text)  # fmt: skip
    band = next(iter(first.methods.values())).consistency.nees
    bottom.axhspan(*band.band, color="tab:green", alpha=0.25, linewidth=0, label="95% band")
    top.set_ylabel("velocity RMSE (m/s)")
    bottom.set_ylabel(f"average NEES ({band.dof} dof)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    top.set_title(f"{first.cfg.name}: {key} over {first.runs} runs (paper dashed)")
    folder = Path(outdir) / first.cfg.name
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"sweep_{key}.png"
    save_figure(fig, path)
    return path


def _same_result(a: Any, b: Any) -> bool:
    """The same curves: the RMSE and the NEES of every step alike."""
    pairs = (
        (a.stats.rmse_velocity_mps, b.stats.rmse_velocity_mps),
        (a.stats.rmse_position_m, b.stats.rmse_position_m),
        (a.consistency.nees.values, b.consistency.nees.values),
    )
    return all(u.shape == v.shape and np.array_equal(u, v, equal_nan=True) for u, v in pairs)


def _same_bound(a: Any, b: Any) -> bool:
    return bool(
        a.velocity_mps.shape == b.velocity_mps.shape
        and np.array_equal(a.velocity_mps, b.velocity_mps, equal_nan=True)
    )


def _colormap() -> Any:
    from matplotlib import colormaps

    return colormaps["plasma"].resampled(256)
