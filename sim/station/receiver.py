"""The sans-IO station: every estimate kept or counted, gaps marked, the live lines."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Final

import numpy as np

from mavtrack.mavlink import (
    TRACK_ESTIMATE,
    Codec,
    DecodeResult,
    Frame,
    Message,
    RejectCounts,
    TrackStatus,
    covariance_from_upper_triangle,
    dialect,
)
from mavtrack.service.binding import (
    DEFAULT_REBIND_AFTER_S,
    Address,
    FixedAddress,
    SourceBinding,
    SourceKey,
)
from mavtrack.service.heartbeat import heartbeat

STATION_SYSTEM_ID: Final = 255  # a ground station, as QGroundControl and MAVProxy use
STATION_COMPONENT_ID: Final = 190  # MAV_COMP_ID_MISSIONPLANNER
DEFAULT_GAP_S: Final = 5.0  # of UAV time between consecutive estimates of a target
HEARTBEAT_INTERVAL_S: Final = 1.0
DEG_E7: Final = 1e-7
# Bounds on what input can grow, each chosen on a stated principle:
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
_LAT_E7_MAX: Final = 900_000_000
_LON_E7_MAX: Final = 1_800_000_000


def status_name(status: int) -> str:
    """The MAVTRACK_TRACK_STATUS name, or ``UNKNOWN_<n>`` for a value outside the enum."""
    try:
        return TrackStatus(status).name
    except ValueError:
        return f"UNKNOWN_{status}"


# -- the record of one estimate ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class StationEstimate:
    """One MAVTRACK_TRACK_ESTIMATE as received: its wire fields and when it arrived.

    Velocity, speed and course are in the target's local ENU (at its lat/lon); the covariance
    is the tracker's, of ``[vx, vy, vz, Rx, Ry, Rz]`` in the tracker's ENU frame.
    """

    wall_time_usec: int  # the station's clock when the datagram arrived
    system_id: int  # the sender's MAVLink ids
    component_id: int
    time_usec: int  # the measurement time on the UAV's boot clock
    target_id: int
    lat_deg_e7: int  # WGS-84, degE7
    lon_deg_e7: int
    alt_m: float  # height above the WGS-84 ellipsoid
    vel_east_mps: float
    vel_north_mps: float
    vel_up_mps: float
    speed_mps: float  # horizontal
    course_rad: float  # clockwise from true north
    covariance: tuple[float, ...]  # 21 values, row-major upper triangle
    maneuver: bool
    nis: float
    window_statistic: float
    status: int  # MAVTRACK_TRACK_STATUS (kept as an int: an unknown value is not an error)
    update_count: int
    mode_probability: tuple[float, ...]  # 4 values

    @classmethod
    def from_message(
        cls, m: Message, system_id: int, component_id: int, wall_time_usec: int
    ) -> StationEstimate:
        return cls(
            wall_time_usec=wall_time_usec,
            system_id=system_id,
            component_id=component_id,
            time_usec=int(m.time_usec),
            target_id=int(m.target_id),
            lat_deg_e7=int(m.lat),
            lon_deg_e7=int(m.lon),
            alt_m=float(m.alt_m),
            vel_east_mps=float(m.vel_east_mps),
            vel_north_mps=float(m.vel_north_mps),
            vel_up_mps=float(m.vel_up_mps),
            speed_mps=float(m.speed_mps),
            course_rad=float(m.course_rad),
            covariance=tuple(float(v) for v in m.covariance),
            maneuver=bool(m.maneuver),
            nis=float(m.nis),
            window_statistic=float(m.window_statistic),
            status=int(m.status),
            update_count=int(m.update_count),
            mode_probability=tuple(float(v) for v in m.mode_probability),
        )

    @property
    def lat_deg(self) -> float:
        return self.lat_deg_e7 * DEG_E7

    @property
    def lon_deg(self) -> float:
        return self.lon_deg_e7 * DEG_E7

    @property
    def time_s(self) -> float:
        return self.time_usec * 1e-6

    @property
    def course_deg(self) -> float:
        return math.degrees(self.course_rad)

    @property
    def vel_local_enu_mps(self) -> tuple[float, float, float]:
        return (self.vel_east_mps, self.vel_north_mps, self.vel_up_mps)

    @property
    def status_name(self) -> str:
        return status_name(self.status)

    @property
    def state_sd(self) -> tuple[float, ...]:
        """The six standard deviations sqrt(diag P) (NaN where the variance is not >= 0)."""
        diag = np.diag(covariance_from_upper_triangle(self.covariance))
        return tuple(math.sqrt(v) if v >= 0.0 else math.nan for v in diag.tolist())


def _invalid_estimate(m: Message) -> str | None:
    """Why an estimate cannot be used (the station's one validation edge), or None."""
    if not (-_LAT_E7_MAX <= m.lat <= _LAT_E7_MAX and -_LON_E7_MAX <= m.lon <= _LON_E7_MAX):
        return "position_out_of_range"
    values = (m.alt_m, m.vel_east_mps, m.vel_north_mps, m.vel_up_mps)
    if not all(math.isfinite(v) for v in values):
        return "not_finite"
    return None


# -- the sans-IO station ---------------------------------------------------------------------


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


def _keep_last(items: list[Gap], item: Gap, limit: int) -> None:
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


@dataclass(frozen=True, slots=True)
class Decision:
    """What the station did with one frame (principle 5: decisions are reported).

    ``outcome`` is ``"recorded"``, ``"duplicate"``, ``"message"`` (not an estimate: counted
    only), a refusal (``"not_tracker"``, ``"source_address_mismatch"``,
    ``"targets_over_limit"``) or why the estimate is invalid (``"not_finite"``, ...).
    """

    from_tracker: bool  # its source may send estimates, at the address it is bound to
    outcome: str
    estimate: StationEstimate | None = None  # the estimate recorded
    gap: Gap | None = None  # the gap that estimate ended


@dataclass(frozen=True, slots=True)
class Received:
    """What one datagram gave: every decoded frame (for a tlog), and what was kept."""

    decoded: DecodeResult
    from_tracker: int  # frames from the tracker at its address: its sender may be answered
    estimates: tuple[StationEstimate, ...]  # recorded from this datagram, in order
    gaps: tuple[Gap, ...]  # the gaps they ended

    @property
    def frames(self) -> tuple[Frame, ...]:
        return self.decoded.frames


class Station:
    """The guidance station's receiver, sans-IO: datagrams in, records and counters kept.

    Only the tracker is believed. Its sources (system/component ids) are ``trackers`` (each
    with a fixed address, or None: bound to the address first heard from), or, without any,
    the first source to send a valid MAVTRACK_TRACK_ESTIMATE: until then every source is a
    candidate. A source is bound to its address by a :class:`SourceBinding` (on the
    ``monotonic_s`` the caller passes; recorded input has no address and is not checked).
    Estimates from other sources or from another address are counted by reason and never
    recorded. What only signing protects against: without ``trackers``, a stranger who sends
    an estimate before the tracker does is taken for it (with a key, its frames never decode).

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
        for name, value in (("max_targets", max_targets), ("max_sources", max_sources)):
            if value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")
        if max_gaps < 0:
            raise ValueError(f"max_gaps must be >= 0, got {max_gaps}")
        self.gap_usec: Final = round(gap_s * 1e6)
        self.codec = codec if codec is not None else Codec(STATION_SYSTEM_ID, STATION_COMPONENT_ID)
        trackers = dict(trackers or {})
        self.trackers: set[SourceKey] = set(trackers)  # empty: the first heard will be it
        self.trackers_configured: Final = bool(trackers)
        fixed = {key: addr for key, addr in trackers.items() if addr is not None}
        self.binding = SourceBinding(fixed, rebind_after_s=rebind_after_s)
        self.max_targets = max_targets
        self.max_sources = max_sources
        self.max_gaps = max_gaps
        self.estimates: list[StationEstimate] = []  # every kept estimate, in arrival order
        self.gaps: list[Gap] = []  # the last STATION_GAPS_KEPT gaps, all targets, as seen
        self.gaps_total = 0
        self.targets: dict[int, TargetState] = {}
        self.messages: Counter[str] = Counter()  # every frame by message type
        self.sources: dict[SourceKey, Counter[str]] = {}  # (system, component) -> type
        self.other_sources: Counter[str] = Counter()  # by type, beyond the first max_sources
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
        decision = self._decide(frame, wall_time_usec, addr, monotonic_s or 0.0)
        # after the decision, which may have chosen the tracker: its source is always counted
        # on its own, whoever filled the table first
        self._count_source((frame.system_id, frame.component_id), frame.name)
        return decision

    def _decide(
        self, frame: Frame, wall_time_usec: int, addr: Address | None, monotonic_s: float
    ) -> Decision:
        name = frame.name
        key = (frame.system_id, frame.component_id)
        refusal = self._source_refusal(key, addr, monotonic_s)
        from_tracker = refusal is None
        if name != TRACK_ESTIMATE:
            return Decision(from_tracker, "message")  # HEARTBEAT, ADSB_VEHICLE, ...: counted
        if refusal is not None:
            self.refused_estimates[refusal] += 1
            return Decision(from_tracker, refusal)
        reason = _invalid_estimate(frame.message)
        if reason is not None:
            self.invalid_estimates[reason] += 1
            return Decision(from_tracker, reason)
        if not self.trackers:
            self.trackers.add(key)  # the first source heard with a valid estimate
        est = StationEstimate.from_message(
            frame.message, frame.system_id, frame.component_id, wall_time_usec
        )
        target = self.targets.get(est.target_id)
        if target is None:
            if len(self.targets) >= self.max_targets:
                self.refused_estimates["targets_over_limit"] += 1
                return Decision(from_tracker, "targets_over_limit")
            target = self.targets[est.target_id] = TargetState()
        if est.time_usec in target.seen_time_usec:
            target.duplicates += 1  # the first one is kept
            return Decision(from_tracker, "duplicate")
        target.seen_time_usec.add(est.time_usec)
        target.estimates += 1
        self.estimates.append(est)
        last = target.last_time_usec
        if last is not None and est.time_usec < last:
            target.out_of_order += 1  # kept for scoring; the live state stays at the latest
            return Decision(from_tracker, "recorded", est)
        gap = None
        if last is not None and est.time_usec - last > self.gap_usec:
            gap = Gap(est.target_id, last, est.time_usec, wall_time_usec)
            target.gaps_total += 1
            _keep_last(target.gaps, gap, self.max_gaps)
            self.gaps_total += 1
            _keep_last(self.gaps, gap, STATION_GAPS_KEPT)
        target.last_time_usec = est.time_usec
        target.last_status = est.status
        target.last_update_count = est.update_count
        return Decision(from_tracker, "recorded", est, gap)

    def _count_source(self, key: SourceKey, name: str) -> None:
        counts = self.sources.get(key)
        if counts is None:
            if len(self.sources) >= self.max_sources and key not in self.trackers:
                self.other_sources[name] += 1
                return
            counts = self.sources[key] = Counter()
        counts[name] += 1

    def _source_refusal(self, key: SourceKey, addr: Address | None, now_s: float) -> str | None:
        """Why ``key`` at ``addr`` is not (a candidate for) the tracker, or None."""
        if self.trackers and key not in self.trackers:
            return "not_tracker"
        return self.binding.check(key, addr, now_s)  # the tracker's ids from another address?

    def heartbeat(self) -> bytes:
        """The station's HEARTBEAT (a GCS, no autopilot), encoded with the next sequence."""
        return self.codec.encode(heartbeat(dialect.MAV_TYPE_GCS))

    def counters(self) -> dict[str, Any]:
        """Every counter, JSON-ready (string keys); its size is bounded with the tables."""
        targets = sorted(self.targets.items())
        sources = {
            f"{s}/{c}": dict(sorted(n.items())) for (s, c), n in sorted(self.sources.items())
        }
        if self.other_sources:
            sources[OTHER_SOURCES] = dict(sorted(self.other_sources.items()))
        return {
            "datagrams": self.datagrams,
            "frames": self.frames,
            "rejected": asdict(self.rejected),
            "rejected_frames": self.rejected.frames,
            "messages": dict(sorted(self.messages.items())),
            "sources": sources,
            "tracker": {
                "sources": [f"{s}/{c}" for s, c in sorted(self.trackers)],
                "chosen": "configured" if self.trackers_configured else "first_heard",
                "rebinds": self.binding.rebinds,
            },
            "estimates": len(self.estimates),
            "estimates_by_target": {str(t): s.estimates for t, s in targets},
            "duplicates": sum(s.duplicates for _, s in targets),
            "out_of_order": sum(s.out_of_order for _, s in targets),
            "invalid_estimates": dict(sorted(self.invalid_estimates.items())),
            "refused_estimates": dict(sorted(self.refused_estimates.items())),
            "gaps": self.gaps_total,
            "targets": {str(t): s.as_dict() for t, s in targets},
        }


# -- the live display --------------------------------------------------------------------------


def format_estimate(est: StationEstimate) -> str:
    """One line of the live track."""
    return (
        f"target {est.target_id} {est.status_name} t={est.time_s:.1f}s "
        f"lat={est.lat_deg:.5f} lon={est.lon_deg:.5f} speed={est.speed_mps:.1f}m/s "
        f"course={est.course_deg:.1f}deg maneuver={int(est.maneuver)} nis={est.nis:.1f}"
    )


def format_gap(gap: Gap) -> str:
    return (
        f"target {gap.target_id} GAP of {gap.duration_s:.1f}s: no estimate between "
        f"t={gap.start_time_usec * 1e-6:.1f}s and t={gap.end_time_usec * 1e-6:.1f}s"
    )
