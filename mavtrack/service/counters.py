"""Per-source accounting: every frame is fused, rejected (with a reason) or ignored."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Final


@dataclass
class SourceCounters:
    received: int = 0
    fused: int = 0
    fused_by: Counter[str] = field(default_factory=Counter)  # by message: fused == the sum
    rejected: Counter[str] = field(default_factory=Counter)
    ignored: Counter[str] = field(default_factory=Counter)
    last_fused_seq: int = field(default=0, repr=False)  # for SourceTable's choice of room

    def reconciles(self) -> bool:
        """received = fused + rejected (all reasons) + ignored (all kinds)."""
        return self.received == self.fused + self.rejected.total() + self.ignored.total()

    def as_dict(self) -> dict[str, Any]:
        return {
            "received": self.received,
            "fused": self.fused,
            "fused_by": dict(sorted(self.fused_by.items())),
            "rejected": dict(sorted(self.rejected.items())),
            "ignored": dict(sorted(self.ignored.items())),
        }


@dataclass(frozen=True)
class Event:
    """Something that happened to a track or a source, worth a log line."""

    kind: str  # e.g. "track_started", "track_coasting", "track_lost", "sender_restart"
    source: tuple[int, int]
    target_id: int | None
    time_s: float  # on the sender's clock
    detail: str = ""

    def __str__(self) -> str:
        who = f"target {self.target_id}" if self.target_id is not None else "source"
        src = f"{self.source[0]}/{self.source[1]}"
        return f"{self.kind}: {who} from {src} at t={self.time_s:.3f}s {self.detail}".rstrip()


OTHER: Final = "other"


class SourceTable:
    """Per-source counters in bounded room: the first ``max_sources`` heard on their own, the
    rest summed as "other" (so 65,536 forged ids cost one entry, not 65,536).

    A source in "other" that gets a frame fused takes a place of its own: the own entry fused
    least recently is folded into "other" to make room, never one in ``keep`` nor a vehicle's
    own source (``vehicles``, kept by the pipeline while the vehicle is: at most
    ``service.max_vehicles`` of them), so a flood from the vehicle's other components cannot
    fold the autopilot's counters away.
    Every frame stays counted exactly once: ``received = fused + rejected + ignored`` holds for
    every entry and for "other".
    """

    def __init__(self, max_sources: int, keep: frozenset[tuple[int, int]] = frozenset()) -> None:
        if max_sources < 1:
            raise ValueError(f"max_sources must be >= 1, got {max_sources}")
        self.max_sources = max_sources
        self.keep = keep  # always their own entry (the allowlist)
        self.vehicles: set[tuple[int, int]] = set()  # and the vehicles' own (their ownship)
        self._own: dict[tuple[int, int], SourceCounters] = {}
        self.other = SourceCounters()
        self._fused_seq = 0

    def __getitem__(self, key: tuple[int, int]) -> SourceCounters:
        """A source's own entry (KeyError if it has none: never heard, or in "other")."""
        return self._own[key]

    def __contains__(self, key: object) -> bool:
        return key in self._own

    def __len__(self) -> int:
        return len(self._own)

    def get(self, key: tuple[int, int]) -> SourceCounters:
        own = self._own.get(key)
        if own is not None:
            return own
        if len(self._own) < self.max_sources or key in self.keep or key in self.vehicles:
            own = self._own[key] = SourceCounters()
            return own
        return self.other

    def fused(self, key: tuple[int, int], src: SourceCounters, name: str = "") -> None:
        """Count a fused frame of ``key`` (counted as received in ``src``). A source in "other"
        takes the place of the own entry fused least recently (folded into "other"), so that
        the sources feeding the tracker now are the ones counted on their own."""
        self._fused_seq += 1
        src.fused += 1
        src.fused_by[name] += 1
        src.last_fused_seq = self._fused_seq
        if src is not self.other:
            return
        victims = [k for k in self._own if k not in self.keep and k not in self.vehicles]
        if not victims:
            return
        victim = min(victims, key=lambda k: self._own[k].last_fused_seq)
        _fold(self.other, self._own.pop(victim))
        self.other.received -= 1
        self.other.fused -= 1
        self.other.fused_by[name] -= 1
        self.other.fused_by += Counter()  # drops a count gone to 0
        self._own[key] = SourceCounters(
            received=1, fused=1, fused_by=Counter({name: 1}), last_fused_seq=self._fused_seq
        )

    def values(self) -> list[SourceCounters]:
        return [*self._own.values(), self.other]

    def as_dict(self) -> dict[str, Any]:
        out = {f"{s}/{c}": v.as_dict() for (s, c), v in sorted(self._own.items())}
        if self.other.received:
            out[OTHER] = self.other.as_dict()
        return out


def _fold(into: SourceCounters, counters: SourceCounters) -> None:
    into.received += counters.received
    into.fused += counters.fused
    into.fused_by.update(counters.fused_by)
    into.rejected.update(counters.rejected)
    into.ignored.update(counters.ignored)
