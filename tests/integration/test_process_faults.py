"""Process faults on the real processes: a tracker killed and restarted on its port, a station
killed and restarted, SIGINT/SIGTERM on every process, and a flood several times what the
tracker can process."""

from __future__ import annotations

import csv
import itertools
import json
import signal
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from mavtrack.mavlink import TARGET_MEASUREMENT, TRACK_ESTIMATE, Codec, TlogReader, dialect
from tests.integration.procs import (
    LISTENING,
    SHORT_MANEUVER_S,
    TRACKER_IDS,
    Group,
    Proc,
    before,
    free_udp_port,
    table,
)
from tests.service.conftest import measurement_frame, ownship_frame

SPEED = 20.0
KILL_AT_S = 25.0  # sim time at which a process is killed
DURATION_S = 160.0  # the straight leg and the start of the turn: enough for a restart


def csv_rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def wait_until(condition: Callable[[], bool], timeout_s: float, what: str) -> float:
    """Poll ``condition`` (bounded); the monotonic time it held."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return time.monotonic()
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def last_time_s(path: Path) -> float:
    rows = csv_rows(path)
    return int(rows[-1]["time_usec"]) * 1e-6 if rows else -1.0


def finish(sim: Proc, *then: Proc) -> None:
    """The UAV flies to the end; then each of ``then`` is stopped with SIGINT, in order."""
    assert sim.wait(DURATION_S / SPEED + 60.0) == 0, sim.stderr()
    for p in then:
        time.sleep(0.5)  # what is in flight
        assert p.stop(timeout_s=60.0) == 0, p.stderr()
    for p in (sim, *then):
        assert "Traceback" not in p.stderr(), p.stderr()


@pytest.mark.slow
def test_tracker_killed_and_restarted_reacquires_and_station_marks_the_gap(
    tmp_path: Path,
) -> None:
    truth = str(tmp_path / "truth.csv")
    with Group(tmp_path) as g:
        station_port, port = free_udp_port(), free_udp_port()  # the tracker's kept on restart
        # a tracker restarted on the same port sends from a new source port: bound by host,
        # the station takes it at once (bound to its first address, only after 10 s silence)
        station = g.station(
            "station", station_port, "--truth", truth, "--tracker", "1/191@127.0.0.1"
        )
        serve1 = g.serve("serve1", port, station_port)  # both start at once (imports take s)
        assert (station.wait_for_port(), serve1.wait_for_port()) == (station_port, port)
        sim = g.sim("uav", port, SPEED, 1, f"--set=run.duration_s={DURATION_S}")
        estimates = tmp_path / "station.csv"
        wait_until(lambda: last_time_s(estimates) >= KILL_AT_S, 60.0, "estimates at the station")
        killed = time.monotonic()
        assert serve1.kill() == -signal.SIGKILL
        killed_at_s = last_time_s(estimates)
        serve2 = g.serve("serve2", port, station_port)  # the same port
        assert serve2.wait_for_port() == port
        listening = time.monotonic()
        resumed = wait_until(
            lambda: last_time_s(estimates) > killed_at_s, 30.0, "estimates after the restart"
        )
        finish(sim, serve2, station)
        st = station.counters()
        serve = serve2.counters()

    rows = csv_rows(estimates)
    gap = st["targets"]["1"]["gaps"]
    print(f"restart: {listening - killed:.2f} s wall to listening, {resumed - killed:.2f} s wall "
          f"to the next estimate at the station; station gap {gap}")  # fmt: skip
    # the station marked exactly one gap, the restart, and carried on to the end
    assert st["gaps"] == 1 and len(gap) == 1
    gap_start_s, gap_end_s = gap[0]["start_time_usec"] * 1e-6, gap[0]["end_time_usec"] * 1e-6
    print(f"restart in sim time: {gap[0]['duration_s']:.1f} s (from t={gap_start_s:.1f} s to "
          f"t={gap_end_s:.1f} s at {SPEED:g}x)")  # fmt: skip
    assert gap_start_s == killed_at_s
    assert gap[0]["duration_s"] > 5.0
    assert int(rows[-1]["time_usec"]) == round(DURATION_S * 1e6)
    # the restarted tracker started the track again: INITIATING, then TRACKING
    after = [r for r in rows if int(r["time_usec"]) >= gap[0]["end_time_usec"]]
    assert (after[0]["status"], after[0]["update_count"]) == ("INITIATING", "1")
    assert (after[1]["status"], after[1]["update_count"]) == ("TRACKING", "2")
    # it made an estimate for every measurement it got after the restart
    first_s = gap_end_s
    assert serve["estimates_sent"] == round(DURATION_S - first_s) + 1
    assert set(serve["sources"]["1/1"]["rejected"]) <= {"outlier", "no_ownship_fix"}
    # and reconverged before the maneuver: the station's score counts from after the gap
    scored = json.loads((tmp_path / "station.json").read_text())
    print(f"station's table: {table(scored)}")
    assert before(scored)["converged_fraction"] == 1.0
    assert gap_end_s <= before(scored)["median_s"] < SHORT_MANEUVER_S
    last_before = [r for r in rows if int(r["time_usec"]) == round((SHORT_MANEUVER_S - 1) * 1e6)]
    print(f"estimate just before the turn: speed {last_before[0]['speed_mps']} m/s (truth 400)")
    assert abs(float(last_before[0]["speed_mps"]) - 400.0) < 1.0
    # the killed tracker's tlog still reads (one write per record); say how it ends
    killed_log = TlogReader(tmp_path / "serve1.tlog")
    n = sum(1 for _ in killed_log)
    print(f"killed tracker's tlog: {n} records, defect {killed_log.defect}")
    assert n > 0


@pytest.mark.slow
def test_station_killed_and_restarted_the_tracker_keeps_sending(tmp_path: Path) -> None:
    truth = str(tmp_path / "truth.csv")
    station_port = free_udp_port()
    with Group(tmp_path) as g:
        station1 = g.station("station1", station_port)
        serve = g.serve("serve", 0, station_port)
        assert station1.wait_for_port() == station_port
        sim = g.sim("uav", serve.wait_for_port(), SPEED, 1, f"--set=run.duration_s={DURATION_S}")
        first = tmp_path / "station1.csv"
        wait_until(lambda: last_time_s(first) >= KILL_AT_S, 60.0, "estimates at the station")
        killed = time.monotonic()
        assert station1.kill() == -signal.SIGKILL
        station2 = g.station("station2", station_port, "--truth", truth)
        assert station2.wait_for_port() == station_port
        listening = time.monotonic()
        second = tmp_path / "station2.csv"
        resumed = wait_until(lambda: csv_rows(second) != [], 30.0, "estimates at the new station")
        finish(sim, serve, station2)
        sv = serve.counters()
        st2 = station2.counters()

    rows1, rows2 = csv_rows(first), csv_rows(second)
    t1 = [int(r["time_usec"]) for r in rows1]
    t2 = [int(r["time_usec"]) for r in rows2]
    lost_s = (t2[0] - t1[-1]) * 1e-6
    print(f"station restart: {listening - killed:.2f} s wall to listening, "
          f"{resumed - killed:.2f} s to its first estimate; {lost_s - 1:.0f} sim s of estimates "
          f"sent to nobody (t={t1[-1] * 1e-6:.0f} s to t={t2[0] * 1e-6:.0f} s)")  # fmt: skip
    # the tracker kept sending: an estimate for every measurement, the station there or not
    assert sv["estimates_sent"] == round(DURATION_S) + 1
    assert sv["links"]["out"]["send_errors"] == 0
    assert set(sv["sources"]["1/1"]["rejected"]) <= {"outlier"}
    # each station got an unbroken run of them: before the kill, and from its restart on
    steps = [round(k * 1e6) for k in range(round(DURATION_S) + 1)]
    assert t1 == steps[: len(t1)] and t2 == steps[len(steps) - len(t2) :]
    assert len(t1) + len(t2) + round(lost_s) - 1 == len(steps)
    assert st2["gaps"] == 0 and st2["duplicates"] == 0
    assert st2["messages"]["HEARTBEAT"] > 0  # the tracker's heartbeats reach the new station
    assert st2["estimates"] == len(t2)
    scored = json.loads((tmp_path / "station2.json").read_text())
    print(f"new station's table: {table(scored)}")
    assert before(scored)["converged_fraction"] == 1.0  # converged from its first estimate on
    assert before(scored)["median_s"] < t2[0] * 1e-6 + 5.0


def sent_and_received(tlog: Path, sender: tuple[int, int]) -> tuple[int, dict[str, int]]:
    reader = TlogReader(tlog)
    by_type: dict[str, int] = {}
    n = 0
    for rec in reader:
        n += 1
        m = rec.message
        key = f"{m.get_srcSystem()}/{m.get_srcComponent()}:{m.get_type()}"
        by_type[key] = by_type.get(key, 0) + 1
    assert reader.defect is None, f"{tlog.name}: {reader.defect}"
    return n, by_type


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signals_flush_and_close_tlogs_print_counters_exit_0(
    tmp_path: Path, sig: signal.Signals
) -> None:
    with Group(tmp_path) as g:
        station_port, serve_port = free_udp_port(), free_udp_port()
        station = g.station("station", station_port)  # all three start at once
        serve = g.serve("serve", serve_port, station_port)
        sim = g.sim("uav", serve_port, SPEED)
        assert (station.wait_for_port(), serve.wait_for_port()) == (station_port, serve_port)
        estimates = tmp_path / "station.csv"
        wait_until(lambda: last_time_s(estimates) >= 10.0, 60.0, "estimates at the station")
        # the tracker first, while the UAV is still sending and the station receiving
        codes = {}
        for p in (serve, station, sim):
            codes[p.name] = p.stop(sig, timeout_s=30.0)
            time.sleep(0.2)
        outputs = {p.name: (p.stdout(), p.stderr()) for p in (serve, station, sim)}

    assert codes == {"serve": 0, "station": 0, "uav": 0}, outputs
    finals = {name: json.loads(out.splitlines()[-1]) for name, (out, _) in outputs.items()}
    assert {f["process"] for f in finals.values()} == {"serve", "station", "uav"}
    for name, (_, err) in outputs.items():
        assert "Traceback" not in err, (name, err)
    uav, serve_c, station_c = (finals[k]["counters"] for k in ("uav", "serve", "station"))
    assert uav["stopped"] is True and uav["events_sent"] < uav["events_planned"]

    # every tlog ends on a record boundary and holds exactly what its process counted
    n, types = sent_and_received(tmp_path / "uav.tlog", (1, 1))
    assert n == uav["tlog_records"] == sum(uav["messages_sent"].values())
    n, types = sent_and_received(tmp_path / "station.tlog", (255, 190))
    assert n == station_c["tlog_records"] == station_c["frames"]
    n, types = sent_and_received(tmp_path / "serve.tlog", TRACKER_IDS)
    received = sum(v for k, v in types.items() if k.startswith("1/1:"))
    assert received == serve_c["frames"] == serve_c["sources"]["1/1"]["received"]
    assert types.get(f"1/191:{TRACK_ESTIMATE}", 0) == serve_c["estimates_sent"] > 0
    assert types.get(f"1/1:{TARGET_MEASUREMENT}", 0) == serve_c["estimates_sent"]
    print(f"{sig.name}: uav {uav['tlog_records']} records, tracker {n}, station "
          f"{station_c['tlog_records']}; all end on a record boundary")  # fmt: skip


# -- overload ------------------------------------------------------------------------------


class Sink:
    """A UDP socket on a thread that notes when each HEARTBEAT and estimate arrives."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port: int = self.sock.getsockname()[1]
        self.heartbeats: list[float] = []
        self.estimates: list[tuple[float, Any]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        codec = Codec(255, 190)
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            now = time.monotonic()
            for f in codec.decode(data).frames:
                if f.name == "HEARTBEAT":
                    self.heartbeats.append(now)
                elif f.name == TRACK_ESTIMATE:
                    self.estimates.append((now, f.message))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.sock.close()


FLOOD = 200_000
FLOOD_RATE = 80_000  # datagrams/s of FRAMES_PER_DATAGRAM frames: many times what it decodes
QUEUE_SIZE = 1000
FRAMES_PER_DATAGRAM = 4  # 320,000 frames/s offered: many times what the tracker decodes


def heartbeat_burst() -> list[bytes]:
    """256 datagrams of FRAMES_PER_DATAGRAM valid HEARTBEATs each of an intruder (system 42),
    every sequence number: FLOOD_RATE of them is many times the frames/s the tracker decodes
    (one HEARTBEAT a datagram, the service kept up with 80,000/s once it read its socket dry
    per wake-up, and the test no longer overloaded anything)."""
    codec = Codec(42, 1)
    msg = dialect.MAVLink_heartbeat_message(
        type=dialect.MAV_TYPE_GCS, autopilot=dialect.MAV_AUTOPILOT_INVALID, base_mode=0,
        custom_mode=0, system_status=dialect.MAV_STATE_ACTIVE, mavlink_version=3,
    )  # fmt: skip
    frames = [codec.encode(msg) for _ in range(256 * FRAMES_PER_DATAGRAM)]
    return [
        b"".join(frames[i : i + FRAMES_PER_DATAGRAM])
        for i in range(0, len(frames), FRAMES_PER_DATAGRAM)
    ]


def send_track(sock: socket.socket, port: int, codec: Codec, t0_s: float) -> int:
    """A second of ownship fixes, then a measurement at its end: one estimate's worth."""
    for k in range(6):
        sock.sendto(ownship_frame(codec, t0_s + k / 5), ("127.0.0.1", port))
    sock.sendto(measurement_frame(codec, t0_s + 1.0, None), ("127.0.0.1", port))
    return 7


@dataclass
class Flood:
    counters: dict[str, Any]
    sent: int  # datagrams sent to the tracker, the flood and the valid ones
    seconds: float
    hwm_short_kb: int
    hwm_flood_kb: int
    rss_kb: int
    heartbeat_gaps_s: list[float]
    answered_after_s: float  # from the end of the flood to an estimate

    def __str__(self) -> str:
        link = self.counters["links"]["in"]
        return (
            f"flood: {FLOOD} datagrams in {self.seconds:.2f} s ({FLOOD / self.seconds:.0f}/s); "
            f"the tracker received {link['datagrams_received']} of {self.sent} and dropped "
            f"{link['datagrams_dropped_overflow']} from its queue of {QUEUE_SIZE} (the kernel "
            f"dropped {link['datagrams_dropped_kernel']}); an estimate "
            f"{self.answered_after_s:.2f} s after the flood; HEARTBEAT gaps at most "
            f"{max(self.heartbeat_gaps_s):.2f} s; VmHWM {self.hwm_short_kb / 1024:.1f} MB after "
            f"a short run, {self.hwm_flood_kb / 1024:.1f} MB after the flood (VmRSS "
            f"{self.rss_kb / 1024:.1f} MB)"
        )


@pytest.fixture(scope="module")
def flood(tmp_path_factory: pytest.TempPathFactory) -> Flood:
    """One tracker (queue of 1000) flooded with valid HEARTBEATs; what it did, measured."""
    tmp_path = tmp_path_factory.mktemp("flood")
    sink = Sink()
    uav = Codec(1, 1)
    sent = 0
    try:
        with Group(tmp_path) as g, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            serve = g.serve("serve", 0, sink.port, f"service.queue_size={QUEUE_SIZE}")
            port = serve.wait_for_port()
            # a short normal run first: the memory figure to compare with
            sent += send_track(tx, port, uav, 0.0)
            wait_until(lambda: len(sink.estimates) >= 1, 20.0, "an estimate before the flood")
            wait_until(lambda: len(sink.heartbeats) >= 2, 10.0, "heartbeats before the flood")
            hwm_short_kb = serve.status_kb("VmHWM")

            burst = heartbeat_burst()
            start = time.monotonic()
            for i in range(FLOOD):
                tx.sendto(burst[i % 256], ("127.0.0.1", port))
                if (
                    i % 1000 == 999
                    and (ahead := start + (i + 1) / FLOOD_RATE - time.monotonic()) > 0
                ):
                    time.sleep(ahead)
            end = time.monotonic()
            sent += FLOOD
            # a valid measurement after the flood is still processed: resent each half second
            # (later times each round) until an estimate comes, since what the kernel still
            # holds of the flood goes first and a full buffer drops what arrives
            before_flood = len(sink.estimates)
            t0 = 10.0
            deadline = time.monotonic() + 30.0
            while len(sink.estimates) == before_flood and time.monotonic() < deadline:
                sent += send_track(tx, port, uav, t0)
                t0 += 2.0
                time.sleep(0.5)
            answered = time.monotonic()
            assert len(sink.estimates) > before_flood, "no estimate after the flood"
            time.sleep(1.5)  # heartbeats after the flood too
            hwm_flood_kb = serve.status_kb("VmHWM")
            rss_kb = serve.status_kb("VmRSS")
            assert serve.stop() == 0, serve.stderr()
            counters = serve.counters()
    finally:
        sink.close()
    window = [t for t in sink.heartbeats if start - 1.5 <= t <= answered + 1.5]
    result = Flood(
        counters, sent, end - start, hwm_short_kb, hwm_flood_kb, rss_kb,
        [b - a for a, b in itertools.pairwise(window)], answered - end,
    )  # fmt: skip
    print(result)
    return result


@pytest.mark.slow
def test_overload_memory_bounded_service_responsive(flood: Flood) -> None:
    c, link = flood.counters, flood.counters["links"]["in"]
    assert link["datagrams_received"] < flood.sent  # it was overloaded: not everything got in
    # memory stays bounded: about what a short run needs
    assert flood.hwm_flood_kb < 1.25 * flood.hwm_short_kb + 20 * 1024
    assert flood.hwm_flood_kb < 500 * 1024
    # responsive: HEARTBEATs kept coming, a measurement after the flood made an estimate
    assert len(flood.heartbeat_gaps_s) >= 2 and max(flood.heartbeat_gaps_s) < 3.0
    assert flood.answered_after_s < 20.0
    # everything that got into the queue was processed or dropped from it, and counted
    assert c["datagrams"] == link["datagrams_received"] - link["datagrams_dropped_overflow"]
    assert c["sources"]["42/1"]["ignored"]["HEARTBEAT"] == c["sources"]["42/1"]["received"]


@pytest.mark.slow
def test_overload_every_datagram_is_accounted_for(flood: Flood) -> None:
    """The kernel's socket buffer is the first bound under a flood (the service reads it dry
    at each wake-up while its queue has room); its drops are read from /proc/net/udp, so nothing
    is lost uncounted."""
    link = flood.counters["links"]["in"]
    if link["datagrams_dropped_kernel"] is None:
        pytest.skip("this system does not report per-socket UDP drops (/proc/net/udp)")
    assert link["datagrams_dropped_kernel"] > 0
    dropped = link["datagrams_dropped_kernel"] + link["datagrams_dropped_overflow"]
    assert link["datagrams_received"] + link["datagrams_dropped_kernel"] == flood.sent
    assert flood.counters["datagrams"] + dropped == flood.sent


def test_serve_applies_set_without_config(tmp_path: Path) -> None:
    with Group(tmp_path) as g:
        args = ["serve", "--in", "udpin:127.0.0.1:0", "--out", "udpout:127.0.0.1:9",
                "--set", "service.queue_size=0"]  # fmt: skip
        serve = g.start("serve", args)
        wait_until(
            lambda: not serve.alive() or LISTENING.search(serve.stderr()) is not None,
            30.0,
            "serve to refuse the configuration or to listen",
        )
        rc = serve.stop(timeout_s=30.0)
    assert rc == 2 and "queue_size" in serve.stderr()  # an invalid value: a configuration error
