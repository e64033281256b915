"""The tracker service's core, sans-IO: decoded MAVLink frames in, messages to send out.

decode (the codec, upstream) -> validate -> ownship interpolation -> per-target track ->
estimate messages. The live service and ``mavtrack replay`` both drive this one object with
the frames in the order they were received, which is why a replay gives the live numbers.

Every frame is accounted for, per source (system id, component id):
``received = fused + sum(rejected by reason) + sum(ignored by kind)``. Each UAV (system id) has
its own ownship history and its own tracks, keyed by the target id it reports. Time is the
sender's: coasting and loss are judged on the UAV's clock (its ownship fixes), never the wall's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavtrack.config import TrackerConfig
from mavtrack.filter.models import measurement_noise
from mavtrack.frames import LocalFrame
from mavtrack.mavlink import TARGET_MEASUREMENT, Frame, Message
from mavtrack.ownship import OwnshipFix, OwnshipHistory, OwnshipRefusal
from mavtrack.tracker import Track, TrackOutput, TrackStatus

from .counters import Event, SourceCounters
from .estimates import Estimate, adsb_message, estimate_message, locate

OWNSHIP = "GLOBAL_POSITION_INT"


@dataclass
class Vehicle:
    """One UAV (system id): its ownship history and the targets it reports."""

    ownship: OwnshipHistory
    tracks: dict[int, Track] = field(default_factory=dict)


class TrackerPipeline:
    def __init__(self, cfg: TrackerConfig) -> None:
        self.cfg = cfg
        self.params = cfg.filter.params()
        self.imm = cfg.filter.imm_params() if cfg.filter.method == "imm" else None
        origin = cfg.frame.origin
        self.frame: LocalFrame | None = (
            LocalFrame(origin.latitude_deg, origin.longitude_deg, origin.altitude_m)
            if origin is not None
            else None
        )
        self.allowed = cfg.sources.ids()
        self.vehicles: dict[int, Vehicle] = {}
        self.sources: dict[tuple[int, int], SourceCounters] = {}
        self.estimates_sent = 0
        self.events: list[Event] = []  # drained by the caller, for its log
        self.last_rejection: str | None = None  # the reason for the last frame, if rejected
        self.last_estimates: list[Estimate] = []

    # -- accounting ------------------------------------------------------------------------

    def counters(self) -> dict[str, Any]:
        return {
            "sources": {f"{s}/{c}": v.as_dict() for (s, c), v in sorted(self.sources.items())},
            "tracks": self.track_count,
            "estimates_sent": self.estimates_sent,
        }

    def totals(self) -> dict[str, int]:
        srcs = self.sources.values()
        return {
            "received": sum(s.received for s in srcs),
            "fused": sum(s.fused for s in srcs),
            "rejected": sum(s.rejected.total() for s in srcs),
            "ignored": sum(s.ignored.total() for s in srcs),
        }

    @property
    def track_count(self) -> int:
        return sum(len(v.tracks) for v in self.vehicles.values())

    def drain_events(self) -> list[Event]:
        events, self.events = self.events, []
        return events

    # -- the one entry point -----------------------------------------------------------------

    def handle(self, frame: Frame) -> list[Message]:
        """Process one decoded frame; return the messages to send (estimates)."""
        key = (frame.system_id, frame.component_id)
        src = self.sources.setdefault(key, SourceCounters())
        src.received += 1
        self.last_rejection = None
        self.last_estimates = []
        if self.allowed and key not in self.allowed:
            src.ignored["source_not_allowed"] += 1
            return []
        name = frame.name
        if name == OWNSHIP:
            reason, estimates = self._ownship(key, frame.message)
        elif name == TARGET_MEASUREMENT:
            reason, estimates = self._measurement(key, frame.message)
        else:
            src.ignored[name] += 1
            return []
        if reason is None:
            src.fused += 1
        else:
            src.rejected[reason] += 1
            self.last_rejection = reason
        self.last_estimates = estimates
        self.estimates_sent += len(estimates)
        out: list[Message] = []
        for e in estimates:
            out += [estimate_message(e), adsb_message(e, self.cfg)]
        return out

    # -- ownship ---------------------------------------------------------------------------

    def _vehicle(self, system_id: int) -> Vehicle:
        v = self.vehicles.get(system_id)
        if v is None:
            own = self.cfg.ownship
            history = OwnshipHistory(own.max_fixes, own.max_gap_s, own.max_extrapolation_s)
            v = self.vehicles[system_id] = Vehicle(history)
        return v

    def _ownship(self, key: tuple[int, int], m: Message) -> tuple[str | None, list[Estimate]]:
        lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3  # degE7, degE7, mm
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return "ownship_position_invalid", []
        if self.frame is None:
            self.frame = LocalFrame(lat, lon, alt)  # the first fix ties the frame
        time_s = m.time_boot_ms * 1e-3
        v = self._vehicle(key[0])
        last = v.ownship.last_time_s
        if last is not None and time_s < last - self.cfg.validation.restart_jump_s:
            # the sender's clock jumped back: it restarted. Start its world again.
            self.events.append(
                Event("sender_restart", key, None, time_s, f"clock back from {last:.3f}s")
            )
            for target_id in v.tracks:
                self.events.append(Event("track_dropped", key, target_id, time_s, "restart"))
            v.ownship.clear()
            v.tracks.clear()
        ned_mps = np.array([m.vx, m.vy, m.vz], dtype=np.float64) * 0.01  # cm/s
        fix = OwnshipFix(
            time_s,
            self.frame.to_enu(lat, lon, alt),
            self.frame.velocity_from_local_ned(lat, lon, ned_mps),
        )
        rejection = v.ownship.add(fix)  # a late fix goes in its place (UDP reorders)
        if rejection is not None:
            return str(rejection), []
        return None, self._age_tracks(key, v, fix)

    def _age_tracks(self, key: tuple[int, int], v: Vehicle, fix: OwnshipFix) -> list[Estimate]:
        """Tracks not measured for a while: COASTING once, then LOST (and deleted)."""
        assert self.frame is not None
        life = self.cfg.track
        out: list[Estimate] = []
        for target_id, track in list(v.tracks.items()):
            last = track.last_time_s
            if last is None or track.state is None:
                continue
            age = fix.time_s - last
            if age > life.lost_after_s:
                status = TrackStatus.LOST
                del v.tracks[target_id]
            elif age > life.coast_after_s and track.status is TrackStatus.TRACKING:
                status = TrackStatus.COASTING
            else:
                continue
            self.events.append(Event(f"track_{status.name.lower()}", key, target_id, fix.time_s))
            predicted = track.predicted(fix.time_s, fix.position_enu_m, status)
            time_usec = round(fix.time_s * 1e6)
            out.append(locate(self.frame, target_id, time_usec, predicted, fix.position_enu_m, age))
        return out

    # -- measurements ----------------------------------------------------------------------

    def _measurement(self, key: tuple[int, int], m: Message) -> tuple[str | None, list[Estimate]]:
        reason = invalid_measurement(m)
        if reason is not None:
            return reason, []
        time_s = m.time_usec * 1e-6
        v = self._vehicle(key[0])
        newest = v.ownship.last_time_s
        if self.frame is None or newest is None:
            return OwnshipRefusal.NO_FIX.value, []
        if time_s > newest + self.cfg.validation.max_future_s:
            return "time_in_future", []
        own = v.ownship.at(time_s)
        if isinstance(own, OwnshipRefusal):
            return own.value, []
        track = v.tracks.get(m.target_id)
        if track is None:
            track = v.tracks[m.target_id] = Track(self.params, self.imm)
            self.events.append(Event("track_started", key, m.target_id, time_s))
        last = track.last_time_s
        if last is not None and time_s <= last:
            return ("duplicate" if time_s == last else "out_of_order"), []
        obs_lat, obs_lon, _ = self.frame.to_geodetic(own.position_enu_m)
        rotation = self.frame.rotation_to_local(obs_lat, obs_lon)
        z = np.array([m.range_m, m.bearing_rad, m.elevation_rad], dtype=np.float64)
        r = measurement_noise(m.range_sigma_m, m.bearing_sigma_rad, m.elevation_sigma_rad)
        out: TrackOutput = track.process(time_s, z, r, own.position_enu_m, rotation)
        if not track.healthy():
            del v.tracks[m.target_id]
            self.events.append(Event("track_diverged", key, m.target_id, time_s, "covariance"))
            return "track_diverged", []
        estimate = locate(self.frame, m.target_id, m.time_usec, out, own.position_enu_m)
        return ("outlier" if out.gated else None), [estimate]


def invalid_measurement(m: Message) -> str | None:
    """The first thing wrong with a measurement's values, or None."""
    values = (m.range_m, m.bearing_rad, m.elevation_rad)
    sigmas = (m.range_sigma_m, m.bearing_sigma_rad, m.elevation_sigma_rad)
    if not all(math.isfinite(v) for v in (*values, *sigmas)):
        return "not_finite"
    if m.range_m <= 0.0:
        return "range_not_positive"
    if abs(m.elevation_rad) > math.pi / 2:
        return "elevation_out_of_range"
    if min(sigmas) <= 0.0:
        return "sigma_not_positive"
    return None
