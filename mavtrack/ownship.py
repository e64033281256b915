"""The observer's own track: fixes in, position and velocity at any measurement time out.

Fixes arrive in the tracker's ENU frame (the caller converts from geodetic), in any order: UDP
may reorder datagrams, so a late fix is put in its place in time (a duplicate time is refused,
and so is, once the window holds ``max_fixes``, a fix older than all of them). Which fixes are
believed at all (stale copies, glitched clocks, GPS jumps, restarts) is decided before they get
here, by :mod:`mavtrack.ownship_timeline`. Between two fixes
the position is the cubic Hermite interpolant of positions and velocities, which is exact for a
constant-velocity observer and follows a turning one far better than a straight chord. Beyond
the last fix it extrapolates with the last velocity, but only up to a configured limit; a time
with no fix near enough is refused with a reason, never guessed.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class OwnshipFix:
    time_s: float  # on the shared sensor clock
    position_enu_m: Array  # (3,) in the tracker's frame
    velocity_enu_mps: Array  # (3,)


class FixRejection(StrEnum):
    """Why a fix was not added to the history."""

    DUPLICATE = "ownship_duplicate_time"
    BEFORE_WINDOW = "ownship_fix_older_than_window"
    NOT_FINITE = "ownship_time_not_finite"


class OwnshipRefusal(StrEnum):
    NO_FIX = "no_ownship_fix"
    GAP_TOO_LONG = "ownship_gap_too_long"
    BEYOND_EXTRAPOLATION = "ownship_extrapolation_limit"
    BEFORE_HISTORY = "ownship_before_history"


@dataclass(frozen=True)
class OwnshipState:
    position_enu_m: Array
    velocity_enu_mps: Array


def hermite(f0: OwnshipFix, f1: OwnshipFix, time_s: float) -> OwnshipState:
    """Cubic Hermite between two fixes: matches both positions and both velocities.

    Per axis in plain floats, each operation in the order (and so with the rounding) of the
    3-vector expressions ``h00 p0 + h10 h v0 + h01 p1 + h11 h v1`` and its derivative; one
    point costs less so than numpy's per-call overhead (tests hold the two equal)."""
    h = f1.time_s - f0.time_s
    s = (time_s - f0.time_s) / h
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    # d/dt of the same polynomial
    d00, d10 = (6 * s**2 - 6 * s) / h, 3 * s**2 - 4 * s + 1
    d01, d11 = (-6 * s**2 + 6 * s) / h, 3 * s**2 - 2 * s
    a, b = h10 * h, h11 * h
    p0, p1 = f0.position_enu_m.tolist(), f1.position_enu_m.tolist()
    v0, v1 = f0.velocity_enu_mps.tolist(), f1.velocity_enu_mps.tolist()
    pos = [h00 * p0[k] + a * v0[k] + h01 * p1[k] + b * v1[k] for k in range(3)]
    vel = [d00 * p0[k] + d10 * v0[k] + d01 * p1[k] + d11 * v1[k] for k in range(3)]
    return OwnshipState(np.array(pos), np.array(vel))


def hermite_reference(f0: OwnshipFix, f1: OwnshipFix, time_s: float) -> OwnshipState:
    """:func:`hermite` as 3-vector numpy expressions: the reference its tests compare with."""
    h = f1.time_s - f0.time_s
    s = (time_s - f0.time_s) / h
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    p0, p1, v0, v1 = f0.position_enu_m, f1.position_enu_m, f0.velocity_enu_mps, f1.velocity_enu_mps
    pos = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    d00, d10 = (6 * s**2 - 6 * s) / h, 3 * s**2 - 4 * s + 1
    d01, d11 = (-6 * s**2 + 6 * s) / h, 3 * s**2 - 2 * s
    vel = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1
    return OwnshipState(np.asarray(pos), np.asarray(vel))


class OwnshipHistory:
    """A bounded, time-ordered window of fixes."""

    def __init__(self, max_fixes: int, max_gap_s: float, max_extrapolation_s: float) -> None:
        if max_fixes < 2:
            raise ValueError(f"max_fixes must be >= 2, got {max_fixes}")
        self._fixes: deque[OwnshipFix] = deque(maxlen=max_fixes)
        self._times: deque[float] = deque(maxlen=max_fixes)
        self.max_gap_s = max_gap_s
        self.max_extrapolation_s = max_extrapolation_s

    def __len__(self) -> int:
        return len(self._fixes)

    @property
    def max_fixes(self) -> int:
        return self._fixes.maxlen or 0

    @property
    def times_s(self) -> tuple[float, ...]:
        """The fixes' times, oldest first."""
        return tuple(self._times)

    @property
    def last_time_s(self) -> float | None:
        return self._times[-1] if self._times else None

    def add(self, fix: OwnshipFix) -> FixRejection | None:
        """Put a fix in its place in time; None if added, else why not.

        The newest fix is appended; a late one (UDP reorders) is inserted where it belongs, so
        it serves every measurement still to come between its neighbours. A full window drops
        its oldest fix for a newer one, and refuses a fix older than all it holds.
        """
        times = self._times
        if not math.isfinite(fix.time_s):
            return FixRejection.NOT_FINITE
        if not times or fix.time_s > times[-1]:
            self._fixes.append(fix)
            times.append(fix.time_s)
            return None
        i = bisect.bisect_left(times, fix.time_s)
        if times[i] == fix.time_s:
            return FixRejection.DUPLICATE
        if i == 0 and len(times) == times.maxlen:
            return FixRejection.BEFORE_WINDOW
        if len(times) == times.maxlen:  # room for it: the oldest goes, as it would on append
            self._fixes.popleft()
            times.popleft()
            i -= 1
        self._fixes.insert(i, fix)
        times.insert(i, fix.time_s)
        return None

    def neighbours(self, time_s: float) -> tuple[OwnshipFix | None, OwnshipFix | None]:
        """The newest fix at or before ``time_s`` and the oldest after it (None where none)."""
        i = bisect.bisect_right(self._times, time_s)
        before = self._fixes[i - 1] if i > 0 else None
        after = self._fixes[i] if i < len(self._fixes) else None
        return before, after

    def clear(self) -> None:
        self._fixes.clear()
        self._times.clear()

    def at(self, time_s: float) -> OwnshipState | OwnshipRefusal:
        """The observer's position and velocity at ``time_s``, or why it cannot be had."""
        if not self._fixes:
            return OwnshipRefusal.NO_FIX
        times = self._times
        if time_s >= times[-1]:
            last = self._fixes[-1]
            ahead = time_s - last.time_s
            if ahead > self.max_extrapolation_s:
                return OwnshipRefusal.BEYOND_EXTRAPOLATION
            v = last.velocity_enu_mps  # position + ahead * velocity, per axis as numpy's
            p0, p1, p2 = last.position_enu_m.tolist()
            v0, v1, v2 = v.tolist()
            return OwnshipState(np.array([p0 + ahead * v0, p1 + ahead * v1, p2 + ahead * v2]), v)
        if time_s < times[0]:
            return OwnshipRefusal.BEFORE_HISTORY
        i = bisect.bisect_right(times, time_s)  # times[i-1] <= t < times[i]
        f0, f1 = self._fixes[i - 1], self._fixes[i]
        if f1.time_s - f0.time_s > self.max_gap_s:
            return OwnshipRefusal.GAP_TOO_LONG
        return hermite(f0, f1, time_s)
