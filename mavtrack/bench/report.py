"""The bench report as a table (Markdown, so the README can carry it as printed)."""

from __future__ import annotations

from typing import Any


def _num(value: float | None, digits: int = 3) -> str:
    if value is None:
        return "-"
    if value != value:  # NaN
        return "nan"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    return f"{value:.{digits}g}"


def format_table(report: dict[str, Any]) -> str:
    """One line per measured figure and peer, then the targets."""
    figs = report.get("figures", {})
    lines = [
        "| figure | mavtrack | peer | peer's | ratio (mavtrack / peer) |",
        "|---|---|---|---|---|",
    ]

    def row(fig: str, ours: str, peer: str, theirs: str, ratio: float | None) -> None:
        lines.append(f"| {fig} | {ours} | {peer} | {theirs} | {_num(ratio)} |")

    if "filter_step" in figs:
        f = figs["filter_step"]
        m = f["median"]
        ours = f"{_num(m['mavtrack'])} us (core {_num(m['mavtrack_core'])} us)"
        for peer, label in (("filterpy", "FilterPy EKF"), ("stonesoup", "Stone Soup EKF")):
            row("filter step", ours, label, f"{_num(m[peer])} us", f["ratio"][peer])
    if "imm_step" in figs:
        f = figs["imm_step"]
        m = f["median"]
        row("IMM step, 3 modes", f"{_num(m['mavtrack'])} us", "FilterPy IMMEstimator",
            f"{_num(m['filterpy'])} us", f["ratio"]["filterpy"])  # fmt: skip
        if "mavtrack_vsimm" in m:
            row("VSIMM step (one track), 3 modes", f"{_num(m['mavtrack_vsimm'])} us",
                "FilterPy IMMEstimator (another estimator)", f"{_num(m['filterpy'])} us",
                f["ratio_vsimm"]["filterpy"])  # fmt: skip
    if "monte_carlo" in figs:
        f = figs["monte_carlo"]
        m, runs = f["median"], f["peer_runs"]
        title = f"Monte Carlo {f['runs']} x {f['steps']}"
        for peer, label in (("filterpy", "FilterPy loop"), ("stonesoup", "Stone Soup loop")):
            scaled = "" if runs[peer] == f["runs"] else f" (from {runs[peer]} runs)"
            row(title, f"{_num(m['mavtrack'])} s", label, f"{_num(m[peer])} s{scaled}",
                f["ratio"][peer])  # fmt: skip
        for name, e in f.get("estimators", {}).items():
            if name == "paper":  # the rows above
                continue
            em = e["median"]
            scaled = "" if e["peer_runs"] == f["runs"] else f" (from {e['peer_runs']} runs)"
            row(f"{title}, {name}", f"{_num(em['mavtrack'])} s", e["peer"],
                f"{_num(em['filterpy'])} s{scaled}", e["ratio"]["filterpy"])  # fmt: skip
    if "service" in figs:
        f = figs["service"]
        m = f["median"]
        row("service capacity", f"{_num(m['serve'])} /s", "bare pymavlink loop",
            f"{_num(m['bare_pymavlink'])} /s", f["ratio"]["bare_pymavlink"])  # fmt: skip
        zl = f["sustained"]["zero_loss_mps"]
        row("service sustained, zero loss", f"{_num(zl)} /s", "-", "-", None)
        lat = f["latency_ms"]
        row(f"latency at {lat['rate_mps']:g}/s",
            f"p50 {_num(lat['p50'])} ms, p99 {_num(lat['p99'])} ms", "-", "-", None)  # fmt: skip
    if "replay" in figs:
        f = figs["replay"]
        m, rec = f["median"], f["recording"]
        title = f"replay ({rec['measurements']:,} measurements)"
        row(title, f"{_num(m['replay'])} /s", "bare pymavlink parse",
            f"{_num(m['bare_pymavlink'])} /s", f["ratio"]["bare_pymavlink"])  # fmt: skip
    if "replay_foreign" in figs:
        f = figs["replay_foreign"]
        m, log = f["median"], f["tlog"]
        title = f"replay, foreign tlog ({log['source']}, {log['records']:,} records)"
        row(title, f"{_num(m['replay'])} /s", "bare pymavlink parse",
            f"{_num(m['bare_pymavlink'])} /s", f["ratio"]["bare_pymavlink"])  # fmt: skip
    if "junk" in figs:
        for kind, k in figs["junk"]["by_kind"].items():
            row(f"junk refused ({kind})", f"{_num(k['median']['mavtrack'])} /s",
                "pymavlink parse_buffer", f"{_num(k['median']['pymavlink'])} /s",
                k["ratio"]["pymavlink"])  # fmt: skip
    if "memory" in figs:
        f = figs["memory"]
        n, m = f["measurements"], f["median"]
        row("serve peak RSS", f"{_num(m['long'])} MB after {n['long']:,}", "same, short run",
            f"{_num(m['short'])} MB after {n['short']:,}", m["long"] / m["short"])  # fmt: skip
    if "scale" in figs:
        f = figs["scale"]
        curves = [
            ("in-process", f["tracks"], f["median_us"], "track"),
            (f"in-process, {f['vehicles_tracks']:,} tracks", f["vehicles"],
             f["vehicles_median_us"], "vehicle"),
        ]  # fmt: skip
        if f.get("loopback"):
            lb = f["loopback"]
            curves.append(("serve on loopback", lb["tracks"], lb["median_us"], "track"))
        for how, xs, ys, noun in curves:
            fewest = f"{xs[0]:,} {noun}" + ("s" if xs[0] != 1 else "")
            row(f"scale ({how}), {xs[-1]:,} {noun}s", f"{_num(ys[-1])} us/measurement",
                f"same, {fewest}", f"{_num(ys[0])} us", ys[-1] / ys[0])  # fmt: skip
    if "footprint" in figs:
        f = figs["footprint"]
        for label, part in (("", f), (", no bytecode", f["cold"])):
            m, r = part["median"], part["ratio"]
            row(f"serve idle peak RSS{label}", f"{_num(m['serve_idle_peak_mb'])} MB",
                "bare pymavlink process", f"{_num(m['bare_pymavlink_idle_peak_mb'])} MB",
                r["bare_pymavlink_idle_peak"])  # fmt: skip
            row(f"serve start to first HEARTBEAT{label}", f"{_num(m['serve_start_s'])} s",
                "bare pymavlink process", f"{_num(m['bare_pymavlink_start_s'])} s",
                r["bare_pymavlink_start"])  # fmt: skip
            row(f"mavtrack --help{label}", f"{_num(m['help_s'])} s", "python -c pass",
                f"{_num(m['python_s'])} s", r["python_help"])  # fmt: skip
    if "monte_carlo_memory" in figs:
        f = figs["monte_carlo_memory"]
        m, sec, first = f["median"], f["seconds"], f"runs={f['runs'][0]}"
        for key in list(m)[1:]:
            row(f"scenario peak RSS, {int(key.split('=')[1]):,} runs",
                f"{_num(m[key])} MB in {_num(sec[key])} s",
                f"same, {int(first.split('=')[1]):,} runs",
                f"{_num(m[first])} MB in {_num(sec[first])} s", m[key] / m[first])  # fmt: skip
    lines += ["", "| target | measured | wanted | met |", "|---|---|---|---|"]
    for t in report.get("targets", []):
        met = "yes" if t["met"] else "**no**"
        lines.append(f"| {t['figure']}: {t['what']} | {_num(t['value'])} | {t['target']} | {met} |")
    return "\n".join(lines)
