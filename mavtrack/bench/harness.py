"""``mavtrack bench``: every figure, measured in one run, as medians and ratios to the peers.

The sizes of a full run and of ``--quick`` are below; both write the same JSON shape (see
:func:`run_bench`). Nothing here asserts a time: the targets are evaluated and reported.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from mavtrack.filter import Vsimm

from .figure_json import (
    filter_step_json,
    imm_step_json,
    memory_json,
    monte_carlo_json,
    replay_json,
    service_json,
)
from .filterstep import load_config, run_filter_step, scenario_inputs
from .footprint import FootprintSizes, footprint_json, run_footprint
from .immstep import run_imm_step
from .junk import junk_json, run_junk_figure
from .mc_memory import mc_memory_json, run_mc_memory
from .montecarlo import run_monte_carlo, run_monte_carlo_estimators
from .replay import (
    foreign_json,
    foreign_log,
    run_foreign_figure,
    run_replay_figure,
    write_recording,
)
from .scale import QUICK_SCALE, ScaleSizes, run_scale
from .service import ServiceSizes, run_service_figure
from .targets import targets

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
