"""The map file (``--map FILE``, .geojson or .kml) of the station and of ``mavtrack replay``:
the estimates kept, and the target's true path when a truth file is given, drawn by
:mod:`mavtrack.map_out`."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path

from mavtrack.map_out import MapPoint, TruthPath, map_text

from ..truth_csv import TruthRecord, read_truth_csv
from .estimate import StationEstimate


def map_point(est: StationEstimate) -> MapPoint:
    return MapPoint(
        target_id=est.target_id,
        time_usec=est.time_usec,
        lat_deg=est.lat_deg_e7 / 1e7,  # degE7: the decimal degrees, digit for digit
        lon_deg=est.lon_deg_e7 / 1e7,
        alt_m=est.alt_m,
        status=est.status_name,
        wall_time_usec=est.wall_time_usec,
    )


def truth_path(record: TruthRecord) -> TruthPath:
    """The truth's target path on the Earth (its ENU frame is tied to the scenario's origin)."""
    o = record.scenario.origin
    return TruthPath.from_enu(
        record.times_s, record.target_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m
    )


def write_map(
    path: str | Path, estimates: Sequence[StationEstimate], truth: TruthRecord | None = None
) -> None:
    """The map for ``path``'s extension (ValueError for another; OSError if not written)."""
    path = Path(path)
    path_of_truth = truth_path(truth) if truth is not None else None
    text = map_text(path, [map_point(e) for e in estimates], path_of_truth)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


def write_map_with_truth(
    path: str | Path, estimates: Sequence[StationEstimate], truth_file: str | Path | None
) -> None:
    """:func:`write_map` with the truth read from ``truth_file``; without it when there is
    none or it cannot be read (the scoring, which reads it too, says why)."""
    truth = None
    if truth_file is not None:
        with contextlib.suppress(OSError, ValueError):
            truth = read_truth_csv(truth_file)
    write_map(path, estimates, truth)
