"""A short history of one attitude stream (a vehicle's ATTITUDE, a gimbal's status), read at
any time within it: what combines a range that comes at one time with a pointing that came
at another.

Pure: times are arguments (seconds on the vehicle's clock), no clock is read. Samples come in
time order; a sample a little older than the newest is refused (``attitude_out_of_order``),
one more than ``restart_jump_s`` older starts the history again (the sender restarted). At a
time between two samples no further apart than ``2 * max_age_s`` the attitude is interpolated
(slerp); otherwise the nearest sample stands for it when no more than ``max_age_s`` away, and
beyond that there is no attitude (``attitude_stale``; ``no_attitude`` before any sample).
"""

from __future__ import annotations

import bisect
from collections import deque
from typing import Final

from .attitude import Quat, slerp

NO_ATTITUDE: Final = "no_attitude"
STALE: Final = "attitude_stale"
OUT_OF_ORDER: Final = "attitude_out_of_order"


class AttitudeHistory:
    def __init__(self, max_samples: int, max_age_s: float, restart_jump_s: float) -> None:
        if max_samples < 2:
            raise ValueError(f"max_samples must be at least 2, got {max_samples}")
        self.max_age_s = max_age_s
        self.restart_jump_s = restart_jump_s
        self._times: deque[float] = deque(maxlen=max_samples)
        self._quats: deque[Quat] = deque(maxlen=max_samples)

    def __len__(self) -> int:
        return len(self._times)

    @property
    def last_time_s(self) -> float | None:
        return self._times[-1] if self._times else None

    def add(self, time_s: float, q: Quat) -> str | None:
        """Keep a sample; the reason it is refused, or None."""
        last = self.last_time_s
        if last is not None and time_s <= last:
            if time_s < last - self.restart_jump_s:
                self._times.clear()
                self._quats.clear()
            elif time_s == last:  # a repeat of the newest: the newer copy wins
                self._quats[-1] = q
                return None
            else:
                return OUT_OF_ORDER
        self._times.append(time_s)
        self._quats.append(q)
        return None

    def at(self, time_s: float) -> Quat | str:
        """The attitude at ``time_s``, or why there is none."""
        times = self._times
        if not times:
            return NO_ATTITUDE
        i = bisect.bisect_right(times, time_s)  # times[i-1] <= t < times[i]
        if 0 < i < len(times):
            t0, t1 = times[i - 1], times[i]
            if t1 - t0 <= 2.0 * self.max_age_s:
                return slerp(self._quats[i - 1], self._quats[i], (time_s - t0) / (t1 - t0))
        # the nearest sample, if near enough
        best = min(
            (j for j in (i - 1, i) if 0 <= j < len(times)), key=lambda j: abs(times[j] - time_s)
        )
        if abs(times[best] - time_s) <= self.max_age_s:
            return self._quats[best]
        return STALE
