"""MAVProxy in the loop, and a stock pymavlink client as the ground station.

    sim --> mavproxy.py (vehicle side) --> serve --> mavproxy.py (ground side) --> station
                 |    \\_ its own tlog                         |
                 \\-------------------> GCS port <--------------/
                         (the autopilot's stream)     (the tracker's traffic)

MAVProxy forwards every frame from its master to each ``--out`` byte for byte, including the
ids its dialect does not know (our MAVTRACK_* messages arrive there as UNKNOWN_52100 and are
passed on unchanged): nothing has to be configured for them. What a peer sends to an ``--out``
goes to the master only, never to the other outputs, so the ground station's port is an output
of both relays: of the vehicle side for the autopilot (its HEARTBEAT, which a ground station
needs to create the vehicle, and its stream), of the ground side for the tracker's
ADSB_VEHICLE traffic. The ground station is a fresh interpreter with only pymavlink and
mavutil's default dialect ("all", MAVLink 2), listening on a port of its own: a stock ground
station's view.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

import pytest
from pymavlink.dialects.v20 import common

from mavtrack.config import TrackerConfig
from mavtrack.demo import Process
from mavtrack.mavlink import TARGET_MEASUREMENT, TRACK_ESTIMATE, TlogReader
from mavtrack.replay import replay
from tests.integration.procs import free_udp_port, short_scenario_file

MAVPROXY_SCRIPT = Path(sys.executable).parent / "mavproxy.py"
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        importlib.util.find_spec("MAVProxy") is None or not MAVPROXY_SCRIPT.is_file(),
        reason=f"MAVProxy is not installed for {sys.executable} (the test extra installs it: "
        "pip install -e '.[test]')",
    ),
]
SPEED = 25.0
MEASUREMENTS = 151  # 150 s at 1 Hz, both ends

STOCK_CLIENT = r"""
import json, signal, sys, time
from pymavlink import mavutil  # nothing of mavtrack: the default dialect, MAVLink 2 (MAVLINK20)

conn = mavutil.mavlink_connection("udpin:127.0.0.1:0")
print(f"listening on udpin:127.0.0.1:{conn.port.getsockname()[1]}", file=sys.stderr, flush=True)
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(True))  # the test says when: no idle guess
deadline = time.monotonic() + float(sys.argv[1])
got, positions, adsb = [], [], 0
while not stop and time.monotonic() < deadline:
    m = conn.recv_match(
        type=["ADSB_VEHICLE", "HEARTBEAT", "GLOBAL_POSITION_INT"], blocking=True, timeout=0.2
    )
    if m is None:
        continue
    src = [m.get_srcSystem(), m.get_srcComponent()]
    if m.get_type() == "GLOBAL_POSITION_INT":
        positions.append([*src, m.time_boot_ms, m.lat, m.lon])
        continue
    got.append({**m.to_dict(), "src": src})
    if m.get_type() == "ADSB_VEHICLE":
        adsb += 1
        print(f"adsb_vehicle {adsb} received", file=sys.stderr, flush=True)
known = sorted({52100, 52101} & set(mavutil.mavlink.mavlink_map))
out = {"dialect": mavutil.current_dialect, "knows": known, "messages": got, "positions": positions}
print(json.dumps(out), flush=True)
"""


class Child:
    """A child process with its output in files, started with ``args``."""

    def __init__(self, name: str, args: list[str], outdir: Path, env: dict[str, str]) -> None:
        self.name = name
        self.stdout_path = outdir / f"{name}.stdout.log"
        self.stderr_path = outdir / f"{name}.stderr.log"
        self._out: IO[bytes] = self.stdout_path.open("wb")
        self._err: IO[bytes] = self.stderr_path.open("wb")
        self.proc = subprocess.Popen(
            args, stdout=self._out, stderr=self._err, stdin=subprocess.DEVNULL, cwd=outdir,
            env=env,
        )  # fmt: skip

    def wait_for(self, text: str, timeout_s: float = 30.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for path in (self.stdout_path, self.stderr_path):
                content = path.read_text(errors="replace")
                if text in content:
                    return content
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{self.name}: no {text!r}; see {self.stdout_path}")

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self._out.close()
        self._err.close()
        return rc


def mavproxy(name: str, master_port: int, outs: list[int], outdir: Path) -> Child:
    """``mavproxy.py --master udpin:... --out udpout:...`` headless, as on a companion computer."""
    args = [
        sys.executable, str(MAVPROXY_SCRIPT), f"--master=udpin:127.0.0.1:{master_port}",
        *(f"--out=udpout:127.0.0.1:{p}" for p in outs),
        "--daemon", "--non-interactive", f"--state-basedir={outdir}",
        f"--logfile={outdir / (name + '.tlog')}",
    ]  # fmt: skip
    env = os.environ | {"MAVLINK20": "1", "PYTHONUNBUFFERED": "1"}
    return Child(name, args, outdir, env)


def estimates_in(tlog: Path) -> list[tuple[int, int, int]]:
    return [
        (r.message.time_usec, r.message.lat, r.message.lon)
        for r in TlogReader(tlog)
        if r.message.get_type() == TRACK_ESTIMATE
    ]


def wait_for_estimates(tlog: Path, count: int, timeout_s: float = 60.0) -> None:
    """Until ``tlog`` (written as received, flushed per record) holds ``count`` estimates."""
    deadline = time.monotonic() + timeout_s
    while (got := len(estimates_in(tlog)) if tlog.is_file() else 0) < count:
        assert time.monotonic() < deadline, f"{tlog.name}: {got} estimates of {count}"
        time.sleep(0.05)


def test_through_mavproxy_to_the_station_and_a_stock_client(tmp_path: Path) -> None:
    scenario = short_scenario_file(tmp_path, 150.0, 100.0)
    children: list[Child | Process] = []
    try:
        client = Child(  # the ground station: QGroundControl's or Mission Planner's UDP 14550
            "client", [sys.executable, "-c", STOCK_CLIENT, "300"], tmp_path,
            {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"MAVLINK20": "1"},
        )  # fmt: skip
        children.append(client)
        gcs_port = int(client.wait_for("listening on").rsplit(":", 1)[1])
        station = Process(
            "station",
            ["station", "--in", "udpin:127.0.0.1:0", "--truth", str(tmp_path / "truth.csv"),
             "--tlog", str(tmp_path / "station.tlog"), "--json", str(tmp_path / "station.json"),
             "--map", str(tmp_path / "station.geojson")],
            tmp_path,
        )  # fmt: skip
        children.append(station)
        # ports for the relays and the tracker picked up front, so that all three start at once
        ground_port, serve_port, vehicle_port = free_udp_port(), free_udp_port(), free_udp_port()
        serve = Process(
            "serve",
            ["serve", "--in", f"udpin:127.0.0.1:{serve_port}",
             "--out", f"udpout:127.0.0.1:{ground_port}", "--tlog", str(tmp_path / "tracker.tlog")],
            tmp_path,
        )  # fmt: skip
        children.append(serve)
        # the tracker's traffic to the station and the ground station
        ground = mavproxy("mavproxy_ground", ground_port, [station.wait_for_port(), gcs_port],
                          tmp_path)  # fmt: skip
        children.append(ground)
        # the autopilot's stream to the tracker and the ground station
        vehicle = mavproxy("mavproxy_vehicle", vehicle_port, [serve_port, gcs_port], tmp_path)
        children.append(vehicle)
        for relay in (ground, vehicle):
            relay.wait_for("Waiting for heartbeat")  # printed once its master socket is bound
        assert serve.wait_for_port() == serve_port
        sim = Process(
            "sim",
            ["sim", "--scenario", str(scenario), "--out", f"udpout:127.0.0.1:{vehicle_port}",
             "--speed", str(SPEED), "--tlog", str(tmp_path / "uav.tlog"),
             "--truth", str(tmp_path / "truth.csv")],
            tmp_path,
        )  # fmt: skip
        children.append(sim)
        assert sim.wait(150.0 / SPEED + 60.0) == 0
        # every estimate through both relays: at the station and at the ground station
        wait_for_estimates(tmp_path / "station.tlog", MEASUREMENTS)
        client.wait_for(f"adsb_vehicle {MEASUREMENTS} received", timeout_s=60.0)
        assert serve.stop() == 0
        assert station.stop(timeout_s=60.0) == 0
        assert client.stop(signal.SIGTERM) == 0
        vehicle.stop()
        ground.stop()
    finally:
        for child in children:
            if child.proc.poll() is None:
                child.proc.kill()

    # every measurement went through the vehicle-side MAVProxy and became an estimate
    sent = [
        r for r in TlogReader(tmp_path / "uav.tlog") if r.message.get_type() == TARGET_MEASUREMENT
    ]
    assert len(sent) == MEASUREMENTS
    counters = serve.final_counters()
    assert counters["estimates_sent"] == MEASUREMENTS, counters
    assert set(counters["sources"]["1/1"]["rejected"]) <= {"outlier"}
    # ... which reached the station through the ground-side MAVProxy, and converged
    received = estimates_in(tmp_path / "station.tlog")
    assert len(received) == MEASUREMENTS
    assert received == estimates_in(tmp_path / "tracker.tlog")[: len(received)]
    report = json.loads((tmp_path / "station.json").read_text())
    before = report["convergence"]["before"]["total"]
    assert before["converged_fraction"] == 1.0 and before["median_s"] <= 20.0

    # ... and the station's map has them, [lon, lat, alt], with the truth
    features = json.loads((tmp_path / "station.geojson").read_text())["features"]
    (track,) = [f for f in features if f["properties"]["kind"] == "track"]
    assert [c[:2] for c in track["geometry"]["coordinates"]] == [
        [lon / 1e7, lat / 1e7] for _, lat, lon in sorted(received)
    ]
    assert [f["properties"]["kind"] for f in features].count("truth") == 1

    # the ground station (no mavtrack dialect) got the same estimates as ADSB_VEHICLE traffic
    out: dict[str, Any] = json.loads(client.stdout_path.read_text())
    assert out["dialect"] == "all" and out["knows"] == []  # mavutil's default: not ours
    adsb = [m for m in out["messages"] if m["mavpackettype"] == "ADSB_VEHICLE"]
    assert [(m["lat"], m["lon"]) for m in adsb] == [(lat, lon) for _, lat, lon in received]
    icao = TrackerConfig().service.adsb_icao_base + 1
    assert {(m["ICAO_address"], m["callsign"], tuple(m["src"])) for m in adsb} == {
        (icao, "TGT00001", (1, 191))
    }
    # the first (INITIATING) without heading and velocity; all of them simulated (the sim's)
    velocity = common.ADSB_FLAGS_VALID_HEADING | common.ADSB_FLAGS_VALID_VELOCITY
    assert [m["flags"] & velocity for m in adsb] == [0] + [velocity] * (MEASUREMENTS - 1)
    assert all(m["flags"] & common.ADSB_FLAGS_SIMULATED for m in adsb)
    beats = [m for m in out["messages"] if m["mavpackettype"] == "HEARTBEAT"]
    assert any(tuple(m["src"]) == (1, 191) and m["type"] == 18 for m in beats)  # onboard ctrl
    # ... and the autopilot itself, through the vehicle side: its HEARTBEAT (a ground station
    # creates the vehicle, whose ADS-B traffic it then shows, from it) and its position
    assert any(tuple(m["src"]) == (1, 1) and m["type"] == 1 for m in beats)  # fixed wing
    sent_positions = {
        (r.message.time_boot_ms, r.message.lat, r.message.lon)
        for r in TlogReader(tmp_path / "uav.tlog")
        if r.message.get_type() == "GLOBAL_POSITION_INT"
    }
    positions = out["positions"]
    assert positions and {tuple(p[:2]) for p in positions} == {(1, 1)}
    assert {tuple(p[2:]) for p in positions} <= sent_positions

    # MAVProxy's own tlog (a recording the project did not write) replays to the same estimates
    result = replay(tmp_path / "mavproxy_vehicle.tlog", TrackerConfig())
    assert result.measurements == MEASUREMENTS
    assert [(e["time_usec"], e["lat"], e["lon"]) for e in result.estimates] == received
