"""The station's bounded tables: per target (its gaps among them) and per source.

Every table input can grow is bounded, each bound chosen on a stated principle. What is left
unbounded is the tracker's own record (:attr:`Station.estimates`), which scoring needs.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Any, Final

from mavtrack.service.binding import SourceKey

from .estimate import status_name

# one UAV's sensor tracks a handful of targets; 256 is far beyond one tracker's picture, and at
# most ~1.3 KB of counters each (with MAX_GAPS_PER_TARGET gaps) keeps the JSON line < 400 KB.
MAX_TARGETS: Final = 256
# one vehicle's MAVLink network is a few components (autopilot, companion computer, tracker,
# camera, ground stations); 32 leaves room for several vehicles. Each source's counter holds
# at most one entry per message type of the dialect; the rest are summed under "other".
MAX_SOURCES: Final = 32
OTHER_SOURCES: Final = "other"
# a gap is a tracker restart or a lost link, a few in a run: the last 8 of a target show the
# recent ones (every one is counted), the last 64 of all for whoever watches the station.
MAX_GAPS_PER_TARGET: Final = 8
STATION_GAPS_KEPT: Final = 64


@dataclass(frozen=True, slots=True)
class Gap:
    """Consecutive estimates of a target more than the gap apart in UAV time."""

    target_id: int
    start_time_usec: int  # the last estimate before the gap
    end_time_usec: int  # the first estimate after it
    wall_time_usec: int  # when the station saw the end of the gap

    @property
    def duration_s(self) -> float:
        return (self.end_time_usec - self.start_time_usec) * 1e-6

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "duration_s": self.duration_s}


def format_gap(gap: Gap) -> str:
    """The live line of a gap."""
    return (
        f"target {gap.target_id} GAP of {gap.duration_s:.1f}s: no estimate between "
        f"t={gap.start_time_usec * 1e-6:.1f}s and t={gap.end_time_usec * 1e-6:.1f}s"
    )


def keep_last(items: list[Gap], item: Gap, limit: int) -> None:
    """Append ``item``, dropping the oldest beyond ``limit``."""
    items.append(item)
    if len(items) > limit:
        del items[0]


@dataclass
class TargetState:
    """What the station knows of one target."""

    estimates: int = 0  # kept (duplicates excluded, out-of-order included)
    duplicates: int = 0
    out_of_order: int = 0
    last_time_usec: int | None = None  # the latest time_usec seen in order
    last_status: int | None = None  # of that estimate
    last_update_count: int | None = None
    gaps: list[Gap] = field(default_factory=list)  # the last MAX_GAPS_PER_TARGET
    gaps_total: int = 0
    seen_time_usec: set[int] = field(default_factory=set, repr=False)

    def as_dict(self) -> dict[str, Any]:
        return {
            "estimates": self.estimates,
            "duplicates": self.duplicates,
            "out_of_order": self.out_of_order,
            "last_time_usec": self.last_time_usec,
            "status": None if self.last_status is None else status_name(self.last_status),
            "update_count": self.last_update_count,
            "gaps_total": self.gaps_total,
            "gaps": [g.as_dict() for g in self.gaps],
        }


class SourceMessages:
    """Frames by message type per source (system, component), in bounded room: the first
    ``max_sources`` sources heard on their own, the rest summed under ``"other"``; a source
    counted with ``own=True`` (a tracker's) always gets its own entry, whoever came first.

    Every frame is counted once: the sum over every entry and "other" is the frames counted.
    """

    def __init__(self, max_sources: int) -> None:
        if max_sources < 1:
            raise ValueError(f"max_sources must be >= 1, got {max_sources}")
        self.max_sources = max_sources
        self._own: dict[SourceKey, Counter[str]] = {}
        self.other: Counter[str] = Counter()  # by type, beyond the first max_sources

    def count(self, key: SourceKey, name: str, *, own: bool = False) -> None:
        counts = self._own.get(key)
        if counts is None:
            if len(self._own) >= self.max_sources and not own:
                self.other[name] += 1
                return
            counts = self._own[key] = Counter()
        counts[name] += 1

    def as_dict(self) -> dict[str, dict[str, int]]:
        out = {f"{s}/{c}": dict(sorted(n.items())) for (s, c), n in sorted(self._own.items())}
        if self.other:
            out[OTHER_SOURCES] = dict(sorted(self.other.items()))
        return out
