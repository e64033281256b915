"""A target flying a recorded flight: the GLOBAL_POSITION_INT of any tlog (``target.recording``).

Reading. The fixes are read as a recorded observer's are (:func:`sim.ownship_tlog.
read_ownship_tlog`: any autopilot and dialect; the sender with the most fixes unless
``recording_system_id`` says whose; the first boot only; time order; every drop counted).

Time. The scenario's t = 0 is ``recording_start_s`` seconds after the recording's first usable
fix; the run must fit in the recording (``recording_start_s + run.duration_s`` at most its span),
and no gap between fixes longer than :data:`sim.ownship_tlog.DEFAULT_MAX_GAP_S` may fall within
the run: the flight across it would be invented.

Placement. The recorded position at ``recording_start_s`` is put where a synthetic target starts:
at ``initial_range_m``, ``initial_bearing_deg`` and ``initial_elevation_deg`` from the observer at
t = 0. From there the target follows its recorded displacements, measured in the local level
(east-north-up) frame at that recorded position and taken as displacements in the scenario's
ENU frame; its velocities are turned the same way. So the recorded flight keeps its shape about
its own local vertical (level stays level, a climb climbs), as a synthetic target's motion is
given in the scenario's tangent plane. (The recorded flight's geodetic place is not kept: it
only gives the path's shape.)

Interpolation: the recorded velocities, not differentiated positions. Between two fixes the path
is the cubic Hermite interpolant of their positions and their recorded velocities (``vx``, ``vy``,
``vz``), the same interpolant as a recorded observer's and the tracker's own ownship
(:func:`mavtrack.ownship.hermite`). Because the velocities are the autopilot's own estimate,
smooth and without the differencing noise of positions quantized to 1e-7 deg and 1 mm at
irregular spacing (0.2 s to over 3 s in the shared ArduPlane log); because the interpolant
passes through every recorded position and velocity; and because its velocity is the exact
derivative of its position, so the truth's position is the integral of its velocity, as a
synthetic target's is (what the CRB's transition assumes). Where a recording's velocities
disagree with its positions the path bends between the fixes to honour both.

Maneuvers (:meth:`RecordedTarget.maneuver_intervals_s`), on one principle: a maneuver is where
the velocity changes faster than a nearly-constant-velocity flight's does, sustained. Over a
window of ``recording_maneuver_window_s`` (W) centred on each time (every W/10 s), the mean
acceleration ``|v(t + W/2) - v(t - W/2)| / W`` and the mean rate at which the velocity's
direction turns (the angle between those two velocities over W; turns and pitch changes alike)
are taken from the noise-free truth. A centre is maneuvering where the mean acceleration is at
least ``recording_maneuver_acceleration_mps2`` (speed changes, and any change of a fast target)
or the direction's rate at least ``recording_maneuver_turn_rate_dps`` with the speed at both ends
of the window at least :data:`MIN_TURN_SPEED_MPS` (a slow target's turn). A run of maneuvering
centres is one maneuver, from its first centre to its last (one at the run's first centre
starts at the run's start; one at its last is still under way when the run ends, and ends half
a window past it, so that no step of the run counts as after it, as with a synthetic target's
maneuver that outlasts the run). Half a window is the shortest of either: a straight leg
of W/2 or less between two maneuvers joins them, then a maneuver shorter than W/2 is dropped.
For one bad fix reaches only the windows with an end on it, runs as long as the fixes' spacing,
while any change whose window mean passes a threshold makes a run about a window long. A window
centred on a maneuver twice the threshold finds it exactly; a harder one is found up to W/2
early and ends up to W/2 late, a gentler one is found late and ends early. A run has at most
:data:`mavtrack.config.MAX_RECORDING_WINDOW_CENTRES` centres (the configuration refuses a
shorter window for its duration).

Errors. Whatever makes a recording unusable (not a regular file, unreadable, no
GLOBAL_POSITION_INT, none from ``recording_system_id``, fewer than 2 fixes, too short, a gap in
the run) is a :class:`mavtrack.config.ConfigError` that begins ``target.recording PATH:``.
"""

from __future__ import annotations

import functools
import os
import stat
from dataclasses import dataclass
from typing import Final

import numpy as np

from mavtrack.config import MAX_RECORDING_WINDOW_CENTRES, ConfigError
from mavtrack.geodesy import enu_rotation, enu_to_geodetic

from .ownship_tlog import DEFAULT_MAX_GAP_S, OwnshipRecording, read_ownship_tlog
from .truth import Array, Trajectory

__all__ = ["MIN_TURN_SPEED_MPS", "RecordedTarget", "hermite_path", "load_recorded_target"]

# The direction criterion needs this speed at both ends of the window. At 5 m/s a turn at the
# default 1 deg/s is a normal acceleration of 0.09 m/s^2, no more than the shipped scenarios'
# truth plant noise (0.1 m/s^2, 1 sigma): slower, a change of direction at the threshold rate is
# no maneuver for a tracker, and the direction is set more by the velocity's noise and the wind's
# drift (a VTOL hovering, a multirotor holding position) than by the flight. Any real change of
# a slow target is an acceleration, which the other criterion sees.
MIN_TURN_SPEED_MPS: Final = 5.0
# Times asked of a recorded target may pass the run's end by this much of it: the last
# measurement time k dt rounds past duration_s (55 s at 1.1 s: 55.00000000000001).
_END_TOLERANCE: Final = 1e-9
# Window centres evaluated at once: bounds the memory of a long run's search (a few MB).
_CHUNK: Final = 65_536


def hermite_path(
    fix_times_s: Array, positions_m: Array, velocities_mps: Array, times_s: Array
) -> tuple[Array, Array]:
    """Positions and velocities (T, 3) at ``times_s`` of the cubic Hermite interpolant of the
    fixes (times increasing, at least 2): :func:`mavtrack.ownship.hermite`'s polynomial, for
    many times at once. Times outside the fixes extrapolate the end intervals' cubics."""
    t = np.asarray(times_s, dtype=np.float64)
    i = np.clip(np.searchsorted(fix_times_s, t, side="right") - 1, 0, fix_times_s.size - 2)
    h = (fix_times_s[i + 1] - fix_times_s[i])[:, None]
    s = (t - fix_times_s[i])[:, None]
    s = s / h
    p0, p1 = positions_m[i], positions_m[i + 1]
    v0, v1 = velocities_mps[i], velocities_mps[i + 1]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    pos = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    d00, d10 = (6 * s**2 - 6 * s) / h, 3 * s**2 - 4 * s + 1
    d01, d11 = (-6 * s**2 + 6 * s) / h, 3 * s**2 - 2 * s
    vel = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1
    return np.asarray(pos), np.asarray(vel)


@dataclass(frozen=True)
class RecordedTarget:
    """A recorded flight from ``start_s`` (s after its first fix) on, as displacements from its
    position at ``start_s`` in the local level frame there (see the module doc)."""

    recording: OwnshipRecording
    start_s: float
    duration_s: float  # the run this was checked to cover
    fix_times_s: Array  # (N,) s from the scenario's t = 0 (negative: before it)
    displacement_m: Array  # (N, 3) of each fix from the recorded position at t = 0
    velocity_mps: Array  # (N, 3) the recorded velocity, in the same frame

    def trajectory(
        self, times_s: Array, start_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ) -> Trajectory:
        """The target at ``times_s`` (s from t = 0, within the run), its recorded position at
        t = 0 placed at ``start_enu_m``."""
        t = np.asarray(times_s, dtype=np.float64)
        end = self.duration_s * (1.0 + _END_TOLERANCE)
        if t.size and (t.min() < 0.0 or t.max() > end):
            raise ValueError(
                f"{self.recording.path}: asked for {t.min():g} to {t.max():g} s of a recorded "
                f"target checked for 0 to {self.duration_s:g} s"
            )
        pos, vel = hermite_path(self.fix_times_s, self.displacement_m, self.velocity_mps, t)
        at0, _ = hermite_path(self.fix_times_s, self.displacement_m, self.velocity_mps, np.zeros(1))
        position = pos - at0 + np.asarray(start_enu_m, dtype=np.float64)  # exactly it at t = 0
        return Trajectory(t, np.asarray(position), vel)

    def maneuver_intervals_s(
        self, turn_rate_dps: float, acceleration_mps2: float, window_s: float
    ) -> tuple[tuple[float, float], ...]:
        """(start, end) of each maneuver in the run, in time order, disjoint (module doc).

        One still under way at the run's last window centre ends half a window past the run's
        end (it has no end within the run: no step of the run is after it, as a synthetic
        target's maneuver keeps its true end). ValueError for more than
        :data:`mavtrack.config.MAX_RECORDING_WINDOW_CENTRES` window centres (a window far too
        short for the run), before any is computed."""
        duration = self.duration_s
        w = min(window_s, duration)
        step = w / 10.0
        n = int(np.floor((duration - w) / step + 1e-9)) + 1
        if not (w > 0 and n <= MAX_RECORDING_WINDOW_CENTRES):
            raise ValueError(
                f"target.recording_maneuver_window_s ({window_s:g} s) over the run's "
                f"{duration:g} s: {n:,} window centres, more than {MAX_RECORDING_WINDOW_CENTRES:,}"
            )
        centres = 0.5 * w + np.arange(n, dtype=np.float64) * step
        flagged = np.concatenate(
            [
                self._maneuvering(centres[k : k + _CHUNK], w, turn_rate_dps, acceleration_mps2)
                for k in range(0, n, _CHUNK)
            ]
        )
        padded = np.concatenate([[False], flagged, [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(padded))
        runs: list[tuple[int, int]] = []  # (first, last) maneuvering centre of each run
        for first, after in zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True):
            if runs and centres[first] - centres[runs[-1][1]] <= 0.5 * w:
                runs[-1] = (runs[-1][0], after - 1)  # a straight leg under half a window
            else:
                runs.append((first, after - 1))
        intervals: list[tuple[float, float]] = []
        for first, last in runs:
            if centres[last] - centres[first] < 0.5 * w:
                continue  # shorter than half a window: a bad fix, not a maneuver
            start = 0.0 if first == 0 else float(centres[first])
            end = duration + 0.5 * w if last == n - 1 else float(centres[last])
            intervals.append((start, end))
        return tuple(intervals)

    def _maneuvering(
        self, centres: Array, w: float, turn_rate_dps: float, acceleration_mps2: float
    ) -> Array:
        """Whether the window of width ``w`` about each of ``centres`` is maneuvering."""
        _, v0 = hermite_path(
            self.fix_times_s, self.displacement_m, self.velocity_mps, centres - w / 2
        )
        _, v1 = hermite_path(
            self.fix_times_s, self.displacement_m, self.velocity_mps, centres + w / 2
        )
        acceleration = np.linalg.norm(v1 - v0, axis=1) / w
        turned = np.arctan2(np.linalg.norm(np.cross(v0, v1), axis=1), np.sum(v0 * v1, axis=1))
        speed = np.minimum(np.linalg.norm(v0, axis=1), np.linalg.norm(v1, axis=1))
        turning = (speed >= MIN_TURN_SPEED_MPS) & (np.degrees(turned) / w >= turn_rate_dps)
        flagged: Array = (acceleration >= acceleration_mps2) | turning
        return flagged


@functools.lru_cache(maxsize=8)
def _read(path: str, system_id: int | None, stamp: tuple[int, int]) -> OwnshipRecording:
    """The recording, read once per (file, its mtime and size): a Monte Carlo set asks per run."""
    del stamp  # part of the cache key only
    return read_ownship_tlog(path, system_id)


def load_recorded_target(
    path: str | os.PathLike[str],
    system_id: int | None,
    start_s: float,
    duration_s: float,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
) -> RecordedTarget:
    """The recorded flight of ``path`` from ``start_s`` for ``duration_s``; ConfigError (a
    ValueError) beginning ``target.recording PATH:`` if it is not a regular file, cannot be read,
    holds no usable flight (of ``system_id``), does not cover the run, or has a gap over
    ``max_gap_s`` in it."""
    path = os.fspath(path)
    where = f"target.recording {path}"
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read: {exc.strerror or exc}") from exc
    if not stat.S_ISREG(st.st_mode):  # a directory, a device (/dev/zero never ends), a FIFO
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "a device, a pipe or a socket"
        raise ConfigError(f"{where}: {kind}, not a regular file (a tlog is one)")
    try:
        rec = _read(path, system_id, (st.st_mtime_ns, st.st_size))
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read: {exc.strerror or exc}") from exc
    except ValueError as exc:  # the reader's, which names the file: said as this key's
        raise ConfigError(f"{where}: {_reason(path, system_id, exc)}") from exc
    end_s = start_s + duration_s
    if end_s > rec.span_s:
        raise ConfigError(
            f"target.recording {path}: the recorded flight covers 0 to {rec.span_s:.1f} s of "
            f"GLOBAL_POSITION_INT; the scenario needs target.recording_start_s + "
            f"run.duration_s = {end_s:g} s (shorten the run or start the recording earlier)"
        )
    for gap_start, length in rec.gaps(max_gap_s):
        if gap_start < end_s and gap_start + length > start_s:
            raise ConfigError(
                f"target.recording {path}: no GLOBAL_POSITION_INT for {length:.1f} s from "
                f"{gap_start:.1f} s after the first fix (longer than {max_gap_s} s), within the "
                "run: the flight across it would be invented"
            )
    pos0, vel0 = rec.fixes_enu()  # in the first fix's ENU frame
    times = rec.times_s - start_s
    at_start, _ = hermite_path(times, pos0, vel0, np.zeros(1))
    o = rec.origin
    here = enu_to_geodetic(at_start[0], o.latitude_deg, o.longitude_deg, o.altitude_m)
    # first fix's ENU -> ECEF -> the local level frame at the position at t = 0: R_here R0^T
    turn = (
        enu_rotation(here.lat_deg, here.lon_deg) @ enu_rotation(o.latitude_deg, o.longitude_deg).T
    )
    displacement = (pos0 - at_start) @ turn.T
    velocity = vel0 @ turn.T
    return RecordedTarget(rec, start_s, duration_s, times, displacement, velocity)


def _reason(path: str, system_id: int | None, exc: ValueError) -> str:
    """:func:`sim.ownship_tlog.read_ownship_tlog`'s error without its file's name (the caller
    names the key and the file), said of a target: the system is ``recording_system_id``'s."""
    reason = str(exc).removeprefix(f"{path}: ")
    if system_id is not None:
        system = f"from system {system_id}"
        reason = reason.replace(system, f"{system} (target.recording_system_id)")
    return reason.replace("an observer path needs", "a target path needs")
