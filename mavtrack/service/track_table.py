"""One vehicle's tracks: bounded in number, aged in time without walking the idle ones.

Tracks are kept in two queues in the order they were last measured: the live ones (tracking or
initiating) and the coasting ones. Aging at a fix looks only at the fronts of the queues, the
stalest, and stops at the first one young enough, so the work per fix is the number of tracks
that change state plus one, whatever the number of idle tracks. (The order is that of the
measurements' arrival, which is their time order per track and very nearly across tracks: a
track measured a little out of order across targets ages at most that little late.)

Every track ages out, initiating ones included: a track that never got past its first
measurement is deleted ``lost_after_s`` after it (with no estimate: it has no velocity to
predict with). At ``max_tracks`` the stalest track makes room for a new one (evicted, counted).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass

from mavtrack.tracker import Track, TrackStatus


@dataclass(frozen=True)
class Aged:
    """A track that changed state at a fix: COASTING (kept) or LOST (deleted)."""

    target_id: int
    track: Track
    status: TrackStatus
    age_s: float


class TrackTable:
    def __init__(self, max_tracks: int) -> None:
        if max_tracks < 1:
            raise ValueError(f"max_tracks must be >= 1, got {max_tracks}")
        self.max_tracks = max_tracks
        self._live: OrderedDict[int, Track] = OrderedDict()
        self._coasting: OrderedDict[int, Track] = OrderedDict()

    def __len__(self) -> int:
        return len(self._live) + len(self._coasting)

    def __contains__(self, target_id: int) -> bool:
        return target_id in self._live or target_id in self._coasting

    def __iter__(self) -> Iterator[int]:
        return iter(self.ids())

    def ids(self) -> list[int]:
        return sorted([*self._live, *self._coasting])

    def get(self, target_id: int) -> Track | None:
        track = self._live.get(target_id)
        return track if track is not None else self._coasting.get(target_id)

    def add(self, target_id: int, track: Track) -> tuple[int, Track] | None:
        """Keep a new track; returns the stalest one if it had to make room for it."""
        evicted = None
        if len(self) >= self.max_tracks:
            queue = self._coasting if self._coasting else self._live
            evicted = queue.popitem(last=False)
        self._live[target_id] = track
        return evicted

    def measured(self, target_id: int) -> None:
        """A measurement reached the track: it is the freshest now."""
        track = self._coasting.pop(target_id, None)
        if track is not None:
            self._live[target_id] = track
        else:
            self._live.move_to_end(target_id)

    def remove(self, target_id: int) -> None:
        self._live.pop(target_id, None)
        self._coasting.pop(target_id, None)

    def clear(self) -> list[int]:
        ids = self.ids()
        self._live.clear()
        self._coasting.clear()
        return ids

    def age(self, now_s: float, coast_after_s: float, lost_after_s: float) -> list[Aged]:
        """Tracks not measured for ``coast_after_s`` coast; for ``lost_after_s``, are lost."""
        out: list[Aged] = []
        while self._live:
            target_id, track = next(iter(self._live.items()))
            age = now_s - _last_time(track, now_s)
            if not age > coast_after_s:
                break
            self._coasting[target_id] = self._live.pop(target_id)
            if track.state is not None and track.status is TrackStatus.TRACKING:
                out.append(Aged(target_id, track, TrackStatus.COASTING, age))
        while self._coasting:
            target_id, track = next(iter(self._coasting.items()))
            age = now_s - _last_time(track, now_s)
            if not age > lost_after_s:
                break
            del self._coasting[target_id]
            out.append(Aged(target_id, track, TrackStatus.LOST, age))
        return out


def _last_time(track: Track, now_s: float) -> float:
    last = track.last_time_s
    return now_s if last is None else last
