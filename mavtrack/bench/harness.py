"""``mavtrack bench``: every figure, measured in one run, as medians and ratios to the peers.

The sizes of a full run and of ``--quick`` are below; both write the same JSON shape (see
:func:`run_bench`). Nothing here asserts a time: the targets are evaluated and reported.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from mavtrack.filter import Vsimm

from .filterstep import StepFigure, load_config, run_filter_step, scenario_inputs
from .footprint import FootprintSizes, footprint_json, run_footprint
from .immstep import ImmStepFigure, run_imm_step
from .junk import junk_json, run_junk_figure
from .loopback import percentile
from .mc_memory import FLAT_RATIO as MC_FLAT_RATIO
from .mc_memory import LARGEST_MB, mc_memory_json, run_mc_memory
from .montecarlo import (
    EstimatorMonteCarlo,
    MonteCarloFigure,
    run_monte_carlo,
    run_monte_carlo_estimators,
)
from .replay import (
    ReplayFigure,
    foreign_json,
    foreign_log,
    run_foreign_figure,
    run_replay_figure,
    write_recording,
)
from .scale import FLAT_RATIO, QUICK_SCALE, ScaleSizes, run_scale
from .service import ServiceFigure, ServiceSizes, run_service_figure

SCHEMA = "mavtrack-bench/1"
FIGURES = (
    *("filter_step", "imm_step", "monte_carlo", "service", "replay", "memory", "scale"),
    *("replay_foreign", "junk"),
    "footprint",
    "monte_carlo_memory",
)


@dataclass(frozen=True)
class BenchSizes:
    step_repeats: int = 7
    stonesoup_steps: int | None = None  # all
    mc_runs: int = 1000
    mc_repeats: int = 5
    mc_filterpy_runs: int | None = None  # all
    mc_stonesoup_runs: int = 10
    mc_peer_repeats: int = 3
    mc_imm_peer_runs: int = 10  # FilterPy's IMMEstimator loop, scaled to mc_runs
    service: ServiceSizes = field(default_factory=ServiceSizes)
    replay_duration_s: float = 3600.0
    replay_rate_hz: float = 10.0
    replay_repeats: int = 3  # the foreign tlog's too
    junk_datagrams: int = 2000  # of each kind, decoded 10 times per timed call
    junk_repeats: int = 5
    scale: ScaleSizes = field(default_factory=ScaleSizes)
    footprint: FootprintSizes = field(default_factory=FootprintSizes)
    mc_memory_runs: tuple[int, ...] = (1_000, 10_000, 100_000)  # mavtrack scenario --runs R


FULL = BenchSizes()
QUICK = BenchSizes(
    step_repeats=3,
    stonesoup_steps=150,
    mc_runs=100,
    mc_repeats=3,
    mc_filterpy_runs=100,
    mc_stonesoup_runs=2,
    mc_peer_repeats=2,
    mc_imm_peer_runs=3,
    service=ServiceSizes(
        targets=50,
        rounds=40,
        repeats=3,
        sustained_s=3.0,
        latency_measurements=500,
        memory_short=2_000,
        memory_long=20_000,
    ),
    replay_duration_s=600.0,
    replay_repeats=2,
    junk_datagrams=1000,
    junk_repeats=3,
    scale=QUICK_SCALE,
    footprint=FootprintSizes(repeats=3, idle_heartbeats=2),
    mc_memory_runs=(200, 2_000),
)


def run_bench(
    quick: bool = False,
    sizes: BenchSizes | None = None,
    figures: tuple[str, ...] = FIGURES,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Measure ``figures`` and return the report (JSON-ready).

    ``{"schema", "quick", "machine": {...}, "figures": {name: {"unit", "median": {who: value},
    "ratio": {peer: mavtrack / peer}, ...}}, "targets": [{"figure", "what", "value", "target",
    "met"}], "elapsed_s"}``: for times, a ratio below 1 is mavtrack faster; for rates, above 1.
    """
    sizes = sizes if sizes is not None else (QUICK if quick else FULL)
    say = progress if progress is not None else (lambda _: None)
    start = time.perf_counter()
    cfg = load_config()
    out: dict[str, Any] = {"schema": SCHEMA, "quick": quick, "machine": machine()}
    figs: dict[str, Any] = {}
    if "filter_step" in figures:
        say("filter step: mavtrack, FilterPy, Stone Soup on scenario 2's measurements")
        assert cfg.target.maneuver is not None
        step_fig = run_filter_step(
            scenario_inputs(cfg), sizes.step_repeats, cfg.target.maneuver.start_s,
            sizes.stonesoup_steps,
        )  # fmt: skip
        figs["filter_step"] = filter_step_json(step_fig)
    if "imm_step" in figures:
        say("IMM step: mavtrack and FilterPy's IMMEstimator on scenario 2's measurements")
        vsimm = Vsimm(cfg.filter.imm_params())  # the scenario's own, as method = "vsimm"
        imm_fig = run_imm_step(scenario_inputs(cfg), sizes.step_repeats, vsimm)
        figs["imm_step"] = imm_step_json(imm_fig)
    if "monte_carlo" in figures:
        say(f"Monte Carlo: {sizes.mc_runs} runs of scenario 2, batched and in peer loops")
        mc = run_monte_carlo(
            cfg,
            sizes.mc_runs,
            sizes.mc_repeats,
            sizes.mc_filterpy_runs,
            sizes.mc_stonesoup_runs,
            peer_repeats=sizes.mc_peer_repeats,
        )
        say(f"Monte Carlo: the IMM and the VSIMM, {sizes.mc_runs} runs, and FilterPy's IMM loop")
        more = run_monte_carlo_estimators(
            cfg, sizes.mc_runs, sizes.mc_repeats, sizes.mc_imm_peer_runs,
            peer_repeats=sizes.mc_peer_repeats,
        )  # fmt: skip
        figs["monte_carlo"] = monte_carlo_json(mc, more)
    if "service" in figures or "memory" in figures:
        say("service: serve and a bare pymavlink loop on loopback, latency, memory")
        svc = run_service_figure(sizes.service)
        if "service" in figures:
            figs["service"] = service_json(svc)
        if "memory" in figures:
            figs["memory"] = memory_json(svc)
    if "replay" in figures:
        say(f"replay: {sizes.replay_duration_s:.0f} s at {sizes.replay_rate_hz:g} Hz")
        with tempfile.TemporaryDirectory(prefix="mavtrack-bench-") as tmp:
            rec = write_recording(
                cfg, Path(tmp) / "long.tlog", sizes.replay_duration_s, sizes.replay_rate_hz
            )
            figs["replay"] = replay_json(run_replay_figure(rec, sizes.replay_repeats))
    if "replay_foreign" in figures:
        with tempfile.TemporaryDirectory(prefix="mavtrack-bench-") as tmp:
            log = foreign_log(Path(tmp))
            say(f"replay of a foreign tlog ({log.source}, {log.records:,} records)")
            figs["replay_foreign"] = foreign_json(run_foreign_figure(log, sizes.replay_repeats))
    if "junk" in figures:
        say(f"junk: {sizes.junk_datagrams} datagrams of each kind, codec and pymavlink's parser")
        figs["junk"] = junk_json(run_junk_figure(sizes.junk_datagrams, sizes.junk_repeats))
    if "scale" in figures:
        sc = sizes.scale
        say(f"scale: cost per measurement at {sc.tracks} tracks and {sc.vehicles} vehicles")
        figs["scale"] = run_scale(sizes.scale)
    if "footprint" in figures:
        say("footprint: serve's start and idle memory beside a bare pymavlink process, --help")
        figs["footprint"] = footprint_json(run_footprint(sizes.footprint))
    if "monte_carlo_memory" in figures:
        runs = ", ".join(f"{r:,}" for r in sizes.mc_memory_runs)
        say(f"Monte Carlo memory: peak RSS of mavtrack scenario scenario2 --runs {runs}")
        figs["monte_carlo_memory"] = mc_memory_json(run_mc_memory(sizes.mc_memory_runs))
    out["figures"] = figs
    out["targets"] = targets(figs)
    out["elapsed_s"] = time.perf_counter() - start
    return out


def _version(name: str) -> str | None:
    """The installed distribution's version, None if it is not installed."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def missing_peers() -> list[str]:
    """The peers' distributions that are not installed (the ``bench`` extra)."""
    return [name for name in ("filterpy", "stonesoup") if _version(name) is None]


def machine() -> dict[str, Any]:
    return {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        **{name: _version(name) for name in ("numpy", "pymavlink", "filterpy", "stonesoup")},
    }


def filter_step_json(f: StepFigure) -> dict[str, Any]:
    median = {name: f.per_step_us(name) for name in f.timings}
    return {
        "unit": "us per predict+update",
        "steps": f.steps,
        "steps_timed": dict(f.steps_of),
        "repeats": {name: t.repeats for name, t in f.timings.items()},
        "median": median,
        "ratio": {p: median["mavtrack"] / median[p] for p in ("filterpy", "stonesoup")},
        "ratio_core": {p: median["mavtrack_core"] / median[p] for p in ("filterpy", "stonesoup")},
        "agreement": {name: a.as_dict() for name, a in f.agreements.items()},
    }


def imm_step_json(f: ImmStepFigure) -> dict[str, Any]:
    median = {name: f.per_step_us(name) for name in f.timings}
    return {
        "unit": "us per IMM cycle (3 modes)",
        "steps": f.steps,
        "repeats": {name: t.repeats for name, t in f.timings.items()},
        "median": median,
        "ratio": {"filterpy": median["mavtrack"] / median["filterpy"]},
        "agreement": {**f.agreement.as_dict(), "max_abs_mode_probability": f.max_abs_mu},
        **(
            {}
            if "mavtrack_vsimm" not in median
            else {
                "ratio_vsimm": {"filterpy": median["mavtrack_vsimm"] / median["filterpy"]},
                "vsimm_structure_changes": f.vsimm_switches,
            }
        ),
    }


def monte_carlo_json(
    f: MonteCarloFigure, more: list[EstimatorMonteCarlo] | None = None
) -> dict[str, Any]:
    """The paper's filter's figure, with ``estimators``: every estimator's batch beside its
    FilterPy loop (``paper`` the same numbers as the figure's own)."""
    median = {name: f.scaled_s(name) for name in ("mavtrack", "filterpy", "stonesoup")}
    estimators: dict[str, Any] = {
        "paper": {
            "peer": "FilterPy EKF loop",
            "median": {"mavtrack": median["mavtrack"], "filterpy": median["filterpy"]},
            "ratio": {"filterpy": median["mavtrack"] / median["filterpy"]},
            "peer_runs": f.filterpy_runs,
        }
    }
    for e in more or []:
        m = {"mavtrack": e.mavtrack.median_s, "filterpy": e.scaled_peer_s()}
        estimators[e.name] = {
            "peer": e.peer,
            "median": m,
            "ratio": {"filterpy": m["mavtrack"] / m["filterpy"]},
            "peer_runs": e.peer_runs,
            "repeats": {"mavtrack": e.mavtrack.repeats, "filterpy": e.peer_timing.repeats},
            "agreement": None if e.agreement is None else e.agreement.as_dict(),
        }
    return {
        "unit": f"s for {f.runs} runs of {f.steps} measurements",
        "runs": f.runs,
        "steps": f.steps,
        "peer_runs": {"filterpy": f.filterpy_runs, "stonesoup": f.stonesoup_runs},
        "repeats": {
            "mavtrack": f.mavtrack.repeats,
            "filterpy": f.filterpy.repeats,
            "stonesoup": f.stonesoup.repeats,
        },
        "median": median,
        "ratio": {p: median["mavtrack"] / median[p] for p in ("filterpy", "stonesoup")},
        "agreement": {name: a.as_dict() for name, a in f.agreements.items()},
        "estimators": estimators,
    }


def service_json(f: ServiceFigure) -> dict[str, Any]:
    serve, bare = statistics.median(f.serve_capacity_mps), statistics.median(f.bare_capacity_mps)
    lat_ms = [s * 1e3 for s in f.latency_s]
    return {
        "unit": "measurements/s",
        "repeats": {"serve": len(f.serve_capacity_mps), "bare_pymavlink": len(f.bare_capacity_mps)},
        "median": {"serve": serve, "bare_pymavlink": bare},
        "ratio": {"bare_pymavlink": serve / bare},
        "capacity_lost": f.capacity_lost,
        "sustained": {"zero_loss_mps": f.sustained_zero_loss_mps(), "tries": f.sustained},
        "latency_ms": {
            "rate_mps": f.latency_rate_mps,
            "count": len(lat_ms),
            "lost": f.latency_lost,
            "p50": percentile(lat_ms, 50),
            "p99": percentile(lat_ms, 99),
            "max": max(lat_ms) if lat_ms else float("nan"),
        },
    }


def memory_json(f: ServiceFigure) -> dict[str, Any]:
    short, long = f.memory_kb["short"] / 1024, f.memory_kb["long"] / 1024
    return {
        "unit": "MB peak RSS (VmHWM) of serve",
        "measurements": dict(f.memory_measurements),
        "median": {"short": short, "long": long},
        "growth_mb": long - short,
    }


def replay_json(f: ReplayFigure) -> dict[str, Any]:
    rep, bare = f.rate_mps("replay"), f.rate_mps("bare")
    r = f.recording
    return {
        "unit": "measurements/s",
        "recording": {
            "duration_s": r.duration_s,
            "records": r.records,
            "measurements": r.measurements,
        },
        "repeats": {"replay": f.replay.repeats, "bare_pymavlink": f.bare.repeats},
        "median": {"replay": rep, "bare_pymavlink": bare},
        "ratio": {"bare_pymavlink": rep / bare},
        "estimates": f.estimates,
    }


def targets(figs: dict[str, Any]) -> list[dict[str, Any]]:
    """The issue's targets, each with the measured value and whether it is met."""
    rows: list[dict[str, Any]] = []

    def add(figure: str, what: str, value: float | None, target: str, met: bool) -> None:
        rows.append({"figure": figure, "what": what, "value": value, "target": target, "met": met})

    if "filter_step" in figs:
        r = figs["filter_step"]["ratio"]
        add("filter_step", "time ratio to FilterPy", r["filterpy"], "<= 0.5", r["filterpy"] <= 0.5)
        speedup = 1.0 / r["stonesoup"]
        add("filter_step", "times faster than Stone Soup", speedup, ">= 20", speedup >= 20)
    if "imm_step" in figs:
        r = figs["imm_step"]["ratio"]["filterpy"]
        add("imm_step", "time ratio to FilterPy's IMMEstimator", r, "<= 0.3", r <= 0.3)
    if "monte_carlo" in figs:
        mc = figs["monte_carlo"]
        speedup = 1.0 / mc["ratio"]["filterpy"]
        add("monte_carlo", "times faster than the FilterPy loop", speedup, ">= 20", speedup >= 20)
        for name, e in mc.get("estimators", {}).items():
            if name != "paper":  # the paper's is the row above
                up = 1.0 / e["ratio"]["filterpy"]
                add("monte_carlo", f"{name}: times faster than the {e['peer']}", up, ">= 20",
                    up >= 20)  # fmt: skip
        if mc["runs"] == 1000:
            s = mc["median"]["mavtrack"]
            add("monte_carlo", "s for 1000 x 600 steps", s, "about 1 (<= 1.25)", s <= 1.25)
    if "service" in figs:
        sv = figs["service"]
        zl = sv["sustained"]["zero_loss_mps"]
        add("service", "sustained measurements/s, zero loss", zl, ">= 10000", (zl or 0) >= 1e4)
        ratio = sv["ratio"]["bare_pymavlink"]
        add("service", "share of the bare pymavlink ceiling", ratio, ">= 0.5", ratio >= 0.5)
        p99 = sv["latency_ms"]["p99"]
        add("service", "p99 latency ms at 100/s", p99, "< 2", p99 < 2.0)
    if "replay" in figs:
        ratio = figs["replay"]["ratio"]["bare_pymavlink"]
        add("replay", "share of the bare pymavlink parse", ratio, ">= 1/3", ratio >= 1 / 3)
    if "replay_foreign" in figs:
        ratio = figs["replay_foreign"]["ratio"]["bare_pymavlink"]
        add("replay_foreign", "times the bare pymavlink parse's rate", ratio, "> 1", ratio > 1)
    if "junk" in figs:
        low = figs["junk"]["lowest_ratio"]
        add("junk", "refusal rate over pymavlink's, lowest kind", low, ">= 1", low >= 1)
    if "memory" in figs:
        g = figs["memory"]["growth_mb"]
        add("memory", "peak RSS growth MB, long run over short", g, "<= 5", g <= 5.0)
    if "scale" in figs:
        sc = figs["scale"]
        for key, what in (("tracks=", "tracks over 1"), ("vehicles=", "vehicles over 1")):
            name, r = next((k, v) for k, v in sc["ratio"].items() if k.startswith(key))
            what = f"us per measurement, {name.split('=')[1]} {what}"
            add("scale", what, r, f"<= {FLAT_RATIO}", r <= FLAT_RATIO and sc["fused_all"])
    if "footprint" in figs:
        fp = figs["footprint"]["median"]
        peak, start_s = fp["serve_idle_peak_mb"], fp["serve_start_s"]
        add("footprint", "serve idle peak RSS MB (bytecode cached)", peak, "<= 80", peak <= 80)
        add("footprint", "serve start to first HEARTBEAT s", start_s, "< 0.5", start_s < 0.5)
    if "monte_carlo_memory" in figs:
        mm = figs["monte_carlo_memory"]
        (smallest, r), big = next(iter(mm["ratio"].items())), mm["largest"]
        what = f"peak RSS at {big['runs']:,} runs over {smallest.split('=')[1]}"
        ok = all(code == 0 for code in mm["exit_codes"].values())
        add("monte_carlo_memory", what, r, f"<= {MC_FLAT_RATIO}", r <= MC_FLAT_RATIO and ok)
        if big["runs"] >= 100_000:
            mb = big["peak_mb"]
            add("monte_carlo_memory", f"peak RSS MB at {big['runs']:,} runs", mb,
                f"< {LARGEST_MB:g}", mb < LARGEST_MB and ok)  # fmt: skip
    return rows
