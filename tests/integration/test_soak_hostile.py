"""Issue #11's soak: the live system (sim -> serve -> station, three processes) on a link that
carries, at the same time and in bounded numbers, everything the issue lists.

The UAV (``mavtrack sim``, scenario 2 shortened, 10x) sends through a tap (a relay in this
process: the UAV's own path, one address) to ``mavtrack serve``, whose estimates go to
``mavtrack station --truth``. While it flies:

- on the UAV's own path (the tap): finite but huge measurements (range 1e22, FLT_MAX, sigmas
  1e30; of target 1 and of new targets), byte-for-byte stale copies of the UAV's own fixes
  and measurements a minute and more old, one fix stamped 3 hours ahead, a 10 km GPS jump for
  3 s (the tap moves the UAV's fixes), and 20,460 fresh target ids packed 1,364 to a datagram
  (one such datagram every 10 s of the UAV's clock);
- also on the UAV's path, the standard inputs, each frame valid unless said (positions within
  200 m of where the UAV's newest measurement puts the real target; landing targets 300 m
  below the UAV): ADSB_VEHICLE from the autopilot (1/1) of 20,000 fresh ICAO addresses, 160 a
  second from 25 s to 150 s, every 8th again the second after (2,500: past initiation), and
  one a second of the tracker's own ICAO block (125, refused); from 248 of the UAV's
  components (1/2 .. 1/250 but 1/154, each heard first, at 20 s, by a HEARTBEAT), in bursts:
  CAMERA_TRACKING_GEO_STATUS of 1,984 fresh (component, camera_device_id) keys in 4 bursts of
  496, and 100 cameras not ACTIVE (refused); GIMBAL_DEVICE_ATTITUDE_STATUS of 2,976
  (component, gimbal_device_id) pairs in 3 bursts, every 16th failing (refused), and 248
  ground rangefinders (DISTANCE_SENSOR, ignored); LANDING_TARGET of 1,984 fresh (component,
  target_num) keys in 4 bursts of 496, the first two before any ATTITUDE (refused,
  ``vehicle_no_attitude``), the last two each after the autopilot's ATTITUDE;
- from a stranger's port: a HEARTBEAT of each of the 65,536 system/component ids (1/1 among
  them), the UAV's own ids 1/1 (measurements of target 1 half a second after the real ones,
  20 m long; a phantom target 99; fixes 1 km off), 200 junk datagrams;
- from a second component of the UAV's system (1/154, another port): GLOBAL_POSITION_INT of
  the UAV's position on its own boot clock (booted 10 minutes earlier);
- to the station, from the stranger with the tracker's ids 1/191: an estimate of target 0, an
  estimate of target 1 for every measurement time still to come (ahead of the real ones), and
  estimates of 50,000 target ids.

It must hold up: the real target's estimates at the station for >= 95% of its measurements,
and right (not blinded) on the straight leg; the tracker's memory flat and the fresh keys'
tracks aged out; its log and counters bounded; every datagram and frame accounted for; the
standard inputs' fresh keys started tracks in their own key spaces (>= 95%; ADS-B but about
the GPS jump, when the tracker has no fix to place them by; none for the LANDING_TARGETs
without ATTITUDE), ``tracks_evicted`` at least the evictions the floods force (each key space
holds 256), each refused kind counted under its name, no internal error; serve and station
exit 0 on SIGTERM and SIGINT. Every wait has a deadline; all checks are
reported, then asserted together.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import itertools
import math
import os
import random
import signal
import socket
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtrack import geodesy
from mavtrack.config import TrackerConfig
from mavtrack.mavlink import TARGET_MEASUREMENT, TRACK_ESTIMATE_ID, Codec, TlogReader, dialect
from mavtrack.mavlink.codec import packet_length
from tests.integration import hostile
from tests.integration.procs import TRACKER_IDS, Group, Proc, read_truth

SPEED = 10.0
DURATION_S = 200.0  # procs.SHORT: scenario 2 cut to 200 s, the turn at 150 s
STRAIGHT_S = (20.0, 150.0)  # where the track must be right: converged, before the turn
HOSTILE_FROM_S = 20.0
JUMP_S = (100.0, 103.0)
JUMP_NORTH_M = 10_000.0
FRESH_IDS_DATAGRAMS = 15  # x 1,364 frames: 20,460 fresh target ids, one datagram every 10 s
LAST_FRESH_S = 20.0 + 10.0 * (FRESH_IDS_DATAGRAMS - 1)
MAX_TRACKS_AT_END = 10
STATION_FORGED_IDS = 50_000
MEMORY_GROWTH_MB = 20.0  # VmRSS sampled through the soak, and VmHWM, over the short run's
MAX_LINE_BYTES = 1 << 20  # the counters line, on stderr and at exit
MAX_STDERR_BYTES = 1 << 20  # 20,460 track events, one line each, are more
DELIVERED = 0.95
HEARTBEAT_ID = 0
RIGHT = 0.90  # of the straight-leg measurement times: an estimate within the bounds below
POSITION_ERR_M = 500.0
SPEED_ERR_MPS = 10.0
# the standard inputs, on the UAV's path (the tap: system 1, the UAV's address), about the target
DEFAULTS = TrackerConfig()  # serve's configuration
MAX_TRACKS = DEFAULTS.track.max_tracks_per_vehicle  # per key space
LOST_AFTER_S = DEFAULTS.track.lost_after_s  # no track ages out sooner after its last measurement
ADSB_FIRST_ICAO = 0x100000  # fresh ICAO addresses from here
ADSB_OWN_ICAO = DEFAULTS.service.adsb_icao_base  # the tracker's own block on: refused
ADSB_ICAOS = 20_000
ADSB_FROM_S = 25.3
ADSB_EVENTS = 125  # one a second: 160 new addresses, every 8th of the second before again
ADSB_PER_EVENT = ADSB_ICAOS // ADSB_EVENTS
ADSB_TWICE_EVERY = 8
ADSB_WINDOW = 6  # seconds of addresses whose tracks all start within < LOST_AFTER_S
ADSB_BLOCK = 0xFE000000  # an ADS-B track's MAVTRACK_TRACK_ESTIMATE id: | ICAO
# the UAV's components the camera, gimbal and landing-target floods come from, each heard first
# (a HEARTBEAT) before the stranger's forged ids fill the binding table; not 1/154, which
# speaks from a port of its own here (the second component's fixes)
COMPONENTS = [c for c in range(2, 251) if c != 154]
COMPONENTS_HEARD_S = 20.3
CAMERA_AT_S = (35.5, 65.5, 95.5, 125.5)  # each: 2 fresh camera_device_ids x 248 components
CAMERA_INACTIVE_EVERY = 10  # and every 10th component one more, not ACTIVE: refused
CAMERA_BLOCK = 0xFF000000  # | component << 8 | camera_device_id
GIMBAL_AT_S = (45.5, 85.5, 135.5)  # each: 4 gimbal_device_ids x 248 components
GIMBAL_FAILING_EVERY = 16  # every 16th with a failure flag: refused
LANDING_AT_S = (55.5, 75.5, 115.5, 145.5)  # each: 2 fresh target_nums x 248 components
LANDING_WITH_ATTITUDE = 2  # the first 2 before any ATTITUDE (refused), the rest after one
LANDING_BLOCK = 0xFF020000  # | component << 8 | target_num
LAST_FLOOD_S = max(LAST_FRESH_S, ADSB_FROM_S + ADSB_EVENTS, *CAMERA_AT_S, *LANDING_AT_S)


def adsb_new(k: int) -> range:
    """The fresh ICAO addresses of the ADS-B flood's second ``k``."""
    if not 0 <= k < ADSB_EVENTS:
        return range(0)
    first = ADSB_FIRST_ICAO + k * ADSB_PER_EVENT
    return range(first, first + ADSB_PER_EVENT)


def adsb_twice(k: int) -> range:
    """Those of second ``k`` sent again the second after: past initiation."""
    return adsb_new(k)[::ADSB_TWICE_EVERY]


def adsb_in_jump(k: int) -> bool:
    """Whether second ``k``'s addresses (or their repeats, a second later) are placed in time
    about the GPS jump, by the last fix before it: refused, many of them."""
    return JUMP_S[0] - 1.0 <= ADSB_FROM_S + k < JUMP_S[1] + 1.0


def fresh_keys(k: int) -> list[tuple[int, int]]:
    """(component, id) of burst ``k`` of the camera or landing-target flood: 2 fresh ids."""
    return [(c, i) for i in (2 * k, 2 * k + 1) for c in COMPONENTS]


class Tap:
    """The UAV's path to the tracker: forwards each datagram of the sim from one socket (moving
    the fixes of the GPS jump), records the sim's frames, and sends hostile datagrams on the
    same path (:meth:`inject`). Counts every datagram it sent to the tracker."""

    def __init__(self, target_port: int) -> None:
        self.target = ("127.0.0.1", target_port)
        self.uav = Codec(1, 1)  # re-encodes the moved fixes with the UAV's ids
        self.down = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.down.bind(("127.0.0.1", 0))
        self.down.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.down.settimeout(0.1)
        self.port: int = self.down.getsockname()[1]
        self.up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.up.bind(("127.0.0.1", 0))
        self.up.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        self.sent = 0
        self.fixes: list[tuple[float, bytes]] = []  # the sim's, as it sent them
        self.measurements: list[tuple[float, bytes]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def sim_time_s(self) -> float:
        return self.fixes[-1][0] if self.fixes else -1.0

    def inject(self, datagrams: list[bytes]) -> None:
        with self._lock:
            for d in datagrams:
                self.up.sendto(d, self.target)
                self.sent += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.down.recvfrom(65536)
            except TimeoutError:
                continue
            name, t = hostile.name_of(data), hostile.time_s_of(data)
            if name == hostile.OWNSHIP and t is not None:
                self.fixes.append((t, data))
                if JUMP_S[0] <= t < JUMP_S[1]:
                    data = hostile.gps_jump(data, JUMP_NORTH_M, codec=self.uav)
            elif name == TARGET_MEASUREMENT and t is not None:
                self.measurements.append((t, data))
            self.inject([data])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.down.close()
        self.up.close()


@dataclass
class Event:
    at_s: float  # sim time at which it is due
    what: str
    action: Callable[[], object]
    done: bool = False


@dataclass
class Hostile:
    """Everything sent besides the UAV's own stream, scheduled on the UAV's clock."""

    tap: Tap
    serve_port: int
    station_port: int
    stranger: hostile.Stranger = field(default_factory=hostile.Stranger)
    component: hostile.Stranger = field(default_factory=hostile.Stranger)
    events: list[Event] = field(default_factory=list)
    fixes_followed: int = 0
    measurements_followed: int = 0
    log: list[tuple[float, str]] = field(default_factory=list)  # (sim time, what) sent
    uav: Codec = field(default_factory=lambda: Codec(1, 1))  # on the UAV's path, its ids
    other: Codec = field(default_factory=lambda: Codec(1, 154))  # the second component
    # the UAV's other components, on its path: cameras, gimbals, companions
    components: dict[int, Codec] = field(
        default_factory=lambda: {c: Codec(1, c) for c in COMPONENTS}
    )
    flood: Counter[str] = field(default_factory=Counter)  # frames of the standard inputs sent

    def __post_init__(self) -> None:
        rng = random.Random(11)
        forger = Codec(1, 191)
        e = self.events
        # to the station, with the tracker's ids, once the real tracker has been heard
        e.append(Event(20.6, "station: target 0", lambda: self._station(
            [hostile.forged_estimate(forger, 20_500_000, 0)])))  # fmt: skip
        ahead = hostile.forged_estimates_ahead(
            forger, range(31_000_000, 201_000_000, 1_000_000), 1, lat_deg=hostile.ORIGIN[0] + 0.09
        )
        e.append(Event(30.0, "station: target 1 ahead", lambda: self._station(ahead)))
        many = hostile.pack(hostile.forged_target_ids(forger, 25_000_000, 1000, STATION_FORGED_IDS))
        for k, datagram in enumerate(many):  # one per second of sim time
            e.append(Event(25.0 + k, "station: forged ids", self._sender(self._station, datagram)))
        # from the stranger: every id, once, in a burst of packed HEARTBEATs
        ids = hostile.pack(hostile.forged_heartbeats(hostile.all_ids()))
        e.append(Event(30.0, "65,536 forged ids", lambda: self._serve(ids)))
        for k in range(20):
            junk = hostile.junk(rng, 10)
            e.append(Event(22.0 + 8 * k, "junk", self._sender(self._serve, *junk)))
        # on the UAV's path
        e.append(Event(50.6, "fix 3 h ahead", lambda: self.tap.inject(
            [hostile.hours_ahead(self.tap.fixes[-1][1])])))  # fmt: skip
        for k in range(26):
            e.append(Event(70.0 + 5 * k, "stale copies", self._stale))
        for k in range(FRESH_IDS_DATAGRAMS):
            e.append(Event(20.0 + 10 * k, "fresh target ids", functools.partial(self._fresh, k)))
        e.append(Event(170.6, "extreme measurements", self._extreme))
        # the standard inputs on the UAV's path: fresh keys of every key space
        e.append(Event(COMPONENTS_HEARD_S, "the UAV's components heard", self._components))
        for k in range(ADSB_EVENTS + 1):  # the last: the last second's addresses again
            e.append(Event(ADSB_FROM_S + k, "ADS-B addresses", functools.partial(self._adsb, k)))
        for k, at in enumerate(CAMERA_AT_S):
            e.append(Event(at, "camera tracks", functools.partial(self._cameras, k)))
        for k, at in enumerate(GIMBAL_AT_S):
            e.append(Event(at, "gimbals", functools.partial(self._gimbals, k)))
        for k, at in enumerate(LANDING_AT_S):
            e.append(Event(at, "landing targets", functools.partial(self._landing, k)))
        e.sort(key=lambda ev: ev.at_s)

    def _sender(self, send: Callable[[list[bytes]], object], *data: bytes) -> Callable[[], object]:
        return lambda: send(list(data))

    def _serve(self, data: list[bytes]) -> None:
        self.stranger.send(data, self.serve_port)

    def _station(self, data: list[bytes]) -> None:
        self.stranger.send(data, self.station_port)

    def _stale(self) -> None:
        now = self.tap.sim_time_s
        fixes = [raw for t, raw in self.tap.fixes if t <= now - 60.0]
        meas = [raw for t, raw in self.tap.measurements if t <= now - 60.0]
        self.tap.inject(fixes[-1:] + meas[-1:])

    def _fresh(self, k: int) -> None:
        last = self.tap.measurements[-1][1]
        frames = hostile.fresh_copies(last, 10_000 + 1_364 * k, 1_364, self.uav)
        self.tap.inject(hostile.pack(frames))

    def _extreme(self) -> None:
        last = self.tap.measurements[-1][1]
        data = [hostile.extreme_copy(last, "range_1e22", dt_s=0.5)]
        for i, kind in enumerate(hostile.EXTREMES):
            data.append(hostile.restamp(last, target_id=9001 + i, **hostile.EXTREMES[kind]))
        self.tap.inject(data)

    def _target(self) -> hostile.Geodetic:
        """Where the UAV's newest measurement puts the real target (from the fix before it)."""
        t, raw = self.tap.measurements[-1]
        fix = next((r for s, r in reversed(self.tap.fixes) if s <= t), self.tap.fixes[-1][1])
        return hostile.target_geodetic(fix, raw)

    def _components(self) -> None:
        """A HEARTBEAT of each of the UAV's components, on its path: bound to its address."""
        beat = hostile.heartbeat_message(dialect.MAV_TYPE_CAMERA)
        self.tap.inject(hostile.pack([self.components[c].encode(beat) for c in COMPONENTS]))

    def _adsb(self, k: int) -> None:
        """Second ``k`` of the ADS-B flood, from the autopilot (1/1), about the target: the
        second before's every 8th address again, 160 new ones, one of the tracker's own."""
        where = self._target()
        again, new = adsb_twice(k - 1), adsb_new(k)
        frames = [
            hostile.adsb_vehicle(self.uav, icao, hostile.about(where, icao))
            for icao in (*again, *new)
        ]
        self.flood["ADSB_VEHICLE again"] += len(again)
        self.flood["ADSB_VEHICLE"] += len(new)
        if new:
            frames.append(hostile.adsb_vehicle(self.uav, ADSB_OWN_ICAO + k, where))
            self.flood["ADSB_VEHICLE own block"] += 1
        self.tap.inject(hostile.pack(frames))

    def _cameras(self, k: int) -> None:
        """Burst ``k`` of CAMERA_TRACKING_GEO_STATUS: 2 fresh cameras on each component, about
        the target, and on every 10th one a camera not tracking (not ACTIVE)."""
        where = self._target()
        frames = [
            hostile.camera_geo_status(self.components[c], d, hostile.about(where, c * 256 + d))
            for c, d in fresh_keys(k)
        ]
        inactive = [
            hostile.camera_geo_status(self.components[c], 200 + k, where, tracking_status=0)
            for c in COMPONENTS[::CAMERA_INACTIVE_EVERY]
        ]
        self.flood["CAMERA_TRACKING_GEO_STATUS"] += len(frames)
        self.flood["CAMERA_TRACKING_GEO_STATUS not active"] += len(inactive)
        self.tap.inject(hostile.pack(frames + inactive))

    def _gimbals(self, k: int) -> None:
        """Burst ``k`` of GIMBAL_DEVICE_ATTITUDE_STATUS: 4 fresh gimbal_device_ids on each
        component, every 16th failing; the first burst with a ground rangefinder on each."""
        ms = round(self.tap.sim_time_s * 1000)
        pairs = [(c, d) for c in COMPONENTS for d in range(1 + 4 * k, 5 + 4 * k)]
        failing = {"failure_flags": dialect.GIMBAL_DEVICE_ERROR_FLAGS_MOTOR_ERROR}
        frames = [
            hostile.gimbal_status(
                self.components[c], d, ms, **(failing if i % GIMBAL_FAILING_EVERY == 0 else {})
            )
            for i, (c, d) in enumerate(pairs)
        ]
        n_failing = len(range(0, len(pairs), GIMBAL_FAILING_EVERY))
        self.flood["GIMBAL_DEVICE_ATTITUDE_STATUS"] += len(frames) - n_failing
        self.flood["GIMBAL_DEVICE_ATTITUDE_STATUS failing"] += n_failing
        if k == 0:
            frames += [hostile.ground_rangefinder(self.components[c], ms) for c in COMPONENTS]
            self.flood["DISTANCE_SENSOR"] += len(COMPONENTS)
        self.tap.inject(hostile.pack(frames))

    def _landing(self, k: int) -> None:
        """Burst ``k`` of LANDING_TARGET: 2 fresh target_nums on each component; from burst
        LANDING_WITH_ATTITUDE on, after the autopilot's ATTITUDE about the newest fix."""
        frames = []
        if k >= LANDING_WITH_ATTITUDE:
            ms = round(self.tap.sim_time_s * 1000)
            frames += [hostile.attitude(self.uav, ms - 100), hostile.attitude(self.uav, ms + 100)]
            self.flood["ATTITUDE"] += 2
        targets = [hostile.landing_target(self.components[c], n) for c, n in fresh_keys(k)]
        kind = "LANDING_TARGET" if k >= LANDING_WITH_ATTITUDE else "LANDING_TARGET, no ATTITUDE"
        self.flood[kind] += len(targets)
        self.tap.inject(hostile.pack(frames + targets))

    def follow(self) -> None:
        """Per new fix of the UAV: the second component's; per new measurement in [40, 70) s:
        the stranger's 1/1 copies (biased, a phantom target) and a fix 1 km off."""
        for t, raw in self.tap.fixes[self.fixes_followed :]:
            self.fixes_followed += 1
            if t >= HOSTILE_FROM_S:
                self.component.send(
                    [hostile.other_component_fix(raw, self.other, 600_000)], self.serve_port
                )
            if 40.0 <= t < 45.0:
                self._serve([hostile.restamp(raw, dt_ms=100, north_m=1000.0)])
        for t, raw in self.tap.measurements[self.measurements_followed :]:
            self.measurements_followed += 1
            if 40.0 <= t < 70.0:
                m = hostile.decode_one(raw)
                assert m is not None
                biased = hostile.restamp(raw, dt_ms=500, range_m=m.range_m + 20.0)
                phantom = hostile.restamp(raw, dt_ms=500, target_id=99)
                self._serve([biased, phantom])

    def step(self) -> None:
        now = self.tap.sim_time_s
        if now >= HOSTILE_FROM_S:
            self.follow()
        for ev in self.events:
            if not ev.done and ev.at_s <= now:
                ev.done = True
                ev.action()
                self.log.append((now, ev.what))

    def summary(self) -> str:
        kinds: dict[str, list[float]] = {}
        for t, what in self.log:
            kinds.setdefault(what, []).append(t)
        lines = [f"{w}: {len(ts)} x, t={ts[0]:.1f}..{ts[-1]:.1f} s" for w, ts in kinds.items()]
        lines.append(f"standard inputs on the UAV's path: {dict(self.flood)}")
        lines.append(f"to serve: stranger {self.stranger.sent.get(self.serve_port, 0)}, "
                     f"1/154 {self.component.sent.get(self.serve_port, 0)} datagrams; to the "
                     f"station: {self.stranger.sent.get(self.station_port, 0)}")  # fmt: skip
        return "\n".join(lines)

    @property
    def sent_to_serve(self) -> int:
        return self.stranger.sent.get(self.serve_port, 0) + self.component.sent.get(
            self.serve_port, 0
        )

    def close(self) -> None:
        self.stranger.close()
        self.component.close()


def wait_until(cond: Callable[[], Any], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.02)
    return False


def csv_rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def has_estimate(path: Path, target_id: int, time_usec: int) -> bool:
    """Whether the station's CSV has a row of ``target_id`` at ``time_usec`` in its last 1 MB
    (where the end of the run is: the whole file can hold some 100,000 rows)."""
    if not path.exists():
        return False
    with path.open("rb") as f:
        f.seek(max(0, path.stat().st_size - (1 << 20)))
        tail = f.read().decode(errors="replace").splitlines()[1:]
    want = (str(time_usec), str(target_id))
    return any(tuple(line.split(",")[1:3]) == want for line in tail)


def end_marker(k: int) -> Any:
    """A HEARTBEAT of the UAV's like no other (its custom_mode), to find in the tracker's tlog."""
    m = hostile.heartbeat_message(dialect.MAV_TYPE_FIXED_WING)
    m.custom_mode = 0x5EED0000 + k
    return m


def logged(path: Path, raw: bytes) -> bool:
    """Whether the tlog holds this packet (as a record: what the tracker received)."""
    return path.exists() and raw in path.read_bytes()


def records(path: Path) -> Iterator[tuple[int, bytes]]:
    """(timestamp_usec, raw packet) of each whole record of a tlog, without decoding."""
    data = path.read_bytes() if path.exists() else b""
    i = 0
    while i + 11 <= len(data):
        n = packet_length(data[i + 8 : i + 11])
        if n is None or i + 8 + n > len(data):
            break
        yield int.from_bytes(data[i : i + 8], "big"), data[i + 8 : i + 8 + n]
        i += 8 + n


def header(raw: bytes) -> tuple[tuple[int, int], int]:
    """A MAVLink 2 packet's (system, component) and message id, from its header."""
    return (raw[5], raw[6]), int.from_bytes(raw[7:10], "little")


@dataclass
class Checks:
    items: list[tuple[str, bool, str]] = field(default_factory=list)

    def add(self, name: str, ok: bool, detail: str) -> None:
        self.items.append((name, bool(ok), detail if len(detail) <= 400 else detail[:400] + "..."))

    def report(self) -> str:
        return "\n".join(f"[{'ok' if ok else 'FAIL'}] {n}: {d}" for n, ok, d in self.items)

    @property
    def failed(self) -> list[str]:
        return [n for n, ok, _ in self.items if not ok]


def accounting(c: dict[str, Any] | None, sent: int, checks: Checks) -> None:
    if c is None:
        checks.add("accounting", False, "serve printed no final counters")
        return
    bad = {}
    for src, v in c["sources"].items():
        total = v["fused"] + sum(v["rejected"].values()) + sum(v["ignored"].values())
        if v["received"] != total:
            bad[src] = (v["received"], total)
    checks.add(
        "per source: received = fused + rejected + ignored",
        not bad,
        f"{len(c['sources'])} sources, {len(bad)} off: {dict(itertools.islice(bad.items(), 5))}",
    )
    link = c["links"]["in"]
    kernel = link["datagrams_dropped_kernel"]
    overflow = link["datagrams_dropped_overflow"]
    ok = kernel is not None and link["datagrams_received"] + kernel == sent
    ok = ok and c["datagrams"] + overflow + kernel == sent
    checks.add(
        "datagrams: sent by all = received + kernel-dropped + overflow",
        ok,
        f"sent {sent}, link received {link['datagrams_received']}, processed {c['datagrams']}, "
        f"kernel-dropped {kernel}, overflow {overflow}",
    )


Sent = tuple[int, int, int, int, int]  # an estimate: target_id, time_usec, lat, lon, update_count


def tracker_estimates(serve_tlog: Path) -> list[Sent]:
    """Every MAVTRACK_TRACK_ESTIMATE the tracker sent (its tlog), decoded once."""
    out = []
    for _, raw in records(serve_tlog):
        if header(raw) != (TRACKER_IDS, TRACK_ESTIMATE_ID):
            continue
        m = hostile.decode_one(raw)
        if m is not None:
            out.append((m.target_id, int(m.time_usec), m.lat, m.lon, m.update_count))
    return out


def real_estimates(sent: list[Sent]) -> dict[int, set[tuple[int, int, int]]]:
    """What the tracker sent for target 1: time_usec -> {(lat, lon, update_count)}."""
    out: dict[int, set[tuple[int, int, int]]] = {}
    for target_id, time_usec, lat, lon, n in sent:
        if target_id == 1:
            out.setdefault(time_usec, set()).add((lat, lon, n))
    return out


def delivered_rows(tmp_path: Path, estimates: list[Sent]) -> dict[int, dict[str, str]]:
    """The station's kept rows of target 1 that are the tracker's own, by time_usec."""
    sent = real_estimates(estimates)
    out = {}
    for r in csv_rows(tmp_path / "station.csv"):
        if r["target_id"] != "1":
            continue
        t = int(r["time_usec"])
        key = (round(float(r["lat_deg"]) * 1e7), round(float(r["lon_deg"]) * 1e7))
        if any(
            key == (lat, lon) and int(r["update_count"]) == n for lat, lon, n in sent.get(t, ())
        ):
            out[t] = r
    return out


def track_ids(estimates: list[Sent]) -> dict[int, int]:
    """Each target id the tracker sent an estimate of (so it had a track), with the highest
    update_count sent (2 and more: past initiation)."""
    out: dict[int, int] = {}
    for target_id, _, _, _, n in estimates:
        out[target_id] = max(n, out.get(target_id, 0))
    return out


def eviction_floor(ids: dict[int, int], groups: Iterable[Iterable[int]]) -> int:
    """The evictions the tracker must have counted: of each group's keys (of one key space,
    all started within less than LOST_AFTER_S, so none aged out meanwhile), those that started
    beyond the MAX_TRACKS its table holds."""
    return sum(max(0, sum(k in ids for k in g) - MAX_TRACKS) for g in groups)


def flood_groups() -> dict[str, list[list[int]]]:
    """The keys (estimates' target ids) of each flood, in groups that :func:`eviction_floor`
    may count: one per datagram of fresh target ids; ADSB_WINDOW seconds of ADS-B addresses
    (their repeats a second later included: 7 s); one per burst of cameras and of the landing
    targets that had an ATTITUDE."""
    first = 10_000  # Hostile._fresh
    assert ADSB_WINDOW + 1 < LOST_AFTER_S  # an ADS-B group's span, its repeats included
    adsb = [
        [ADSB_BLOCK | a for k in range(w, w + ADSB_WINDOW) for a in adsb_new(k)]
        for w in range(0, ADSB_EVENTS, ADSB_WINDOW)
    ]
    return {
        "target ids": [
            list(range(first + 1_364 * k, first + 1_364 * (k + 1)))
            for k in range(FRESH_IDS_DATAGRAMS)
        ],
        "ADS-B": adsb,
        "camera": [
            [CAMERA_BLOCK | c << 8 | d for c, d in fresh_keys(k)] for k in range(len(CAMERA_AT_S))
        ],
        "landing target": [
            [LANDING_BLOCK | c << 8 | n for c, n in fresh_keys(k)]
            for k in range(LANDING_WITH_ATTITUDE, len(LANDING_AT_S))
        ],
    }


def named(c: dict[str, Any], kind: str, name: str) -> int:
    """Frames rejected (``kind`` "rejected") or ignored as ``name``, over all sources."""
    return sum(v[kind].get(name, 0) for v in c["sources"].values())


def standard_floods(
    c: dict[str, Any] | None, estimates: list[Sent], flood: Counter[str], checks: Checks
) -> None:
    """The standard inputs' floods: tracks started in each key space, evictions counted, the
    refused frames counted by name, no internal error."""
    if c is None:
        checks.add("standard-input floods", False, "serve printed no final counters")
        return
    ids = track_ids(estimates)
    groups = flood_groups()
    started = {
        space: (sum(k in ids for g in gs for k in g), sum(len(g) for g in gs))
        for space, gs in groups.items()
        if space not in ("target ids", "ADS-B")
    }
    # ADS-B has no time: placed by the UAV's fixes, which the GPS jump has the tracker refuse
    seconds = {k: not adsb_in_jump(k) for k in range(ADSB_EVENTS)}
    for name, outside in (("ADS-B", True), ("ADS-B in the GPS jump", False)):
        keys = [ADSB_BLOCK | a for k, out in seconds.items() if out == outside for a in adsb_new(k)]
        started[name] = (sum(k in ids for k in keys), len(keys))
    twice = [ADSB_BLOCK | a for k, out in seconds.items() if out for a in adsb_twice(k)]
    past = sum(ids.get(k, 0) >= 2 for k in twice)
    refused = [
        LANDING_BLOCK | c << 8 | n for k in range(LANDING_WITH_ATTITUDE) for c, n in fresh_keys(k)
    ]
    no_attitude_tracks = sum(k in ids for k in refused)
    checks.add(
        f"standard-input floods start tracks in their key spaces (>= {DELIVERED:.0%} of the "
        "keys sent; ADS-B outside the GPS jump), ADS-B repeats get past initiation, "
        "LANDING_TARGET without ATTITUDE none",
        all(n >= DELIVERED * total for s, (n, total) in started.items() if "jump" not in s)
        and past >= DELIVERED * len(twice)
        and no_attitude_tracks == 0,
        f"started (of sent): {started}; ADS-B past initiation {past} of {len(twice)}; "
        f"tracks of LANDING_TARGET without ATTITUDE {no_attitude_tracks}",
    )
    floors = {space: eviction_floor(ids, gs) for space, gs in groups.items()}
    evicted = c["lifecycle"].get("tracks_evicted", 0)
    checks.add(
        "floods counted: tracks_evicted >= the evictions each key space's floods force",
        evicted >= sum(floors.values()) and floors["ADS-B"] > 0 and floors["camera"] > 0,
        f"tracks_evicted {evicted}, at least {sum(floors.values())}: {floors}; "
        f"expired initiating {c['lifecycle'].get('tracks_expired_initiating', 0)}",
    )
    expected = {
        ("rejected", "adsb_own_output"): flood["ADSB_VEHICLE own block"],
        ("rejected", "camera_tracking_not_active"): flood["CAMERA_TRACKING_GEO_STATUS not active"],
        ("rejected", "gimbal_failure"): flood["GIMBAL_DEVICE_ATTITUDE_STATUS failing"],
        ("rejected", "vehicle_no_attitude"): flood["LANDING_TARGET, no ATTITUDE"],
        ("ignored", "distance_sensor_not_on_gimbal"): flood["DISTANCE_SENSOR"],
    }
    got = {name: (named(c, kind, name), sent) for (kind, name), sent in expected.items()}
    checks.add(
        f"floods refused by name: for each, >= {DELIVERED:.0%} of those sent and no more",
        all(sent > 0 and DELIVERED * sent <= n <= sent for n, sent in got.values()),
        f"(counted, sent): {got}",
    )
    internal = named(c, "rejected", "internal_error")
    build = c["lifecycle"].get("estimate_build_errors", 0)
    checks.add(
        "no internal error, every estimate built",
        internal == 0 and build == 0,
        f"internal_error {internal}, estimate_build_errors {build}",
    )


def right_on_straight_leg(tmp_path: Path, rows: dict[int, dict[str, str]]) -> tuple[int, int]:
    """(measurement times on the straight leg whose delivered estimate is within the bounds,
    those times)."""
    truth = read_truth(tmp_path)
    o = truth.scenario.origin
    good = total = 0
    for k, t_s in enumerate(truth.times_s):
        if not STRAIGHT_S[0] <= t_s < STRAIGHT_S[1]:
            continue
        total += 1
        r = rows.get(round(t_s * 1e6))
        if r is None:
            continue
        enu = geodesy.geodetic_to_enu(
            float(r["lat_deg"]), float(r["lon_deg"]), float(r["alt_m"]),
            o.latitude_deg, o.longitude_deg, o.altitude_m,
        )  # fmt: skip
        pos_err = float(np.hypot(*(enu[:2] - truth.target_enu_m[k, :2])))
        speed_err = abs(float(r["speed_mps"]) - math.hypot(*truth.target_vel_enu_mps[k, :2]))
        good += pos_err <= POSITION_ERR_M and speed_err <= SPEED_ERR_MPS
    return good, total


def heartbeat_gaps(serve_tlog: Path, since_usec: int) -> list[float]:
    """Gaps between the tracker's HEARTBEATs as it encoded them (its own tlog's clock)."""
    times = [
        ts
        for ts, raw in records(serve_tlog)
        if header(raw) == (TRACKER_IDS, HEARTBEAT_ID) and ts >= since_usec
    ]
    return [(b - a) * 1e-6 for a, b in itertools.pairwise(times)]


def cpu_s(proc: Proc) -> float:
    """The CPU time (user + system) the process has used, from /proc/PID/stat."""
    fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stderr_lines_max(proc: Proc) -> int:
    return max((len(ln) for ln in proc.stderr_path.read_bytes().splitlines()), default=0)


@pytest.mark.slow
def test_soak_hostile_link(tmp_path: Path) -> None:
    checks = Checks()
    uav = Codec(1, 1)
    started = time.monotonic()
    with Group(tmp_path) as g:
        station = g.station("station", 0, "--truth", str(tmp_path / "truth.csv"))
        station_port = station.wait_for_port()
        serve = g.serve("serve", 0, station_port)
        serve_port = serve.wait_for_port()
        tap = Tap(serve_port)
        bad = Hostile(tap, serve_port, station_port)
        try:
            sim = g.sim("uav", tap.port, SPEED)
            flying = time.monotonic()
            # a short clean run first: the memory figure to compare with
            assert wait_until(lambda: tap.sim_time_s >= HOSTILE_FROM_S - 2.0, 60.0), sim.stderr()
            assert wait_until(lambda: len(csv_rows(tmp_path / "station.csv")) >= 5, 10.0)
            hwm_short_kb = serve.status_kb("VmHWM")
            rss_short_kb = rss_max_kb = serve.status_kb("VmRSS")
            hostile_from_usec = int(time.time() * 1e6)
            deadline = time.monotonic() + DURATION_S / SPEED + 60.0
            sampled = 0.0
            while sim.alive() and time.monotonic() < deadline:
                bad.step()
                if serve.alive() and time.monotonic() - sampled >= 0.25:
                    sampled = time.monotonic()
                    with contextlib.suppress(OSError, AssertionError):  # it may just have ended
                        rss_max_kb = max(rss_max_kb, serve.status_kb("VmRSS"))
                time.sleep(0.01)
            assert sim.wait(30.0) == 0, sim.stderr()
            landed = time.monotonic()
            bad.step()  # what fell due at the very end
            print(bad.summary())
            last = round(DURATION_S * 1e6)
            wait_until(lambda: has_estimate(tmp_path / "station.csv", 1, last), 10.0)
            # the end of the input: a HEARTBEAT of the UAV's on its path, resent until the
            # tracker has logged one (so every datagram before it has been read)
            for k in range(20):
                if not serve.alive():
                    break
                marker = uav.encode(end_marker(k))
                tap.inject([marker])
                if wait_until(functools.partial(logged, tmp_path / "serve.tlog", marker), 1.0):
                    break
            alive = serve.alive()
            hwm_soak_kb = serve.status_kb("VmHWM") if alive else None
            serve_cpu_s = cpu_s(serve) if alive else math.nan
            if alive:
                rss_max_kb = max(rss_max_kb, serve.status_kb("VmRSS"))
            sent = tap.sent + bad.sent_to_serve
            serve_rc = serve.stop(signal.SIGTERM, timeout_s=60.0) if alive else serve.wait(5.0)
            station_rc = station.stop(signal.SIGINT, timeout_s=60.0)
            stopped = time.monotonic()
        finally:
            tap.close()
            bad.close()

    # the processes
    said = [ln.strip() for ln in serve.stderr().splitlines() if not ln.startswith("counters ")]
    last_err = [ln for ln in said if "Error" in ln][-1:] or said[-1:]
    checks.add(
        "serve exits 0 on SIGTERM",
        serve_rc == 0 and alive,
        f"running at the end: {alive}, exit {serve_rc}; {last_err}",
    )
    said = [ln for ln in station.stderr().splitlines() if ln.startswith("station:")]
    checks.add("station exits 0 on SIGINT", station_rc == 0, f"exit {station_rc}; {said}")
    for p in (serve, station):
        checks.add(f"{p.name}: no traceback", "Traceback" not in p.stderr(), "")

    # the real target, delivered and right
    measured = [
        rec.message.time_usec
        for rec in TlogReader(tmp_path / "uav.tlog")
        if rec.message.get_type() == TARGET_MEASUREMENT and rec.message.target_id == 1
    ]
    estimates = tracker_estimates(tmp_path / "serve.tlog")
    rows = delivered_rows(tmp_path, estimates)
    n = sum(t in rows for t in measured)
    checks.add(
        f"the real target's estimates at the station for >= {DELIVERED:.0%} of its measurements",
        len(measured) > 0 and n >= DELIVERED * len(measured),
        f"{n} of {len(measured)} (the tracker's own estimates among the station's kept rows)",
    )
    good, total = right_on_straight_leg(tmp_path, rows)
    checks.add(
        f"not blinded: on the straight leg {STRAIGHT_S} s, >= {RIGHT:.0%} of the measurement "
        f"times have a delivered estimate within {POSITION_ERR_M:g} m and {SPEED_ERR_MPS:g} m/s",
        total > 0 and good >= RIGHT * total,
        f"{good} of {total}",
    )

    # the tracker: memory, responsiveness, bounded output, accounting
    if hwm_soak_kb is None:
        checks.add("tracker memory flat", False, "serve was not running at the end")
    else:
        hwm_growth = (hwm_soak_kb - hwm_short_kb) / 1024
        rss_growth = (rss_max_kb - rss_short_kb) / 1024
        checks.add(
            f"tracker memory flat (VmRSS sampled and VmHWM grow <= {MEMORY_GROWTH_MB:g} MB)",
            hwm_growth <= MEMORY_GROWTH_MB and rss_growth <= MEMORY_GROWTH_MB,
            f"after a short run VmRSS {rss_short_kb / 1024:.1f} MB, VmHWM "
            f"{hwm_short_kb / 1024:.1f} MB; through the soak VmRSS at most "
            f"{rss_max_kb / 1024:.1f} MB (+{rss_growth:.1f}), VmHWM {hwm_soak_kb / 1024:.1f} MB "
            f"(+{hwm_growth:.1f})",
        )
    # reported, not asserted: a gap is a wall-clock time a loaded machine can stretch; the
    # loop's bound (given back every 64 frames) is asserted in tests/service/test_serve_bounds.py
    gaps = heartbeat_gaps(tmp_path / "serve.tlog", hostile_from_usec)
    print(
        f"HEARTBEAT gaps through the soak: {len(gaps)}, longest {max(gaps, default=math.nan):.2f} s"
        f"; serve's CPU time {serve_cpu_s:.1f} s"
    )
    err_bytes = serve.stderr_path.stat().st_size
    longest = stderr_lines_max(serve)
    final_line = next(
        (ln for ln in reversed(serve.stdout().splitlines()) if ln.startswith('{"process"')), ""
    )
    checks.add(
        f"bounded log: stderr <= {MAX_STDERR_BYTES} bytes, lines and the final counters "
        f"<= {MAX_LINE_BYTES} bytes",
        err_bytes <= MAX_STDERR_BYTES
        and longest <= MAX_LINE_BYTES
        and 0 < len(final_line) <= MAX_LINE_BYTES,
        f"stderr {err_bytes} bytes, longest line {longest}, final counters line {len(final_line)}",
    )
    counters = serve.counters() if final_line else None
    tracks = None if counters is None else counters["tracks"]
    checks.add(
        f"tracks aged out: at most {MAX_TRACKS_AT_END} left {DURATION_S - LAST_FLOOD_S:g} s after "
        "the last flood of fresh keys",
        tracks is not None and tracks <= MAX_TRACKS_AT_END,
        f"tracks at the end: {tracks}",
    )
    accounting(counters, sent, checks)
    standard_floods(counters, estimates, bad.flood, checks)

    checked = time.monotonic()
    print(
        f"wall time: {flying - started:.1f} s to start, {landed - flying:.1f} s of flight, "
        f"{stopped - landed:.1f} s to stop, {checked - stopped:.1f} s of checks"
    )
    print(checks.report())
    assert not checks.failed, f"failed: {checks.failed}\n{checks.report()}"
