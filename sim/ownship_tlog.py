"""The observer's path from a recorded flight: GLOBAL_POSITION_INT out of any tlog.

:func:`read_ownship_tlog` takes the vehicle's own fixes from a telemetry log written by anyone
(MAVProxy, QGroundControl, Mission Planner; any autopilot and dialect, MAVLink 1 or 2, any mix
of other messages, junk between records): GLOBAL_POSITION_INT's ``time_boot_ms``, ``lat``/``lon``
(degE7), ``alt`` (mm) and ``vx``/``vy``/``vz`` (cm/s, north-east-down). It reads with
:class:`mavtrack.mavlink.TlogReader`, which skips what it cannot read and counts it.

What a real recording holds, and what is done with it (every drop is counted in ``counts``):

- several senders of GLOBAL_POSITION_INT: the system and component with the most fixes is the
  vehicle, unless ``system_id`` says which; the others are dropped (``other_sources``);
- fixes without a position yet (lat = lon = 0, before the autopilot's EKF has an origin):
  dropped (``no_position``);
- fixes out of order (a ground station's buffers deliver a late batch): put in time order by
  ``time_boot_ms``; a repeated ``time_boot_ms`` keeps the first fix (``duplicate_time``);
- a reboot of the autopilot (its boot clock jumps back by more than ``REBOOT_JUMP_S``): only the
  first boot's fixes are used (``after_reboot``);
- gaps and a varying rate (the shared ArduPlane log: 0.24 s typically, 3.4 s at worst): the
  path between two fixes is the cubic Hermite interpolant of their positions and velocities,
  the same function the tracker interpolates its ownship with (:func:`mavtrack.ownship.hermite`).
  :meth:`OwnshipRecording.trajectory` refuses a span with a gap longer than ``max_gap_s``
  (default 5 s) rather than invent the flight across it.

The frame: the recording's first fix is the observer's position at ``t = 0`` and the origin of
the scenario's ENU frame (it replaces ``[origin]`` of the scenario). Times are seconds since
that first fix. Heights are GLOBAL_POSITION_INT's ``alt`` taken as WGS-84 ellipsoid heights,
as the tracker takes them (the sim has no geoid; an autopilot's ``alt`` is above mean sea level,
which only shifts the whole path by the geoid height there).
"""

from __future__ import annotations

import itertools
import math
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

from mavtrack.config import OriginConfig
from mavtrack.geodesy import enu_rotation, geodetic_to_enu
from mavtrack.mavlink import TlogReader
from mavtrack.ownship import OwnshipFix, hermite

from .truth import Array, Trajectory

__all__ = [
    "DEFAULT_MAX_GAP_S",
    "REBOOT_JUMP_S",
    "OwnshipRecording",
    "read_ownship_tlog",
]

GLOBAL_POSITION_INT: Final = "GLOBAL_POSITION_INT"
REBOOT_JUMP_S: Final = 30.0  # the boot clock going back this far is a reboot, not reordering
DEFAULT_MAX_GAP_S: Final = 5.0  # longest gap between recorded fixes bridged by interpolation


@dataclass(frozen=True)
class OwnshipRecording:
    """The vehicle's own fixes from a recording, in time order, one per ``time_boot_ms``."""

    path: str
    system_id: int
    component_id: int
    boot_s: Array  # (N,) time_boot_ms / 1e3 of each fix
    lat_deg: Array  # (N,)
    lon_deg: Array  # (N,)
    alt_m: Array  # (N,) GLOBAL_POSITION_INT alt, taken as the ellipsoid height
    vel_ned_mps: Array  # (N, 3) vx, vy, vz: north, east, down
    counts: dict[str, int]  # fixes read, used and dropped by reason; records of the log

    def __post_init__(self) -> None:
        if self.boot_s.size < 2:
            raise ValueError(
                f"{self.path}: {self.boot_s.size} usable GLOBAL_POSITION_INT fixes "
                "(an observer path needs at least 2)"
            )

    @property
    def times_s(self) -> Array:
        """Seconds since the first fix (the observer's t = 0)."""
        t: Array = self.boot_s - self.boot_s[0]
        return t

    @property
    def span_s(self) -> float:
        """From the first fix to the last."""
        return float(self.boot_s[-1] - self.boot_s[0])

    @property
    def origin(self) -> OriginConfig:
        """The first fix: the scenario's ENU origin and the observer at t = 0."""
        return OriginConfig(
            latitude_deg=float(self.lat_deg[0]),
            longitude_deg=float(self.lon_deg[0]),
            altitude_m=float(self.alt_m[0]),
        )

    def gaps(self, longer_than_s: float) -> list[tuple[float, float]]:
        """(start s since the first fix, length s) of each gap between fixes longer than this."""
        dt = np.diff(self.boot_s)
        idx = np.flatnonzero(dt > longer_than_s)
        return [(float(self.times_s[i]), float(dt[i])) for i in idx]

    def fixes_enu(self) -> tuple[Array, Array]:
        """Positions (N, 3) and velocities (N, 3) in the ENU frame tied to the first fix.

        Each velocity is north-east-down at its own fix; it is turned into that fix's ENU, then
        through ECEF into the first fix's ENU (v_origin = R0 R(fix)^T v_local).
        """
        o = self.origin
        pos = geodetic_to_enu(
            self.lat_deg, self.lon_deg, self.alt_m, o.latitude_deg, o.longitude_deg, o.altitude_m
        )
        n, e, d = self.vel_ned_mps[:, 0], self.vel_ned_mps[:, 1], self.vel_ned_mps[:, 2]
        vel_local = np.stack([e, n, -d], axis=-1)
        # row vectors: (R(fix)^T v)^T = v^T R(fix)
        vel_ecef = np.einsum("ti,tij->tj", vel_local, enu_rotation(self.lat_deg, self.lon_deg))
        vel = vel_ecef @ enu_rotation(o.latitude_deg, o.longitude_deg).T
        return np.asarray(pos), np.asarray(vel)

    def trajectory(self, times_s: Array, max_gap_s: float = DEFAULT_MAX_GAP_S) -> Trajectory:
        """The observer at ``times_s`` (s since the first fix), in the first fix's ENU frame.

        Between two fixes, the cubic Hermite interpolant of their positions and velocities
        (:func:`mavtrack.ownship.hermite`); exactly the fix at a fix's own time. Refuses times
        outside the recording and a gap longer than ``max_gap_s`` anywhere up to the last time.
        """
        t = np.asarray(times_s, dtype=np.float64)
        if not (math.isfinite(max_gap_s) and max_gap_s > 0):
            raise ValueError(f"max_gap_s must be a finite number > 0, got {max_gap_s}")
        if t.size and (t.min() < 0.0 or t.max() > self.span_s):
            raise ValueError(
                f"{self.path}: the recorded flight covers 0 to {self.span_s:.1f} s of "
                f"GLOBAL_POSITION_INT; asked for {t.min():.1f} to {t.max():.1f} s "
                "(shorten the scenario, e.g. --set run.duration_s=...)"
            )
        rec_t = self.times_s
        end = t.max() if t.size else 0.0
        for start_s, length_s in self.gaps(max_gap_s):
            if start_s < end:
                raise ValueError(
                    f"{self.path}: no GLOBAL_POSITION_INT for {length_s:.1f} s from "
                    f"{start_s:.1f} s after the first fix (longer than {max_gap_s} s): the "
                    "flight across it would be invented; shorten the scenario to end before it"
                )
        pos, vel = self.fixes_enu()
        fixes = [OwnshipFix(float(ti), pos[i], vel[i]) for i, ti in enumerate(rec_t.tolist())]
        # the interval [rec_t[i], rec_t[i+1]) holding each time; the last fix closes the last
        idx = np.clip(np.searchsorted(rec_t, t, side="right") - 1, 0, len(fixes) - 2)
        out_pos, out_vel = np.empty((t.size, 3)), np.empty((t.size, 3))
        for k, (i, tk) in enumerate(zip(idx.tolist(), t.tolist(), strict=True)):
            if tk == rec_t[i]:
                out_pos[k], out_vel[k] = pos[i], vel[i]
            elif tk == rec_t[i + 1]:
                out_pos[k], out_vel[k] = pos[i + 1], vel[i + 1]
            else:
                state = hermite(fixes[i], fixes[i + 1], tk)
                out_pos[k], out_vel[k] = state.position_enu_m, state.velocity_enu_mps
        return Trajectory(t, out_pos, out_vel)


def read_ownship_tlog(
    path: str | os.PathLike[str], system_id: int | None = None
) -> OwnshipRecording:
    """The vehicle's GLOBAL_POSITION_INT fixes from the tlog at ``path`` (see the module doc).

    Anything but a regular file is refused before it is opened (a device such as /dev/zero
    would be read for ever)."""
    if not Path(path).is_file():
        what = "no such file" if not Path(path).exists() else "not a regular file (a tlog is one)"
        raise ValueError(f"{path}: {what}")
    reader = TlogReader(path)
    rows: dict[tuple[int, int], list[tuple[int, int, int, int, int, int, int]]] = {}
    records = 0
    for record in reader:
        records += 1
        m = record.message
        if m.get_type() != GLOBAL_POSITION_INT:
            continue
        source = (int(m.get_srcSystem()), int(m.get_srcComponent()))
        rows.setdefault(source, []).append((m.time_boot_ms, m.lat, m.lon, m.alt, m.vx, m.vy, m.vz))
    counts: Counter[str] = Counter(
        records=records,
        unreadable_records=reader.rejected.frames,
        junk_bytes=reader.rejected.junk_bytes,
    )
    counts["fixes_read"] = sum(len(v) for v in rows.values())
    candidates = {s: v for s, v in rows.items() if system_id is None or s[0] == system_id}
    if not candidates:
        who = "" if system_id is None else f" from system {system_id}"
        raise ValueError(f"{path}: no GLOBAL_POSITION_INT{who} in this recording")
    source = max(candidates, key=lambda s: (len(candidates[s]), -s[0], -s[1]))
    fixes = rows[source]
    counts["other_sources"] = counts["fixes_read"] - len(fixes)

    # the first boot only: the boot clock jumping far back is a reboot
    first_boot = fixes
    newest_ms = -1
    for i, row in enumerate(fixes):
        if newest_ms - row[0] > REBOOT_JUMP_S * 1e3:
            first_boot = fixes[:i]
            break
        newest_ms = max(newest_ms, row[0])
    counts["after_reboot"] = len(fixes) - len(first_boot)
    counts["out_of_order"] = sum(1 for a, b in itertools.pairwise(first_boot) if b[0] < a[0])
    kept = [r for r in first_boot if not (r[1] == 0 and r[2] == 0)]
    counts["no_position"] = len(first_boot) - len(kept)
    kept.sort(key=lambda r: r[0])  # stable: of fixes with one time_boot_ms the first is kept
    unique = [r for i, r in enumerate(kept) if i == 0 or r[0] != kept[i - 1][0]]
    counts["duplicate_time"] = len(kept) - len(unique)
    counts["fixes_used"] = len(unique)
    a = np.asarray(unique, dtype=np.float64).reshape(-1, 7)
    return OwnshipRecording(
        path=os.fspath(path),
        system_id=source[0],
        component_id=source[1],
        boot_s=a[:, 0] / 1e3,
        lat_deg=a[:, 1] / 1e7,
        lon_deg=a[:, 2] / 1e7,
        alt_m=a[:, 3] / 1e3,
        vel_ned_mps=a[:, 4:7] / 100.0,
        counts=dict(counts),
    )
