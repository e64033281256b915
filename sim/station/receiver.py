"""The sans-IO station: every frame accounted for, the tracker's estimates kept, gaps marked."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Final

from mavtrack.mavlink import (
    TRACK_ESTIMATE,
    Codec,
    DecodeResult,
    Frame,
    RejectCounts,
    dialect,
)
from mavtrack.service.binding import (
    DEFAULT_REBIND_AFTER_S,
    Address,
    FixedAddress,
    SourceKey,
)
from mavtrack.service.heartbeat import heartbeat

from .estimate import StationEstimate, invalid_estimate
from .tables import (
    MAX_GAPS_PER_TARGET,
    MAX_SOURCES,
    MAX_TARGETS,
    STATION_GAPS_KEPT,
    Gap,
    SourceMessages,
    TargetState,
    keep_last,
)
from .trust import TrackerTrust

STATION_SYSTEM_ID: Final = 255  # a ground station, as QGroundControl and MAVProxy use
STATION_COMPONENT_ID: Final = 190  # MAV_COMP_ID_MISSIONPLANNER
DEFAULT_GAP_S: Final = 5.0  # of UAV time between consecutive estimates of a target
HEARTBEAT_INTERVAL_S: Final = 1.0


@dataclass(frozen=True, slots=True)
class Decision:
    """What the station did with one frame (principle 5: decisions are reported).

    ``outcome`` is ``"recorded"``, ``"duplicate"``, ``"message"`` (not an estimate: counted
    only), a refusal (``"not_tracker"``, ``"source_address_mismatch"``,
    ``"source_table_full"``, ``"targets_over_limit"``) or why the estimate is invalid
    (``"not_finite"``, ...).
    """

    from_tracker: bool  # the tracker's, from its address (see TrackerTrust.heard)
    outcome: str
    estimate: StationEstimate | None = None  # the estimate recorded
    gap: Gap | None = None  # the gap that estimate ended


@dataclass(frozen=True, slots=True)
class Received:
    """What one datagram gave: every decoded frame (for a tlog), and what was kept."""

    decoded: DecodeResult
    from_tracker: int  # frames of the tracker's, from its address: its sender may be answered
    estimates: tuple[StationEstimate, ...]  # recorded from this datagram, in order
    gaps: tuple[Gap, ...]  # the gaps they ended

    @property
    def frames(self) -> tuple[Frame, ...]:
        return self.decoded.frames


class Station:
    """The guidance station's receiver, sans-IO: datagrams in, records and counters kept.

    Only the tracker is believed (:class:`TrackerTrust`): its sources are ``trackers`` (each
    with a fixed address, or None: bound to the address of its first valid estimate) or,
    without any, the first source to send a valid MAVTRACK_TRACK_ESTIMATE. Only a frame of
    the tracker's from its address is ``from_tracker`` (may be answered); before a valid
    estimate, none is. Addresses are bound on the ``monotonic_s`` the caller passes;
    recorded input has no address and is not checked. Estimates from other sources or from
    another address are counted by reason and never recorded.

    Every table input can grow is bounded: ``max_targets`` targets (the estimates of further
    target ids are counted, not recorded), ``max_sources`` sources counted one by one (the
    rest summed under ``"other"``; the trackers' always on their own), the last ``max_gaps``
    gaps of each target (and ``STATION_GAPS_KEPT`` of all; every gap counted), the address
    binding (its own bound). What is left unbounded is the tracker's own record,
    ``estimates``, which scoring needs: one per measurement of at most ``max_targets`` targets.

    Every frame is accounted for: ``frames`` equals the sum of ``messages`` by type, and the
    MAVTRACK_TRACK_ESTIMATE count equals recorded + duplicates + invalid + refused estimates.
    """

    def __init__(
        self,
        *,
        gap_s: float = DEFAULT_GAP_S,
        codec: Codec | None = None,
        trackers: Mapping[SourceKey, FixedAddress | None] | None = None,
        rebind_after_s: float = DEFAULT_REBIND_AFTER_S,
        max_targets: int = MAX_TARGETS,
        max_sources: int = MAX_SOURCES,
        max_gaps: int = MAX_GAPS_PER_TARGET,
    ) -> None:
        if not gap_s > 0.0:
            raise ValueError(f"gap_s must be > 0, got {gap_s}")
        if max_targets < 1:
            raise ValueError(f"max_targets must be >= 1, got {max_targets}")
        if max_gaps < 0:
            raise ValueError(f"max_gaps must be >= 0, got {max_gaps}")
        self.gap_usec: Final = round(gap_s * 1e6)
        self.codec = codec if codec is not None else Codec(STATION_SYSTEM_ID, STATION_COMPONENT_ID)
        self.trust = TrackerTrust(trackers, rebind_after_s)
        self.max_targets = max_targets
        self.max_gaps = max_gaps
        self.estimates: list[StationEstimate] = []  # every kept estimate, in arrival order
        self.gaps: list[Gap] = []  # the last STATION_GAPS_KEPT gaps, all targets, as seen
        self.gaps_total = 0
        self.targets: dict[int, TargetState] = {}
        self.messages: Counter[str] = Counter()  # every frame by message type
        self.sources = SourceMessages(max_sources)  # every frame by source, then by type
        self.invalid_estimates: Counter[str] = Counter()
        self.refused_estimates: Counter[str] = Counter()  # not the tracker's, or over a bound
        self.datagrams = 0
        self.frames = 0
        self.rejected = RejectCounts()

    def receive(
        self,
        datagram: bytes,
        wall_time_usec: int,
        addr: Address | None = None,
        monotonic_s: float | None = None,
    ) -> Received:
        """Decode one datagram from ``addr`` (None: a recording) and handle its frames.

        ``monotonic_s`` is the station's monotonic clock, for the address binding; it is
        required with an ``addr``.
        """
        self.datagrams += 1
        result = self.codec.decode(datagram)
        self.rejected = self.rejected + result.rejected
        decisions = [self.handle(f, wall_time_usec, addr, monotonic_s) for f in result.frames]
        return Received(
            decoded=result,
            from_tracker=sum(d.from_tracker for d in decisions),
            estimates=tuple(d.estimate for d in decisions if d.estimate is not None),
            gaps=tuple(d.gap for d in decisions if d.gap is not None),
        )

    def handle(
        self,
        frame: Frame,
        wall_time_usec: int,
        addr: Address | None = None,
        monotonic_s: float | None = None,
    ) -> Decision:
        """Account for one decoded frame; keep it if it is a new, valid estimate of the
        tracker's."""
        if addr is not None and monotonic_s is None:
            raise ValueError("a frame with an address needs the station's monotonic_s")
        self.frames += 1
        self.messages[frame.name] += 1
        key = (frame.system_id, frame.component_id)
        now_s = monotonic_s or 0.0
        if frame.name == TRACK_ESTIMATE:
            decision = self._estimate(frame, key, wall_time_usec, addr, now_s)
        else:  # HEARTBEAT, ADSB_VEHICLE, ...: counted; never chooses or binds the tracker
            decision = Decision(self.trust.heard(key, addr, now_s), "message")
        # after the decision, which may have chosen the tracker: its source is always counted
        # on its own, whoever filled the table first
        self.sources.count(key, frame.name, own=key in self.trust.sources)
        return decision

    def _estimate(
        self,
        frame: Frame,
        key: SourceKey,
        wall_time_usec: int,
        addr: Address | None,
        now_s: float,
    ) -> Decision:
        reason = invalid_estimate(frame.message)
        refusal = self.trust.estimate_refusal(key, addr, now_s, valid=reason is None)
        if refusal is not None:
            self.refused_estimates[refusal] += 1
            return Decision(False, refusal)
        if reason is not None:
            self.invalid_estimates[reason] += 1
            return Decision(self.trust.heard(key, addr, now_s), reason)
        est = StationEstimate.from_message(
            frame.message, frame.system_id, frame.component_id, wall_time_usec
        )
        target = self.targets.get(est.target_id)
        if target is None:
            if len(self.targets) >= self.max_targets:
                self.refused_estimates["targets_over_limit"] += 1
                return Decision(True, "targets_over_limit")
            target = self.targets[est.target_id] = TargetState()
        if est.time_usec in target.seen_time_usec:
            target.duplicates += 1  # the first one is kept
            return Decision(True, "duplicate")
        target.seen_time_usec.add(est.time_usec)
        target.estimates += 1
        self.estimates.append(est)
        last = target.last_time_usec
        if last is not None and est.time_usec < last:
            target.out_of_order += 1  # kept for scoring; the live state stays at the latest
            return Decision(True, "recorded", est)
        gap = None
        if last is not None and est.time_usec - last > self.gap_usec:
            gap = Gap(est.target_id, last, est.time_usec, wall_time_usec)
            target.gaps_total += 1
            keep_last(target.gaps, gap, self.max_gaps)
            self.gaps_total += 1
            keep_last(self.gaps, gap, STATION_GAPS_KEPT)
        target.last_time_usec = est.time_usec
        target.last_status = est.status
        target.last_update_count = est.update_count
        return Decision(True, "recorded", est, gap)

    def heartbeat(self) -> bytes:
        """The station's HEARTBEAT (a GCS, no autopilot), encoded with the next sequence."""
        return self.codec.encode(heartbeat(dialect.MAV_TYPE_GCS))

    def counters(self) -> dict[str, Any]:
        """Every counter, JSON-ready (string keys); its size is bounded with the tables."""
        targets = sorted(self.targets.items())
        return {
            "datagrams": self.datagrams,
            "frames": self.frames,
            "rejected": asdict(self.rejected),
            "rejected_frames": self.rejected.frames,
            "messages": dict(sorted(self.messages.items())),
            "sources": self.sources.as_dict(),
            "tracker": self.trust.as_dict(),
            "estimates": len(self.estimates),
            "estimates_by_target": {str(t): s.estimates for t, s in targets},
            "duplicates": sum(s.duplicates for _, s in targets),
            "out_of_order": sum(s.out_of_order for _, s in targets),
            "invalid_estimates": dict(sorted(self.invalid_estimates.items())),
            "refused_estimates": dict(sorted(self.refused_estimates.items())),
            "gaps": self.gaps_total,
            "targets": {str(t): s.as_dict() for t, s in targets},
        }
