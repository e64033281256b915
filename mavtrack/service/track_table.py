"""One vehicle's tracks: bounded in number, aged in time without walking the idle ones.

Tracks are kept in three queues, each in the order its tracks were last measured: those still
initiating (one measurement so far), the tracking ones and the coasting ones. Aging at a fix
looks only at the fronts of the queues, the stalest, and stops at the first one young enough,
so the work per fix is the number of tracks that change state plus one, whatever the number of
idle tracks. (The order is that of the measurements' arrival, which is their time order per
track and very nearly across tracks. A measurement is at most ``max_extrapolation_s`` past the
newest ownship fix, so a track at the front can hold up the aging of those behind it by about
that much; one measured with an old time, behind younger ones, ages late by its own lateness.)

Every track ages out, initiating ones included: a track that never got past its first
measurement is deleted ``lost_after_s`` after it (with no estimate: it has no velocity to
predict with). At ``max_tracks`` a new track is given room by evicting (counted) the stalest
coasting track, else the stalest initiating one, else the stalest tracking one.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

from mavtrack.tracker import Track, TrackStatus


class InputKey(NamedTuple):
    """A track fed by a standard input: its namespace ("camera", "adsb") and its id there.

    A key space of its own: it never equals a MAVTRACK_TARGET_MEASUREMENT track's key (that
    message's ``target_id``, a plain int), whatever the numbers.
    """

    kind: str
    ident: int


TrackKey = int | InputKey


def _order(key: TrackKey) -> tuple[int, str, int]:
    """The project's target ids first, in order, then each standard input's."""
    return (0, "", key) if isinstance(key, int) else (1, key.kind, key.ident)


@dataclass(frozen=True)
class Aged:
    """A track that changed state at a fix: COASTING (kept) or LOST (deleted)."""

    target_id: TrackKey
    track: Track
    status: TrackStatus
    age_s: float


class TrackTable:
    def __init__(self, max_tracks: int) -> None:
        if max_tracks < 1:
            raise ValueError(f"max_tracks must be >= 1, got {max_tracks}")
        self.max_tracks = max_tracks
        # three queues, each in the order its tracks were last measured (stalest first)
        self._initiating: OrderedDict[TrackKey, Track] = OrderedDict()  # one measurement so far
        self._live: OrderedDict[TrackKey, Track] = OrderedDict()
        self._coasting: OrderedDict[TrackKey, Track] = OrderedDict()

    def _queues(self) -> tuple[OrderedDict[TrackKey, Track], ...]:
        return (self._coasting, self._initiating, self._live)  # the order of eviction

    def __len__(self) -> int:
        return sum(len(q) for q in self._queues())

    def __contains__(self, target_id: object) -> bool:
        return any(target_id in q for q in self._queues())

    def __iter__(self) -> Iterator[TrackKey]:
        return iter(self.ids())

    def ids(self) -> list[TrackKey]:
        return sorted((t for q in self._queues() for t in q), key=_order)

    def get(self, target_id: TrackKey) -> Track | None:
        track = self._live.get(target_id)  # most are (a key is in one queue at most)
        if track is not None:
            return track
        for q in (self._coasting, self._initiating):
            track = q.get(target_id)
            if track is not None:
                return track
        return None

    def add(self, target_id: TrackKey, track: Track) -> tuple[TrackKey, Track] | None:
        """Keep a new track; returns the one evicted to make room for it, if any: the stalest
        coasting track, else the stalest initiating one (a false alarm, most likely), else
        the stalest tracking one."""
        evicted = None
        if len(self) >= self.max_tracks:
            queue = next(q for q in self._queues() if q)
            evicted = queue.popitem(last=False)
        self._initiating[target_id] = track
        return evicted

    def measured(self, target_id: TrackKey) -> None:
        """A measurement reached the track: it is the freshest of its queue now."""
        live = self._live
        track = live.get(target_id)
        if track is not None and track.state is not None:  # the common case: freshest now
            live.move_to_end(target_id)
            return
        track = self.get(target_id)
        if track is None:
            return
        self.remove(target_id)
        (self._initiating if track.state is None else self._live)[target_id] = track

    def remove(self, target_id: TrackKey) -> None:
        for q in self._queues():
            q.pop(target_id, None)

    def clear(self) -> list[TrackKey]:
        ids = self.ids()
        for q in self._queues():
            q.clear()
        return ids

    def age(self, now_s: float, coast_after_s: float, lost_after_s: float) -> list[Aged]:
        """Tracks not measured for ``coast_after_s`` coast; for ``lost_after_s``, are lost.

        A track still initiating is lost (with no estimate) after ``lost_after_s`` too.
        """
        out: list[Aged] = []
        while self._live:
            target_id, track = next(iter(self._live.items()))
            age = now_s - _last_time(track, now_s)
            if not age > coast_after_s:
                break
            self._coasting[target_id] = self._live.pop(target_id)
            if track.status is TrackStatus.TRACKING:
                out.append(Aged(target_id, track, TrackStatus.COASTING, age))
        for queue in (self._coasting, self._initiating):
            while queue:
                target_id, track = next(iter(queue.items()))
                age = now_s - _last_time(track, now_s)
                if not age > lost_after_s:
                    break
                del queue[target_id]
                out.append(Aged(target_id, track, TrackStatus.LOST, age))
        return out


def _last_time(track: Track, now_s: float) -> float:
    last = track.last_time_s
    return now_s if last is None else last


class TrackTables:
    """One vehicle's tracks, a :class:`TrackTable` per key space: the project's target ids,
    and each standard input's (``InputKey.kind``), each bounded by ``max_tracks`` alone.

    A flood in one key space (spoofed ADS-B addresses cost a software radio and no more)
    evicts only tracks of its own space: it cannot push out the tracks of the vehicle's own
    sensor, nor those of another input.
    """

    def __init__(self, max_tracks: int) -> None:
        if max_tracks < 1:
            raise ValueError(f"max_tracks must be >= 1, got {max_tracks}")
        self.max_tracks = max_tracks
        self._tables: dict[str, TrackTable] = {}

    @staticmethod
    def _space(target_id: TrackKey) -> str:
        return "" if isinstance(target_id, int) else target_id.kind

    def _table(self, target_id: TrackKey) -> TrackTable | None:
        return self._tables.get(self._space(target_id))

    def __len__(self) -> int:
        return sum(len(t) for t in self._tables.values())

    def __contains__(self, target_id: object) -> bool:
        return isinstance(target_id, int | InputKey) and target_id in (self._table(target_id) or ())

    def __iter__(self) -> Iterator[TrackKey]:
        return iter(self.ids())

    def ids(self) -> list[TrackKey]:
        return sorted((k for t in self._tables.values() for k in t.ids()), key=_order)

    def get(self, target_id: TrackKey) -> Track | None:
        # _table, written out (once per measurement)
        table = self._tables.get("" if isinstance(target_id, int) else target_id.kind)
        return None if table is None else table.get(target_id)

    def add(self, target_id: TrackKey, track: Track) -> tuple[TrackKey, Track] | None:
        """As :meth:`TrackTable.add`, within the new track's key space."""
        space = self._space(target_id)
        table = self._tables.get(space)
        if table is None:
            table = self._tables[space] = TrackTable(self.max_tracks)
        return table.add(target_id, track)

    def measured(self, target_id: TrackKey) -> None:
        table = self._tables.get("" if isinstance(target_id, int) else target_id.kind)
        if table is not None:
            table.measured(target_id)

    def remove(self, target_id: TrackKey) -> None:
        table = self._table(target_id)
        if table is not None:
            table.remove(target_id)

    def clear(self) -> list[TrackKey]:
        ids = self.ids()
        self._tables.clear()
        return ids

    def age(self, now_s: float, coast_after_s: float, lost_after_s: float) -> list[Aged]:
        """Each key space's :meth:`TrackTable.age`, the project's first."""
        return [
            aged
            for space in sorted(self._tables)
            for aged in self._tables[space].age(now_s, coast_after_s, lost_after_s)
        ]
