"""The issue's targets, evaluated on a report's figures: the measured value, the wanted
value as text, and whether it is met. Nothing here measures; nothing here asserts."""

from __future__ import annotations

from typing import Any

from .mc_memory import FLAT_RATIO as MC_FLAT_RATIO
from .mc_memory import LARGEST_MB
from .scale import FLAT_RATIO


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
