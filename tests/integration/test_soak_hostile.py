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
- from a stranger's port: a HEARTBEAT of each of the 65,536 system/component ids (1/1 among
  them), the UAV's own ids 1/1 (measurements of target 1 half a second after the real ones,
  20 m long; a phantom target 99; fixes 1 km off), 200 junk datagrams;
- from a second component of the UAV's system (1/154, another port): GLOBAL_POSITION_INT of
  the UAV's position on its own boot clock (booted 10 minutes earlier);
- to the station, from the stranger with the tracker's ids 1/191: an estimate of target 0, an
  estimate of target 1 for every measurement time still to come (ahead of the real ones), and
  estimates of 50,000 target ids.

It must hold up: the real target's estimates at the station for >= 95% of its measurements,
and right (not blinded) on the straight leg; the tracker's memory flat and the fresh ids' tracks
aged out; its log and counters bounded; every datagram and frame
accounted for; serve and station exit 0 on SIGTERM and SIGINT. Every wait has a deadline; all
checks are reported, then asserted together.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import itertools
import math
import random
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtrack import geodesy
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


def real_estimates(serve_tlog: Path) -> dict[int, set[tuple[int, int, int]]]:
    """What the tracker sent for target 1: time_usec -> {(lat, lon, update_count)}."""
    out: dict[int, set[tuple[int, int, int]]] = {}
    for _, raw in records(serve_tlog):
        if header(raw) != (TRACKER_IDS, TRACK_ESTIMATE_ID):
            continue
        m = hostile.decode_one(raw)
        if m is not None and m.target_id == 1:
            out.setdefault(int(m.time_usec), set()).add((m.lat, m.lon, m.update_count))
    return out


def delivered_rows(tmp_path: Path) -> dict[int, dict[str, str]]:
    """The station's kept rows of target 1 that are the tracker's own, by time_usec."""
    sent = real_estimates(tmp_path / "serve.tlog")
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
    rows = delivered_rows(tmp_path)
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
        f"tracks aged out: at most {MAX_TRACKS_AT_END} left {DURATION_S - LAST_FRESH_S:g} s after "
        "the last fresh target id",
        tracks is not None and tracks <= MAX_TRACKS_AT_END,
        f"tracks at the end: {tracks}",
    )
    accounting(counters, sent, checks)

    checked = time.monotonic()
    print(
        f"wall time: {flying - started:.1f} s to start, {landed - flying:.1f} s of flight, "
        f"{stopped - landed:.1f} s to stop, {checked - stopped:.1f} s of checks"
    )
    print(checks.report())
    assert not checks.failed, f"failed: {checks.failed}\n{checks.report()}"
