"""The CSV of every estimate the station keeps, written as they come."""

from __future__ import annotations

import csv
from pathlib import Path
from types import TracebackType
from typing import Final, TextIO

import numpy as np

from .estimate import StationEstimate

CSV_COLUMNS: Final = (
    "wall_time_usec",
    "time_usec",
    "target_id",
    "status",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "vel_east_mps",
    "vel_north_mps",
    "vel_up_mps",
    "speed_mps",
    "course_deg",
    "maneuver",
    "nis",
    "window_statistic",
    "update_count",
    # sqrt(diag P) of the tracker's state [vx, vy, vz, Rx, Ry, Rz], tracker ENU frame
    "sd_vel_east_mps",
    "sd_vel_north_mps",
    "sd_vel_up_mps",
    "sd_rel_east_m",
    "sd_rel_north_m",
    "sd_rel_up_m",
)


def _f32(v: float) -> str:
    """A float32 wire value in its shortest exact form (399.8, not 399.79998779296875)."""
    return str(np.float32(v))


def csv_row(est: StationEstimate) -> list[str]:
    """The CSV cells of one estimate, in :data:`CSV_COLUMNS` order; every value exact."""
    return [
        str(est.wall_time_usec),
        str(est.time_usec),
        str(est.target_id),
        est.status_name,
        f"{est.lat_deg_e7 / 1e7:.7f}",  # degE7 as decimal degrees, digit for digit
        f"{est.lon_deg_e7 / 1e7:.7f}",
        _f32(est.alt_m),
        _f32(est.vel_east_mps),
        _f32(est.vel_north_mps),
        _f32(est.vel_up_mps),
        _f32(est.speed_mps),
        repr(est.course_deg),
        str(int(est.maneuver)),
        _f32(est.nis),
        _f32(est.window_statistic),
        str(est.update_count),
        *(repr(v) for v in est.state_sd),
    ]


class EstimateCsvWriter:
    """Writes a header, then one row per estimate, flushed per row: a killed station leaves
    every row it received. A context manager."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file: TextIO = path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(CSV_COLUMNS)
        self._file.flush()
        self.rows_written = 0

    def write(self, est: StationEstimate) -> None:
        self._writer.writerow(csv_row(est))
        self._file.flush()
        self.rows_written += 1

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> EstimateCsvWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
