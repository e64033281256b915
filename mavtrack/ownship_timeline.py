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

``time_boot_ms`` is a uint32 of milliseconds and wraps after 49.7 days: a fix is unwrapped into
the wrap (before, at or after the timeline's) that puts it in line, so the clock goes on across
the wrap and a late fix from before it stays where it was. A fix in line with no wrap is out of
line: one far behind is a restart's candidate, on its own clock from zero, unless across the
wrap it would be less than an hour ahead (a link silent across the wrap: a candidate on the
next wrap; a restart in the last hour before 49.7 days up is taken for that).

Pure: no clock, no I/O; the caller converts geodetic fixes to the tracker's frame.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum
from typing import Final

import numpy as np

from .ownship import FixRejection, OwnshipFix, OwnshipHistory

WRAP_S: Final = (1 << 32) * 1e-3  # time_boot_ms is a uint32 of milliseconds
# A fix behind the timeline that would be up to this far ahead of it across the wrap is taken
# for the wrap after a silent link, not for a restart: a restart in the last hour of 49.7 days
# up is far rarer than an outage across the wrap.
WRAP_OUTAGE_S: Final = 3600.0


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


@dataclass
class _Candidate:
    """A timeline not (yet) believed: where it began and its latest fixes."""

    first: OwnshipFix
    first_received_s: float | None  # the receiver's clock when it began (None: no clock)
    epoch: int  # wraps of its time_boot_ms
    fixes: deque[OwnshipFix]  # its newest fixes, as many as the history keeps

    @property
    def last(self) -> OwnshipFix:
        return self.fixes[-1]


class OwnshipTimeline:
    """The believed history of one ownship source, and the candidate new timeline if any."""

    def __init__(self, history: OwnshipHistory, limits: TimelineLimits) -> None:
        self.history = history
        self.limits = limits
        self._epoch = 0  # wraps of time_boot_ms on the believed timeline
        self._candidate: _Candidate | None = None

    def add(
        self,
        raw_ms: int,
        position_enu_m: np.ndarray,
        velocity_enu_mps: np.ndarray,
        received_s: float | None = None,
    ) -> Decision:
        """Judge one fix (``time_boot_ms`` as sent) and keep it if it is believed.

        ``received_s`` is the receiver's monotonic clock (None for frames without one): with
        it, a new timeline must also have held ``confirm_s`` of the receiver's time, so that
        a burst of forged fixes spaced out on their own clock cannot confirm one at once.

        A fix that continues the candidate timeline goes to it first: during a jump of a few
        seconds, the believed history's last fix is seconds old and its acceleration allowance
        wide, while the candidate's last fix is a fraction of a second away.
        """
        lim = self.limits
        last = self.history.last_time_s
        if last is None:
            fix = OwnshipFix(raw_ms * 1e-3 + self._epoch * WRAP_S, position_enu_m, velocity_enu_mps)
            return self._believe(fix, self._epoch)
        cand = self._candidate
        if cand is not None:
            time_s, epoch = _unwrap(raw_ms, cand.epoch, cand.last.time_s, lim)
            fix = OwnshipFix(time_s, position_enu_m, velocity_enu_mps)
            dt = time_s - cand.last.time_s
            if 0.0 < dt <= lim.restart_jump_s and not implausible(cand.last, fix, lim):
                cand.fixes.append(fix)
                cand.epoch = epoch
                return self._confirm(last, received_s)
        time_s, epoch = _unwrap(raw_ms, self._epoch, last, lim)
        fix = OwnshipFix(time_s, position_enu_m, velocity_enu_mps)
        in_line = last - lim.restart_jump_s <= time_s <= last + lim.max_step_ahead_s
        if in_line and not self._off_neighbours(fix):
            return self._believe(fix, epoch)
        wrapped_s = raw_ms * 1e-3 + (epoch + 1) * WRAP_S
        if time_s < last - lim.restart_jump_s and last < wrapped_s <= last + WRAP_OUTAGE_S:
            time_s, epoch = wrapped_s, epoch + 1  # across the wrap, after a silent link
            fix = OwnshipFix(time_s, position_enu_m, velocity_enu_mps)
        elif time_s < last - lim.restart_jump_s:  # a boot clock that started again: from zero
            epoch = 0
            fix = OwnshipFix(raw_ms * 1e-3, position_enu_m, velocity_enu_mps)
        fixes: deque[OwnshipFix] = deque([fix], maxlen=self.history.max_fixes)
        self._candidate = _Candidate(fix, received_s, epoch, fixes)
        decision = self._confirm(last, received_s)
        if in_line and isinstance(decision, Refused):  # in time, but not where it could be
            return Refused(TimelineRefusal.IMPLAUSIBLE.value)
        return decision

    def clear(self) -> None:
        self.history.clear()
        self._candidate = None
        self._epoch = 0

    # -- the believed timeline --------------------------------------------------------------

    def _believe(self, fix: OwnshipFix, epoch: int) -> Decision:
        rejection: FixRejection | None = self.history.add(fix)
        if rejection is not None:
            return Refused(str(rejection))
        if self.history.last_time_s == fix.time_s:  # the newest: the clock's reference
            self._epoch = epoch
        self._candidate = None  # the believed timeline goes on: whatever else was, was not
        return Accepted(fix)

    def _off_neighbours(self, fix: OwnshipFix) -> bool:
        before, after = self.history.neighbours(fix.time_s)
        return (before is not None and implausible(before, fix, self.limits)) or (
            after is not None and implausible(fix, after, self.limits)
        )

    # -- a candidate new timeline -------------------------------------------------------------

    def _confirm(self, last: float, received_s: float | None) -> Decision:
        """The candidate becomes the timeline once it has held for ``confirm_s`` on its own
        clock and, where there is one, on the receiver's."""
        cand = self._candidate
        assert cand is not None
        confirm_s = self.limits.confirm_s
        held_s = cand.last.time_s - cand.first.time_s
        waited_s = (
            math.inf
            if received_s is None or cand.first_received_s is None
            else received_s - cand.first_received_s
        )
        if held_s < confirm_s or waited_s < confirm_s:
            return Refused(TimelineRefusal.UNCONFIRMED.value)
        self.history.clear()
        for f in cand.fixes:
            self.history.add(f)
        self._epoch = cand.epoch
        self._candidate = None
        restart = cand.first.time_s < last - self.limits.restart_jump_s
        return NewTimeline(cand.last, restart=restart, old_last_time_s=last)


def _unwrap(raw_ms: int, epoch: int, last_s: float, lim: TimelineLimits) -> tuple[float, int]:
    """``raw_ms`` on a timeline whose newest fix is at ``last_s``: of the wraps before, at and
    after ``epoch``, the one that puts it in line (a late fix from before the wrap, one from
    after it), else ``epoch`` (out of line: a candidate)."""
    for e in (epoch, epoch + 1, epoch - 1):
        time_s = raw_ms * 1e-3 + e * WRAP_S
        if e >= 0 and last_s - lim.restart_jump_s <= time_s <= last_s + lim.max_step_ahead_s:
            return time_s, e
    return raw_ms * 1e-3 + epoch * WRAP_S, epoch
