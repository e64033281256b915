"""The truth file the simulated UAV writes and the guidance station scores against.

A CSV with a header of comment lines carrying the scenario (as JSON), the seed and the target's
maneuver intervals the sim used (``# maneuver_intervals_s=[[start_s, end_s], ...]``, JSON), then
one row per measurement time: the observer's and the target's positions in the scenario's ENU
frame (tied to ``scenario.origin``), the target's velocity in that frame, and both geodetic.

The intervals are carried so that the file is scored on its own: a recorded target's maneuvers
are found from its tlog (:mod:`sim.recorded_target`), which the station need not have, and which
may have changed since the run. A file without them (written before they were) is read with
``maneuver_intervals_s = None``: the scorer then finds them from the scenario, as it used to.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mavtrack.config import ScenarioConfig
from mavtrack.geodesy import enu_to_geodetic

from .scenario import maneuver_intervals_s
from .truth import Array

MAGIC = "# mavtrack truth v1"
COLUMNS = (
    "time_s",
    "observer_e_m",
    "observer_n_m",
    "observer_u_m",
    "target_e_m",
    "target_n_m",
    "target_u_m",
    "target_ve_mps",
    "target_vn_mps",
    "target_vu_mps",
    "observer_lat_deg",
    "observer_lon_deg",
    "observer_alt_m",
    "target_lat_deg",
    "target_lon_deg",
    "target_alt_m",
)


@dataclass(frozen=True)
class TruthRecord:
    scenario: ScenarioConfig
    seed: int
    times_s: Array  # (T,)
    observer_enu_m: Array  # (T, 3)
    target_enu_m: Array  # (T, 3)
    target_vel_enu_mps: Array  # (T, 3)
    # (start_s, end_s) of the target's maneuvers, as sim.scenario.maneuver_intervals_s gives
    # them; None: not known (a file written without them), to be found from the scenario
    maneuver_intervals_s: tuple[tuple[float, float], ...] | None = None


def write_truth_csv(path: str | Path, record: TruthRecord) -> None:
    o = record.scenario.origin
    obs = enu_to_geodetic(record.observer_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    tgt = enu_to_geodetic(record.target_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    rows = np.column_stack(
        [
            record.times_s,
            record.observer_enu_m,
            record.target_enu_m,
            record.target_vel_enu_mps,
            obs.lat_deg,
            obs.lon_deg,
            obs.alt_m,
            tgt.lat_deg,
            tgt.lon_deg,
            tgt.alt_m,
        ]
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        f.write(f"{MAGIC}\n")
        f.write(f"# seed={record.seed}\n")
        f.write(f"# scenario={record.scenario.model_dump_json()}\n")
        intervals = record.maneuver_intervals_s
        if intervals is None:
            intervals = maneuver_intervals_s(record.scenario)
        f.write(f"# maneuver_intervals_s={_intervals_json(intervals)}\n")
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for row in rows:
            writer.writerow([repr(float(v)) for v in row])


def read_truth_csv(path: str | Path) -> TruthRecord:
    """Read a truth file; ValueError naming the file for anything that is not one."""
    path = Path(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    if not lines or lines[0] != MAGIC:
        raise ValueError(f"{path}: not a mavtrack truth file (first line is not {MAGIC!r})")
    meta = {}
    body = []
    for line in lines[1:]:
        if line.startswith("# "):
            key, _, value = line[2:].partition("=")
            meta[key] = value
        else:
            body.append(line)
    try:
        scenario = ScenarioConfig.model_validate(json.loads(meta["scenario"]))
        seed = int(meta["seed"])
        rows = list(csv.reader(body))
        if tuple(rows[0]) != COLUMNS:
            raise ValueError(f"columns {rows[0]} are not {list(COLUMNS)}")
        data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=np.float64)
        intervals = meta.get("maneuver_intervals_s")
        maneuvers = None if intervals is None else _parse_intervals(intervals)
    except (KeyError, IndexError, ValueError) as exc:
        raise ValueError(f"{path}: bad truth file: {exc}") from exc
    data = data.reshape(-1, len(COLUMNS))
    return TruthRecord(
        scenario, seed, data[:, 0], data[:, 1:4], data[:, 4:7], data[:, 7:10], maneuvers
    )


def _intervals_json(intervals: tuple[tuple[float, float], ...]) -> str:
    """``[[start_s, end_s], ...]``, each float exactly (JSON writes its repr); never NaN or inf."""
    return json.dumps([[float(a), float(b)] for a, b in intervals], allow_nan=False)


def _parse_intervals(text: str) -> tuple[tuple[float, float], ...]:
    """The header's intervals; ValueError unless pairs of finite numbers, each start < end."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"maneuver_intervals_s is not JSON: {exc}") from exc
    ok = isinstance(value, list) and all(
        isinstance(p, list)
        and len(p) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in p)
        for p in value
    )
    pairs = [(float(a), float(b)) for a, b in value] if ok else []
    if not ok or not all(math.isfinite(a) and math.isfinite(b) and a < b for a, b in pairs):
        raise ValueError(
            f"maneuver_intervals_s {text[:200]}: not [[start_s, end_s], ...] of finite numbers, "
            "each start before its end"
        )
    return tuple(pairs)
