"""The station's files for a replayed recording: ``mavtrack replay --csv --map --truth --plots``.

The replay's estimates become the station's (:class:`StationEstimate`, received at the
recording's time of the record each answered, from the tracker's ids), then go through the
station's own writers: the CSV (:mod:`.csv_out`, the same columns), the map (:mod:`.map_file`)
and, with a truth file, the same scoring and figures as ``mavtrack station --truth``.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mavtrack.evaluation.report import format_table, to_json
from mavtrack.replay import ReplayResult

from ..truth_csv import read_truth_csv
from .csv_out import EstimateCsvWriter
from .estimate import StationEstimate
from .map_file import write_map
from .outcome import _brief
from .scoring import score_targets


def replay_estimates(result: ReplayResult, tracker: tuple[int, int]) -> list[StationEstimate]:
    """The replay's estimates as the station would have kept them from ``tracker``."""
    return [
        StationEstimate.from_fields(fields, *tracker, usec)
        for fields, usec in zip(result.estimates, result.estimate_record_usec, strict=True)
    ]


def add_replay_files(
    summary: dict[str, Any],
    estimates: Sequence[StationEstimate],
    *,
    csv_path: str | Path | None = None,
    map_path: str | Path | None = None,
    truth_path: str | Path | None = None,
    plots_dir: str | Path | None = None,
) -> None:
    """Write what is asked, and say so in the replay's ``summary``: with a truth file,
    ``"scored"``, ``"report"`` (the ``mavtrack scenario`` JSON) and ``"other_targets"``, or
    ``"score_error"`` when nothing could be scored.

    The convergence table goes to stderr (stdout is the replay's JSON). The figures
    (``plots_dir``) are of the scored run: none without a truth (the command line refuses
    ``--plots`` without ``--truth``, and drops it, with a line, without matplotlib). A truth
    file that cannot be read raises (OSError, ValueError); so does a figure that cannot be
    written, and RuntimeError without matplotlib.
    """
    truth = read_truth_csv(truth_path) if truth_path is not None else None
    if csv_path is not None:
        with EstimateCsvWriter(csv_path) as csv_writer:
            for est in estimates:
                csv_writer.write(est)
    if map_path is not None:
        write_map(map_path, estimates, truth)
    if truth is None:
        return
    try:
        main, *others = score_targets(estimates, truth)
    except ValueError as exc:
        summary["score_error"] = str(exc)
        return
    scenario = main.result
    assert scenario is not None  # the main one always has one
    report = to_json(scenario)
    summary["scored"] = {
        "target_id": main.target_id,
        "truth_steps": int(truth.times_s.shape[0]),
        "estimates_scored": main.on_truth_times,
        "estimates_off_truth_times": main.estimates - main.on_truth_times,
    }
    summary["report"] = report
    summary["other_targets"] = [_brief(s) for s in others]
    print(format_table(report), file=sys.stderr, flush=True)
    if plots_dir is not None:
        from mavtrack.evaluation.plots import write_figures  # matplotlib is optional

        write_figures(scenario, Path(plots_dir))
