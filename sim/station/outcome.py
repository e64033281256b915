"""What the station says at the end of a run: its counters, the score against the truth, the
other targets in brief, the JSON file and the figures."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mavtrack.evaluation.report import format_table, to_json

from ..truth_csv import read_truth_csv
from .estimate import StationEstimate
from .map_file import write_map_with_truth
from .scoring import TargetScore, score_targets
from .session import log


def final_outcome(
    counters: dict[str, Any],
    estimates: Sequence[StationEstimate],
    *,
    truth_path: str | Path | None,
    target_id: int | None,
    json_path: str | Path | None,
    plots_dir: str | Path | None,
    map_path: str | Path | None = None,
) -> dict[str, Any]:
    """``{"counters": ...}``, scored against ``truth_path`` when given (see run_station);
    the map (with the truth when it can be read) at ``map_path``."""
    result: dict[str, Any] = {"counters": counters}
    if map_path is not None:
        write_map_with_truth(map_path, estimates, truth_path)
    if truth_path is None:
        if json_path is not None:
            write_json(Path(json_path), {"station": counters})
        return result
    try:
        # read at the end: the simulated UAV may write it after the station has started
        if not Path(truth_path).exists():
            raise ValueError(
                f"--truth {truth_path}: no such file (not written during the run either; "
                "'mavtrack sim --truth' writes it)"
            )
        truth = read_truth_csv(truth_path)
        main, *others = score_targets(estimates, truth, target_id)
        scenario = main.result
        if scenario is None:  # not so: the first always has one (a named target's error raises)
            raise ValueError(f"target {main.target_id}: {main.error}")
    except (OSError, ValueError) as exc:
        (message,) = leaf_messages(exc)
        result["score_error"] = message
        if json_path is not None:
            write_json(Path(json_path), {"station": counters, "score_error": message})
        return result
    report = to_json(scenario)
    scored = {
        "target_id": main.target_id,
        "truth_steps": int(truth.times_s.shape[0]),
        "estimates_scored": main.on_truth_times,
        "estimates_off_truth_times": main.estimates - main.on_truth_times,
    }
    other_targets = [_brief(s) for s in others]
    result["report"] = report
    result["scored"] = scored
    result["other_targets"] = other_targets
    print(format_table(report), flush=True)
    for s, brief in zip(others, other_targets, strict=True):
        print(_brief_line(s, brief), flush=True)
    if json_path is not None:
        station_json = {**counters, "scored": scored, "other_targets": other_targets}
        write_json(Path(json_path), {**report, "station": station_json})
    if plots_dir is not None:
        from mavtrack.evaluation.plots import missing_matplotlib, write_figures

        missing = missing_matplotlib()  # an optional extra: the run is scored all the same
        if missing is None:
            write_figures(scenario, Path(plots_dir))
        else:
            log(f"--plots skipped: {missing}")
    return result


def write_json(path: Path, content: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(content, indent=1) + "\n", encoding="utf-8")


def leaf_messages(exc: BaseException) -> list[str]:
    """The messages of an exception, or of every one in a group (an OSError with its type)."""
    if isinstance(exc, BaseExceptionGroup):
        return [m for e in exc.exceptions for m in leaf_messages(e)]
    return [f"{type(exc).__name__}: {exc}" if isinstance(exc, OSError) else str(exc)]


def _brief(s: TargetScore) -> dict[str, Any]:
    """A target other than the main one, in a few numbers (or why it has none)."""
    brief: dict[str, Any] = {
        "target_id": s.target_id,
        "estimates_scored": s.on_truth_times,
        "estimates_off_truth_times": s.estimates - s.on_truth_times,
    }
    if s.result is None:
        return {**brief, "error": s.error}
    convergence = to_json(s.result)["convergence"]
    totals = {f"{seg}_total_s": convergence[seg]["total"]["median_s"] for seg in convergence}
    return {**brief, **totals}


def _brief_line(s: TargetScore, brief: dict[str, Any]) -> str:
    head = f"target {s.target_id}: {s.on_truth_times} estimates on truth times"
    if s.result is None:
        return f"{head}, not scored: {s.error}"
    totals = [f"{k.removesuffix('_total_s')} {v}" for k, v in brief.items() if "_total" in k]
    return f"{head}, total convergence (s): {', '.join(totals)}"
