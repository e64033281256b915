"""One sender's ownship timeline: which fixes are believed, and when the sender has restarted.

A real link delivers, besides the fixes in order, fixes that do not belong: a copy of one from
minutes ago (a router's buffer, a replay on an unsigned link), one stamped hours ahead (a
glitched clock), a GPS jump of a kilometre for a few seconds, and, rarely, a real restart (the
boot clock starts again from zero) or a real jump (a position reset that stays). One fix, or a
few, out of line with the sender's own recent timeline is an outlier; a new timeline is
believed only once it has held on its own for ``confirm_s`` of its own clock with no fix of the
current timeline in between. Until then the old timeline, and every track on it, goes on.

A fix is *in line* when its time is no more than ``restart_jump_s`` behind the newest fix and
no more than ``max_step_ahead_s`` ahead of it, and its position is where the motion of its
neighbours in time puts it: off the trapezoid of their velocities by at most
``position_tolerance_m`` plus what ``max_acceleration_mps2`` can add (a dt^2 / 4, the most a
bounded acceleration can move a path from the trapezoid of its end velocities).

``time_boot_ms`` is a uint32 of milliseconds and wraps after 49.7 days: a clock that goes from
the top quarter of its range to the bottom quarter is unwrapped (a restart after more than 37
days up is therefore read as a wrap; its new timeline then takes ``confirm_s`` to hold).

Pure: no clock, no I/O; the caller converts geodetic fixes to the tracker's frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Final

import numpy as np

from .ownship import FixRejection, OwnshipFix, OwnshipHistory

WRAP_MS: Final = 1 << 32  # time_boot_ms is a uint32
_TOP_QUARTER_MS: Final = 3 << 30
_BOTTOM_QUARTER_MS: Final = 1 << 30


class TimelineRefusal(StrEnum):
    """Why a fix was not believed (the history's own reasons come from FixRejection)."""

    IMPLAUSIBLE = "ownship_implausible_motion"  # off where its neighbours' motion puts it
    UNCONFIRMED = "ownship_timeline_unconfirmed"  # out of line: a new timeline not yet held


@dataclass(frozen=True)
class TimelineLimits:
    restart_jump_s: float = 5.0
    max_step_ahead_s: float = 10.0
    position_tolerance_m: float = 25.0
    max_acceleration_mps2: float = 49.0
    confirm_s: float = 10.0


@dataclass(frozen=True)
class Accepted:
    """The fix is in the history."""

    fix: OwnshipFix


@dataclass(frozen=True)
class Refused:
    reason: str


@dataclass(frozen=True)
class NewTimeline:
    """A new timeline has held for ``confirm_s``: the history is now its fixes.

    ``restart`` when its clock is behind the old one (the sender restarted: its tracks are of
    another life); otherwise a step ahead or a position reset that stayed.
    """

    fix: OwnshipFix  # the newest
    restart: bool
    old_last_time_s: float


Decision = Accepted | Refused | NewTimeline


def implausible(earlier: OwnshipFix, later: OwnshipFix, limits: TimelineLimits) -> bool:
    """Whether ``later`` is farther from where ``earlier``'s motion puts it than can be."""
    dt = later.time_s - earlier.time_s
    predicted = earlier.position_enu_m + 0.5 * dt * (
        earlier.velocity_enu_mps + later.velocity_enu_mps
    )
    off_m = float(np.linalg.norm(later.position_enu_m - predicted))
    allowed_m = limits.position_tolerance_m + limits.max_acceleration_mps2 * dt * dt / 4.0
    return not off_m <= allowed_m  # NaN is implausible too


class OwnshipTimeline:
    """The believed history of one ownship source, and the candidate new timeline if any."""

    def __init__(self, history: OwnshipHistory, limits: TimelineLimits) -> None:
        self.history = history
        self.limits = limits
        self._epoch = 0  # wraps of time_boot_ms on the believed timeline
        self._last_raw_ms: int | None = None  # of the newest believed fix
        self._candidate: list[OwnshipFix] = []
        self._candidate_epoch = 0
        self._candidate_last_raw_ms = 0

    @property
    def candidate_len(self) -> int:
        return len(self._candidate)

    def time_s(self, raw_ms: int) -> float:
        """A fix's time on the believed timeline, ``raw_ms`` unwrapped (without adding it)."""
        return self._unwrap(raw_ms, self._epoch, self._last_raw_ms)[0]

    def add(
        self, raw_ms: int, position_enu_m: np.ndarray, velocity_enu_mps: np.ndarray
    ) -> Decision:
        """Judge one fix (``time_boot_ms`` as sent) and keep it if it is believed.

        A fix that continues the candidate timeline goes to it first: during a jump of a few
        seconds, the believed history's last fix is seconds old and its acceleration allowance
        wide, while the candidate's last fix is a fraction of a second away.
        """
        lim = self.limits
        last = self.history.last_time_s
        time_s, epoch = self._unwrap(raw_ms, self._epoch, self._last_raw_ms)
        fix = OwnshipFix(time_s, position_enu_m, velocity_enu_mps)
        if last is None:
            return self._believe(fix, raw_ms, epoch)
        extended = self._extended_candidate(raw_ms, position_enu_m, velocity_enu_mps)
        if extended is not None:
            self._candidate.append(extended[0])
            self._candidate_epoch, self._candidate_last_raw_ms = extended[1], raw_ms
            return self._confirm(last)
        in_line = last - lim.restart_jump_s <= time_s <= last + lim.max_step_ahead_s
        if in_line and not self._off_neighbours(fix):
            return self._believe(fix, raw_ms, epoch)
        if time_s < last - lim.restart_jump_s:  # a boot clock that started again: its own zero
            epoch = 0
            fix = OwnshipFix(raw_ms * 1e-3, position_enu_m, velocity_enu_mps)
        self._candidate = [fix]
        self._candidate_epoch, self._candidate_last_raw_ms = epoch, raw_ms
        return self._confirm(last)

    def clear(self) -> None:
        self.history.clear()
        self._candidate.clear()
        self._epoch, self._last_raw_ms = 0, None

    # -- the believed timeline --------------------------------------------------------------

    def _believe(self, fix: OwnshipFix, raw_ms: int, epoch: int) -> Decision:
        rejection: FixRejection | None = self.history.add(fix)
        if rejection is not None:
            return Refused(str(rejection))
        if self.history.last_time_s == fix.time_s:  # the newest: the clock's reference
            self._epoch, self._last_raw_ms = epoch, raw_ms
        self._candidate.clear()  # the believed timeline goes on: whatever else was, was not
        return Accepted(fix)

    def _off_neighbours(self, fix: OwnshipFix) -> bool:
        before, after = self.history.neighbours(fix.time_s)
        return (before is not None and implausible(before, fix, self.limits)) or (
            after is not None and implausible(fix, after, self.limits)
        )

    # -- a candidate new timeline -------------------------------------------------------------

    def _extended_candidate(
        self, raw_ms: int, position_enu_m: np.ndarray, velocity_enu_mps: np.ndarray
    ) -> tuple[OwnshipFix, int] | None:
        """The fix on the candidate's clock, if it continues the candidate timeline."""
        if not self._candidate:
            return None
        prev = self._candidate[-1]
        time_s, epoch = self._unwrap(raw_ms, self._candidate_epoch, self._candidate_last_raw_ms)
        fix = OwnshipFix(time_s, position_enu_m, velocity_enu_mps)
        dt = time_s - prev.time_s
        if 0.0 < dt <= self.limits.restart_jump_s and not implausible(prev, fix, self.limits):
            return fix, epoch
        return None

    def _confirm(self, last: float) -> Decision:
        """The candidate becomes the timeline once it has held for ``confirm_s``."""
        first, newest = self._candidate[0], self._candidate[-1]
        if newest.time_s - first.time_s < self.limits.confirm_s:
            return Refused(TimelineRefusal.UNCONFIRMED.value)
        self.history.clear()
        for f in self._candidate:
            self.history.add(f)
        self._epoch, self._last_raw_ms = self._candidate_epoch, self._candidate_last_raw_ms
        self._candidate = []
        restart = first.time_s < last - self.limits.restart_jump_s
        return NewTimeline(newest, restart=restart, old_last_time_s=last)

    @staticmethod
    def _unwrap(raw_ms: int, epoch: int, last_raw_ms: int | None) -> tuple[float, int]:
        wrapped = last_raw_ms is not None and last_raw_ms >= _TOP_QUARTER_MS
        if wrapped and raw_ms < _BOTTOM_QUARTER_MS:
            epoch += 1
        return (raw_ms + epoch * WRAP_MS) * 1e-3, epoch
