"""The tracker service's core, sans-IO: decoded MAVLink frames in, messages to send out.

decode (the codec, upstream) -> validate -> ownship interpolation -> per-target track ->
estimate messages. The live service and ``mavtrack replay`` both drive this one object with
the frames in the order they were received, which is why a replay gives the live numbers.

Every frame is accounted for, per source (system id, component id):
``received = fused + sum(rejected by reason) + sum(ignored by kind)``. Each UAV (system id) has
its own ownship history and its own tracks, keyed by the target id it reports (or, for the
standard inputs of :mod:`.standard_inputs`, by a key of their own). Time is the sender's:
coasting and loss are judged on the UAV's clock (its ownship fixes), never the wall's.
"""

from __future__ import annotations

import math
from collections import Counter, OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from mavtrack.attitude import Vec3, rotate
from mavtrack.config import TrackerConfig, ValidationConfig
from mavtrack.filter.measurement import Measurement, range_bearing_elevation, relative_position
from mavtrack.frames import LocalFrame
from mavtrack.mavlink import TARGET_MEASUREMENT, Frame, MeasurementFlags, Message
from mavtrack.ownship import OwnshipFix, OwnshipHistory, OwnshipRefusal
from mavtrack.ownship_timeline import (
    Accepted,
    NewTimeline,
    OwnshipTimeline,
    Refused,
    TimelineLimits,
)
from mavtrack.tracker import Track, TrackOutput

from .binding import Address, SourceBinding
from .counters import Event, SourceTable
from .decision import FrameDecision
from .estimates import Estimate, adsb_message, estimate_message, locate
from .pointing import BORESIGHT, Pointing
from .pointing_inputs import (
    ATTITUDE,
    DISTANCE_SENSOR,
    GIMBAL,
    LANDING_TARGET,
    POINTING_INPUTS,
    attitude_quat,
    gimbal_sample,
    landing_target,
    rangefinder_range,
)
from .sightings import geo_fix_position, line_of_sight_measurement
from .standard_inputs import (
    ADSB,
    RESERVED_TARGET_ID_BASE,
    STANDARD_INPUTS,
    GeoFix,
    adsb_fix,
    camera_fix,
    wire_target_id,
)
from .track_table import InputKey, TrackKey, TrackTables

OWNSHIP = "GLOBAL_POSITION_INT"
_USED = frozenset((OWNSHIP, TARGET_MEASUREMENT, *STANDARD_INPUTS, *POINTING_INPUTS))
_FUSED: Final = FrameDecision(fused=True)  # fused, nothing to send, no event: one shared
_MAX_SHARED: Final = 1024  # shared decisions kept per table (ignored kinds, rejection reasons)


@dataclass
class Vehicle:
    """One UAV (system id): its ownship timeline and the targets it reports."""

    timeline: OwnshipTimeline
    tracks: TrackTables
    pointing: Pointing
    last_heard_s: float | None = None  # the receiver's clock (None: no clock)
    newest_fix_heard_s: float | None = None  # when the newest ownship fix came, same clock
    # the last observer rotation worked out for this vehicle (see _observer_rotation): the
    # frame, the observer position's exact bits, the rotation (read-only)
    rotation_memo: tuple[LocalFrame, bytes, np.ndarray] | None = None

    @property
    def ownship(self) -> OwnshipHistory:
        return self.timeline.history


class TrackerPipeline:
    def __init__(self, cfg: TrackerConfig) -> None:
        self.cfg = cfg
        self.estimator = cfg.filter.estimator()
        origin = cfg.frame.origin
        self.frame: LocalFrame | None = (
            LocalFrame(origin.latitude_deg, origin.longitude_deg, origin.altitude_m)
            if origin is not None
            else None
        )
        self.allowed = cfg.sources.ids()
        # per system: a vehicle speaks through one link; its other components from the same
        self.binding = SourceBinding(
            cfg.sources.addresses(), cfg.sources.rebind_after_s, per_system=True
        )
        own, val = cfg.ownship, cfg.validation
        self.limits = TimelineLimits(
            restart_jump_s=val.restart_jump_s,
            max_step_ahead_s=own.max_step_ahead_s,
            position_tolerance_m=own.position_tolerance_m,
            max_acceleration_mps2=own.max_acceleration_mps2,
            confirm_s=own.confirm_s,
        )
        # in the order last heard (the least recently heard first), bounded
        self.vehicles: OrderedDict[int, Vehicle] = OrderedDict()
        self.sources = SourceTable(cfg.service.max_sources, keep=self.allowed)
        # what happened to tracks and vehicles beyond the per-frame accounting
        self.lifecycle: Counter[str] = Counter()
        self.estimates_sent = 0
        # the decisions that send nothing and cause no event, one per kind and shared (they
        # are immutable): an ignored or early-rejected frame allocates nothing of its own
        self._ignored_decisions: dict[str, FrameDecision] = {}
        self._rejected_decisions: dict[str, FrameDecision] = {}

    # -- accounting ------------------------------------------------------------------------

    def counters(self) -> dict[str, Any]:
        return {
            "sources": self.sources.as_dict(),
            "tracks": self.track_count,
            "vehicles": len(self.vehicles),
            "lifecycle": dict(sorted(self.lifecycle.items())),
            # the gimbals kept per vehicle are bounded: those pushed out by a newer one
            "gimbals_dropped": sum(v.pointing.gimbals_dropped for v in self.vehicles.values()),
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

    # -- the one entry point -----------------------------------------------------------------

    def handle(
        self, frame: Frame, address: Address | None = None, now_s: float | None = None
    ) -> FrameDecision:
        """Process one decoded frame; return what was decided: the messages to send
        (estimates), fused, rejected (why) or ignored (what), and the events it caused.

        ``address`` is where the frame came from (None for a recording) and ``now_s`` the
        receiver's monotonic clock (None where there is none): they bind each source to its
        address, make a new ownship timeline wait ``confirm_s`` of real time too, and say
        which vehicle has been silent long enough to make room for another.
        """
        key = (frame.system_id, frame.component_id)
        src = self.sources.get(key)
        src.received += 1
        if self.allowed and key not in self.allowed:
            src.ignored["source_not_allowed"] += 1
            return self._ignored_decision("source_not_allowed")
        refused = self.binding.check(key, address, 0.0 if now_s is None else now_s)
        if refused is not None:
            src.rejected[refused] += 1
            return self._rejected_decision(refused)
        name = frame.name
        ignored = self._ignored(key, name, frame)  # reads the message only if it must
        if ignored is not None:
            src.ignored[ignored] += 1
            return self._ignored_decision(ignored)
        events: list[Event] = []  # this frame's, returned with its decision
        try:
            if name == OWNSHIP:
                reason, estimates = self._ownship(key, frame.message, now_s, events)
            elif name == TARGET_MEASUREMENT:
                reason, estimates = self._measurement(key, frame.message, now_s, events)
            elif name in POINTING_INPUTS:
                reason, estimates = self._pointing(key, name, frame.message, now_s, events)
            else:
                reason, estimates = self._standard(key, name, frame.message, now_s, events)
        except Exception as exc:  # a bug must not take the service down: counted, reported
            reason, estimates = "internal_error", []
            detail = f"{type(exc).__name__}: {exc}"
            events.append(Event("internal_error", key, None, math.nan, detail))
        if reason is None:
            self.sources.fused(key, src, name)
        else:
            src.rejected[reason] += 1
        if not estimates:
            if not events:  # the common outcomes without estimates: a shared decision
                return _FUSED if reason is None else self._rejected_decision(reason)
            return FrameDecision(rejection=reason, fused=reason is None, events=tuple(events))
        out: list[Message] = []
        for e in estimates:
            try:
                track_estimate, adsb = estimate_message(e), adsb_message(e, self.cfg)
            except (ValueError, OverflowError, TypeError) as exc:
                self.lifecycle["estimate_build_errors"] += 1
                detail = f"{type(exc).__name__}: {exc}"
                events.append(Event("estimate_not_built", key, e.target_id, 0.0, detail))
                continue
            out.append(track_estimate)
            out.append(adsb)
            self.estimates_sent += 1
        return FrameDecision(
            messages=out,
            estimates=estimates,
            rejection=reason,
            fused=reason is None,
            events=tuple(events),
        )

    def _ignored_decision(self, kind: str) -> FrameDecision:
        return _shared(self._ignored_decisions, kind, ignored=kind)

    def _rejected_decision(self, reason: str) -> FrameDecision:
        return _shared(self._rejected_decisions, reason, rejection=reason)

    def _ignored(self, key: tuple[int, int], name: str, frame: Frame) -> str | None:
        """What a frame is, when it is nothing the tracker uses (counted as ignored). Only
        two types are judged by a field: the others' messages are never unpacked here."""
        if name in (OWNSHIP, ATTITUDE) and key[1] != self.cfg.ownship.component_id:
            # a gimbal's, a companion's: not the vehicle's own
            return "ownship_other_component" if name == OWNSHIP else "attitude_other_component"
        inputs = self.cfg.inputs
        if name == DISTANCE_SENSOR and int(frame.message.id) != inputs.gimbal_rangefinder_id:
            return "distance_sensor_not_on_gimbal"  # a fixed rangefinder: it ranges the ground
        if name == GIMBAL and (
            inputs.gimbal_component_id not in (None, key[1])
            or inputs.gimbal_device_id not in (None, int(frame.message.gimbal_device_id))
        ):
            return "gimbal_not_configured"  # another gimbal than the one named
        if name not in _USED:
            return name
        return None

    # -- vehicles ----------------------------------------------------------------------------

    def _vehicle(
        self, system_id: int, create: bool, now_s: float | None, events: list[Event]
    ) -> Vehicle | None:
        """The vehicle, heard now; a new one with ``create`` (None: the table is full)."""
        v = self.vehicles.get(system_id)
        if v is not None:
            self.vehicles.move_to_end(system_id)
            v.last_heard_s = now_s
            return v
        if not create:
            return None
        if len(self.vehicles) >= self.cfg.service.max_vehicles and not self._evict_vehicle(
            now_s, events
        ):
            return None
        own = self.cfg.ownship
        history = OwnshipHistory(own.max_fixes, own.max_gap_s, own.max_extrapolation_s)
        tracks = TrackTables(self.cfg.track.max_tracks_per_vehicle)
        pointing = self._pointing_state()
        timeline = OwnshipTimeline(history, self.limits)
        v = self.vehicles[system_id] = Vehicle(timeline, tracks, pointing)
        self.sources.vehicles.add((system_id, own.component_id))
        v.last_heard_s = now_s
        return v

    def _pointing_state(self) -> Pointing:
        cfg = self.cfg
        return Pointing(cfg.inputs, cfg.validation.restart_jump_s, cfg.ownship.component_id)

    def _evict_vehicle(self, now_s: float | None, events: list[Event]) -> bool:
        """Room for a new vehicle, if one may go: the least recently heard, once silent for
        ``track.lost_after_s`` (by then every track it had is lost); without a receiver clock,
        the least recently heard one without tracks. A flood of new system ids cannot push out
        a vehicle that is still talking."""
        silence_s = self.cfg.track.lost_after_s
        if now_s is None:
            victim = next((s for s, v in self.vehicles.items() if not len(v.tracks)), None)
        else:
            victim, oldest = next(iter(self.vehicles.items()))
            heard = oldest.last_heard_s
            if heard is not None and now_s - heard <= silence_s:
                victim = None
        if victim is None:
            return False
        v = self.vehicles.pop(victim)
        self.sources.vehicles.discard((victim, self.cfg.ownship.component_id))
        self.lifecycle["vehicles_evicted"] += 1
        self.lifecycle["tracks_evicted"] += len(v.tracks)
        events.append(Event("vehicle_evicted", (victim, 0), None, math.nan))
        return True

    # -- ownship ---------------------------------------------------------------------------

    def _ownship(
        self, key: tuple[int, int], m: Message, now_s: float | None, events: list[Event]
    ) -> tuple[str | None, list[Estimate]]:
        lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3  # degE7, degE7, mm
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return "ownship_position_invalid", []
        if self.frame is None:
            self.frame = LocalFrame(lat, lon, alt)  # the first fix ties the frame
        v = self._vehicle(key[0], create=True, now_s=now_s, events=events)
        if v is None:
            return "vehicle_table_full", []
        ned_mps = np.array([m.vx, m.vy, m.vz], dtype=np.float64) * 0.01  # cm/s
        decision = v.timeline.add(
            int(m.time_boot_ms),
            self.frame.to_enu(lat, lon, alt),
            self.frame.velocity_from_local_ned(lat, lon, ned_mps),
            now_s,
        )
        if isinstance(decision, Refused):
            return decision.reason, []
        if decision.fix.time_s == v.ownship.last_time_s:  # the newest: the standard inputs' time
            v.newest_fix_heard_s = now_s
        if isinstance(decision, NewTimeline):
            fix = decision.fix
            kind = "sender_restart" if decision.restart else "ownship_new_timeline"
            detail = f"clock from {decision.old_last_time_s:.3f}s to {fix.time_s:.3f}s"
            events.append(Event(kind, key, None, fix.time_s, detail))
            if decision.restart:  # another life of the sender: its targets start again
                v.pointing = self._pointing_state()  # and its attitudes (another clock)
                for track_key in v.tracks.clear():
                    target_id = wire_target_id(track_key)
                    events.append(Event("track_dropped", key, target_id, fix.time_s, "restart"))
            return None, self._age_tracks(key, v, fix, events)
        assert isinstance(decision, Accepted)
        return None, self._age_tracks(key, v, decision.fix, events)

    def _age_tracks(
        self, key: tuple[int, int], v: Vehicle, fix: OwnshipFix, events: list[Event]
    ) -> list[Estimate]:
        """Tracks not measured for a while: COASTING once, then LOST (and deleted)."""
        assert self.frame is not None
        life = self.cfg.track
        out: list[Estimate] = []
        for aged in v.tracks.age(fix.time_s, life.coast_after_s, life.lost_after_s):
            target_id = wire_target_id(aged.target_id)
            if aged.track.state is None:  # never got past its first measurement
                self.lifecycle["tracks_expired_initiating"] += 1
                events.append(Event("track_expired", key, target_id, fix.time_s))
                continue
            status = aged.status
            events.append(Event(f"track_{status.name.lower()}", key, target_id, fix.time_s))
            predicted = aged.track.predicted(fix.time_s, fix.position_enu_m, status)
            time_usec = round(fix.time_s * 1e6)
            observer = fix.position_enu_m
            simulated = aged.track.simulated
            out.append(
                locate(self.frame, target_id, time_usec, predicted, observer, aged.age_s, simulated)
            )
        return out

    # -- measurements ----------------------------------------------------------------------

    def _measurement(
        self, key: tuple[int, int], m: Message, now_s: float | None, events: list[Event]
    ) -> tuple[str | None, list[Estimate]]:
        reason = invalid_measurement(m, self.cfg.validation)
        if reason is not None:
            return reason, []
        time_s = m.time_usec * 1e-6
        v = self._vehicle(key[0], create=False, now_s=now_s, events=events)
        newest = v.ownship.last_time_s if v is not None else None
        if v is None or self.frame is None or newest is None:
            return OwnshipRefusal.NO_FIX.value, []
        if time_s > newest + self.cfg.validation.max_future_s:
            return "time_in_future", []
        own = v.ownship.at(time_s)
        if isinstance(own, OwnshipRefusal):
            return own.value, []
        frame = self.frame

        def measure() -> Measurement:
            rotation = self._observer_rotation(v, frame, own.position_enu_m)
            z = np.array([m.range_m, m.bearing_rad, m.elevation_rad], dtype=np.float64)
            r = measurement_noise_fast(m.range_sigma_m, m.bearing_sigma_rad, m.elevation_sigma_rad)
            return range_bearing_elevation(z, r, rotation)

        simulated = bool(int(m.flags) & _SIMULATED)  # the standard inputs: never
        return self._fuse(
            key, v, m.target_id, time_s, m.time_usec, own.position_enu_m, measure, events,
            simulated=simulated,
        )  # fmt: skip

    def _observer_rotation(
        self, v: Vehicle, frame: LocalFrame, observer_enu_m: np.ndarray
    ) -> np.ndarray:
        """C at the observer: the tracker's ENU into the observer's local ENU (the sensor's).

        Each vehicle keeps its last one (read-only): a sensor's measurements of one instant (a
        scan, a camera frame) share the observer's position, so its geodetic position and
        rotation are worked out once, however the vehicles' measurements interleave; the key
        is the position's exact bits, so a hit returns what the same computation would."""
        key = observer_enu_m.tobytes()
        memo = v.rotation_memo
        if memo is not None and memo[0] is frame and memo[1] == key:
            return memo[2]
        obs_lat, obs_lon, _ = frame.to_geodetic(observer_enu_m)
        rotation = frame.rotation_to_local(obs_lat, obs_lon)
        rotation.setflags(write=False)
        v.rotation_memo = (frame, key, rotation)
        return rotation

    def _standard(
        self,
        key: tuple[int, int],
        name: str,
        m: Message,
        now_s: float | None,
        events: list[Event],
    ) -> tuple[str | None, list[Estimate]]:
        """A standard input (CAMERA_TRACKING_GEO_STATUS, ADSB_VEHICLE): a geolocated fix
        minus the observer, through the position measurement model, at the time
        :meth:`_input_time` gives it (neither message carries a time; ADS-B's tslc is its
        fix's age)."""
        fix: GeoFix | str = (
            adsb_fix(m, key, self.cfg) if name == ADSB else camera_fix(m, key[1], self.cfg)
        )
        if isinstance(fix, str):
            return fix, []
        v = self._vehicle(key[0], create=False, now_s=now_s, events=events)
        time_s = self._input_time(v, None, fix.age_s, now_s)
        if isinstance(time_s, str):
            return time_s, []
        assert v is not None and self.frame is not None
        own = v.ownship.at(time_s)
        if isinstance(own, OwnshipRefusal):
            return own.value, []
        z, r = geo_fix_position(self.frame, fix, own.position_enu_m)
        if not float(np.linalg.norm(z)) <= self.cfg.validation.max_range_m:
            return "range_beyond_limit", []
        observer = own.position_enu_m
        return self._fuse(
            key, v, fix.key, time_s, round(time_s * 1e6), observer,
            lambda: relative_position(z, r), events,
        )  # fmt: skip

    def _pointing(
        self,
        key: tuple[int, int],
        name: str,
        m: Message,
        now_s: float | None,
        events: list[Event],
    ) -> tuple[str | None, list[Estimate]]:
        """ATTITUDE and a gimbal's attitude are kept (:class:`.pointing.Pointing`); a range
        (DISTANCE_SENSOR on the gimbal, LANDING_TARGET) is turned by the attitude of its time
        into a relative position. Times: ATTITUDE's, and a gimbal's or a rangefinder's sent by
        the autopilot (the ownship component), are on the vehicle's clock as sent; any other
        sender's clock is its own, so those, and LANDING_TARGET always (as ArduPilot takes it:
        its time_usec is often a companion computer's), are placed by :meth:`_input_time`."""
        v = self._vehicle(key[0], create=False, now_s=now_s, events=events)
        inputs = self.cfg.inputs
        own_clock = key[1] == self.cfg.ownship.component_id  # ATTITUDE is from no other
        sent_s = m.time_boot_ms * 1e-3 if own_clock and name != LANDING_TARGET else None
        time_s = self._input_time(v, sent_s, 0.0, now_s)
        if isinstance(time_s, str):
            return time_s, []
        assert v is not None
        if name == ATTITUDE:
            q = attitude_quat(m)
            return (q if isinstance(q, str) else v.pointing.add_body(time_s, q)), []
        if name == GIMBAL:
            sample = gimbal_sample(m, key[1])
            if isinstance(sample, str):
                return sample, []
            return v.pointing.add_gimbal(time_s, sample), []
        if name == DISTANCE_SENSOR:
            rng = rangefinder_range(m, inputs)
            assert rng is not None  # any other rangefinder is ignored before
            if isinstance(rng, str):
                return rng, []
            paired = v.pointing.gimbal_at(time_s)
            if isinstance(paired, str):
                return paired, []
            (comp, dev), q = paired
            track_key = InputKey("gimbal", (comp << 8) | dev)
            sight = (rotate(q, BORESIGHT), rng.value_m, rng.sigma_m, inputs.gimbal_angle_sigma_rad)
            return self._sighting(key, v, track_key, time_s, *sight, events)
        assert name == LANDING_TARGET
        target = landing_target(m, key[1], inputs)
        if isinstance(target, str):
            return target, []
        los = v.pointing.line_of_sight(target, time_s)
        if isinstance(los, str):
            return los, []
        direction, gimbal_sigma = los
        sigma = math.hypot(target.angle_sigma_rad, gimbal_sigma)
        rng = target.range
        sight = (direction, rng.value_m, rng.sigma_m, sigma)
        return self._sighting(key, v, target.key, time_s, *sight, events)

    def _input_time(
        self, v: Vehicle | None, sent_s: float | None, age_s: float, now_s: float | None
    ) -> float | str:
        """When an input held, on the vehicle's clock (that of its GLOBAL_POSITION_INT, which
        the tracks run on), or why that cannot be said.

        ``sent_s``: the time it carries, when on that clock (checked not ahead of the newest
        fix by more than ``validation.max_future_s``). Otherwise the newest ownship fix plus
        the receiver's time since that fix arrived (``now_s``; none in a recording without
        receive times: the newest fix's time), less the input's own ``age_s``: the vehicle
        sends both as it measures, over the same link, so the link's delay cancels. The
        newest fix heard more than ``inputs.max_fix_age_s`` ago leaves the vehicle's clock
        unknown: ``ownship_fix_stale``.
        """
        newest = v.ownship.last_time_s if v is not None else None
        if v is None or self.frame is None or newest is None:
            return OwnshipRefusal.NO_FIX.value
        if sent_s is not None:
            if sent_s > newest + self.cfg.validation.max_future_s:
                return "time_in_future"
            return sent_s
        since_fix_s = 0.0
        if now_s is not None and v.newest_fix_heard_s is not None:
            since_fix_s = max(0.0, now_s - v.newest_fix_heard_s)
        if since_fix_s > self.cfg.inputs.max_fix_age_s:
            return "ownship_fix_stale"
        return newest + since_fix_s - age_s

    def _sighting(
        self,
        key: tuple[int, int],
        v: Vehicle,
        track_key: TrackKey,
        time_s: float,
        direction_ned: Vec3,
        range_m: float,
        range_sigma_m: float,
        angle_sigma_rad: float,
        events: list[Event],
    ) -> tuple[str | None, list[Estimate]]:
        """A range along a line of sight (NED, the observer's) into its track."""
        assert self.frame is not None
        own = v.ownship.at(time_s)
        if isinstance(own, OwnshipRefusal):
            return own.value, []
        if not range_m <= self.cfg.validation.max_range_m:
            return "range_beyond_limit", []
        frame, observer = self.frame, own.position_enu_m

        def measure() -> Measurement:
            return line_of_sight_measurement(
                frame, observer, direction_ned, range_m, range_sigma_m, angle_sigma_rad
            )

        return self._fuse(key, v, track_key, time_s, round(time_s * 1e6), observer, measure, events)

    def _fuse(
        self,
        key: tuple[int, int],
        v: Vehicle,
        track_key: TrackKey,
        time_s: float,
        time_usec: int,
        observer_enu_m: np.ndarray,
        measure: Callable[[], Measurement],
        events: list[Event],
        simulated: bool = False,
    ) -> tuple[str | None, list[Estimate]]:
        """One measurement into its track (started if new), in time order; the estimate.
        ``simulated``: the measurement is flagged so; once one is taken into a track, the
        track and every estimate of it are (MeasurementFlags.SIMULATED)."""
        assert self.frame is not None
        target_id = wire_target_id(track_key)
        track = v.tracks.get(track_key)
        if track is None:
            track = Track(self.estimator)
            evicted = v.tracks.add(track_key, track)
            if evicted is not None:
                self.lifecycle["tracks_evicted"] += 1
                gone = wire_target_id(evicted[0])
                events.append(Event("track_evicted", key, gone, time_s, "table full"))
            events.append(Event("track_started", key, target_id, time_s))
        last = track.last_time_s
        if last is not None and time_s <= last:
            return ("duplicate" if time_s == last else "out_of_order"), []
        out: TrackOutput = track.process(time_s, measure(), observer_enu_m)
        track.simulated = track.simulated or (simulated and out.accepted)
        v.tracks.measured(track_key)
        if out.structure_changed:  # the VSIMM switched its maneuver model group
            kind = "maneuver_group_on" if out.maneuver else "maneuver_group_off"
            self.lifecycle[kind] += 1
            events.append(Event(kind, key, target_id, time_s))
        if not track.healthy():
            v.tracks.remove(track_key)
            events.append(Event("track_diverged", key, target_id, time_s, "covariance"))
            return "track_diverged", []
        estimate = locate(
            self.frame, target_id, time_usec, out, observer_enu_m, simulated=track.simulated
        )
        return ("outlier" if out.gated else None), [estimate]


def _shared(table: dict[str, FrameDecision], key: str, **fields: Any) -> FrameDecision:
    """The one decision of ``table`` for ``key`` (made on first use; at most _MAX_SHARED are
    kept, the rest made each time): an outcome that sends nothing need not be built per frame."""
    decision = table.get(key)
    if decision is None:
        decision = FrameDecision(**fields)
        if len(table) < _MAX_SHARED:
            table[key] = decision
    return decision


def invalid_measurement(m: Message, limits: ValidationConfig | None = None) -> str | None:
    """The first thing wrong with a measurement's values, or None.

    Beyond NaN and the plainly impossible, every field is bounded to what a sensor and the
    wire can carry (``limits``, the tracker's [validation]): a "no return" range of FLT_MAX,
    a sigma of 1e30 or of 1e-30 would otherwise reach the filter and overflow its estimate.
    """
    lim = limits if limits is not None else ValidationConfig()
    rng, brg, elev = m.range_m, m.bearing_rad, m.elevation_rad  # each field read once
    rng_s, brg_s, elev_s = m.range_sigma_m, m.bearing_sigma_rad, m.elevation_sigma_rad
    if m.target_id >= RESERVED_TARGET_ID_BASE:  # the standard inputs' tracks on the wire
        return "target_id_reserved"
    finite = math.isfinite
    if not (
        finite(rng) and finite(brg) and finite(elev)
        and finite(rng_s) and finite(brg_s) and finite(elev_s)
    ):  # fmt: skip
        return "not_finite"
    if rng <= 0.0:
        return "range_not_positive"
    if rng > lim.max_range_m:
        return "range_beyond_limit"
    if abs(brg) > _TWO_PI:
        return "bearing_out_of_range"
    if abs(elev) > _HALF_PI:
        return "elevation_out_of_range"
    if rng_s <= 0.0 or brg_s <= 0.0 or elev_s <= 0.0:  # all finite: min(sigmas) <= 0
        return "sigma_not_positive"
    min_angle = lim.min_angle_sigma_rad
    if rng_s < lim.min_range_sigma_m or brg_s < min_angle or elev_s < min_angle:
        return "sigma_below_sensor_limit"
    if rng_s > lim.max_range_m or brg_s > math.pi or elev_s > _HALF_PI:
        return "sigma_beyond_limit"
    return None


_TWO_PI: Final = 2.0 * math.pi
_HALF_PI: Final = math.pi / 2
_SIMULATED: Final = int(MeasurementFlags.SIMULATED)


def measurement_noise_fast(
    range_sigma_m: float, bearing_sigma_rad: float, elevation_sigma_rad: float
) -> np.ndarray:
    """:func:`mavtrack.filter.models.measurement_noise` (the reference), the same diagonal
    float64 R built from one nested tuple (``np.diag`` of a list costs three times as much);
    ``tests/service/test_hot_path_equal.py`` holds the two equal bit for bit."""
    return np.array(
        (
            (range_sigma_m**2, 0.0, 0.0),
            (0.0, bearing_sigma_rad**2, 0.0),
            (0.0, 0.0, elevation_sigma_rad**2),
        ),
        dtype=np.float64,
    )
