"""A signed frame captured before a restart is still a replay after it (real processes).

``mavtrack serve`` (and ``mavtrack station``) with a key keep their signed streams' last
timestamps in a state file: stopped with SIGTERM and started again, they refuse the captured
frames as ``replayed``. The same frames sent to a process without the state are accepted and
fused: that is the bug the file fixes, and what makes this test able to fail. A corrupt state
file stops the start with exit code 2 and the file's name.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mavtrack.mavlink import (
    Codec,
    Message,
    TrackStatus,
    covariance_to_upper_triangle,
    track_estimate,
)
from mavtrack.mavlink.signing import SigningKey
from mavtrack.mavlink.signing_state import read_state
from mavtrack.service.clock import wall_usec
from tests.integration.procs import TRACKER_TOML, Group, Proc, free_udp_port
from tests.service.conftest import measurement_frame, ownship_frame

SECRET = bytes(range(100, 132))  # 32 bytes: the key itself
KEY = SigningKey(SECRET)
UAV_STREAM = (0, 1, 1)  # link id, system id, component id of the UAV's frames
TRACKER_STREAM = (0, 1, 191)
DEADLINE_S = 30.0


def estimate(time_usec: int) -> Message:
    """A valid MAVTRACK_TRACK_ESTIMATE (what the station records)."""
    cov = covariance_to_upper_triangle(np.diag([4.0, 9.0, 16.0, 25.0, 36.0, 49.0]))
    return track_estimate(time_usec=time_usec, target_id=1, lat=-353632610, lon=1491652300,
                          alt_m=1000.0, vel_east_mps=69.5, vel_north_mps=-393.9, vel_up_mps=0.5,
                          speed_mps=400.0, course_rad=2.97, covariance=cov, maneuver=False,
                          nis=2.5, window_statistic=12.0, status=TrackStatus.TRACKING,
                          update_count=7)  # fmt: skip


def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "mav.key"
    path.write_bytes(SECRET)
    path.chmod(0o600)
    return path


def stamp(raw: bytes) -> int:
    return int.from_bytes(raw[-12:-6], "little")


def send(port: int, datagrams: list[bytes]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for d in datagrams:
            s.sendto(d, ("127.0.0.1", port))


def wait_until(what: str, check: Callable[[], Any], proc: Proc) -> Any:
    """``check()`` once it is truthy; fails at the deadline or if the process ended."""
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        assert proc.alive(), f"{proc.name} ended:\n{proc.stderr()}"
        time.sleep(0.02)
    raise AssertionError(f"{proc.name}: no {what} in {DEADLINE_S} s:\n{proc.stderr()[-3000:]}")


def last_counters(proc: Proc) -> dict[str, Any] | None:
    lines = [ln for ln in proc.stderr().splitlines() if ln.startswith("counters {")]
    return json.loads(lines[-1].removeprefix("counters ")) if lines else None


def state_is(path: Path, expected: dict[tuple[int, int, int], int]) -> bool:
    return read_state(path) == expected  # replaced atomically: never seen half written


# -- the tracker ---------------------------------------------------------------------------------


def start_serve(group: Group, name: str, key: Path, *state: str) -> tuple[Proc, int]:
    args = ["serve", "--in", "udpin:127.0.0.1:0", "--out", f"udpout:127.0.0.1:{free_udp_port()}",
            "--config", str(TRACKER_TOML), "--set", "service.counters_interval_s=0.2",
            "--signing-key", str(key), *state]  # fmt: skip
    proc = group.start(name, args)
    return proc, proc.wait_for_port(DEADLINE_S)


def serve_counters_with(proc: Proc, frames: int) -> dict[str, Any]:
    """The first counters line that has seen ``frames`` frames (accepted or rejected)."""

    def done() -> dict[str, Any] | None:
        c = last_counters(proc)
        total = None if c is None else c["frames"] + sum(c["decode_rejected"].values())
        return c if total == frames else None

    result: dict[str, Any] = wait_until(f"counters of {frames} frames", done, proc)
    return result


def test_a_frame_captured_before_a_restart_is_a_replay_after_it(tmp_path: Path) -> None:
    key = key_file(tmp_path)
    state = tmp_path / "serve.state.json"
    uav = Codec(1, 1, signing_key=KEY, clock_usec=wall_usec)
    with Group(tmp_path) as group:
        # 1. a session: 11 ownship fixes (every 0.2 s) and 3 measurements, all signed
        serve1, port = start_serve(group, "serve1", key, "--signing-state", str(state))
        traffic, captured = [], []
        for k in range(11):
            t = k / 5
            traffic.append(ownship_frame(uav, t))
            if k % 5 == 0:
                traffic.append(measurement_frame(uav, t, None))
            if k == 5:  # what an attacker records: a fix and a measurement at t = 1 s
                captured = traffic[-2:]
        send(port, traffic)
        c1 = serve_counters_with(serve1, len(traffic))
        assert c1["frames"] == 14 and c1["decode_rejected"] == {}
        assert c1["sources"]["1/1"]["fused"] == 14
        last = stamp(traffic[-1])
        # saved while running (every counters_interval_s), not only at the stop
        wait_until("state file", lambda: state_is(state, {UAV_STREAM: last}), serve1)
        assert serve1.stop(signal.SIGTERM) == 0
        assert read_state(state) == {UAV_STREAM: last}
        assert f"signing state {state}: 0 streams loaded" in serve1.stderr()

        # 2. restarted with the state: the captured frames are replays, a new one is fused
        serve2, port = start_serve(group, "serve2", key, "--signing-state", str(state))
        assert f"signing state {state}: 1 streams loaded" in serve2.stderr()
        fresh = ownship_frame(uav, 2.2)
        send(port, [*captured, fresh])
        c2 = serve_counters_with(serve2, 3)
        assert serve2.stop(signal.SIGTERM) == 0
        final2 = serve2.counters()
        assert c2["decode_rejected"] == final2["decode_rejected"] == {"replayed": 2}
        src = final2["sources"]["1/1"]
        assert src["received"] == 1 and src["fused"] == 1  # only the new fix
        assert final2["frames"] == 1 and final2["tracks"] == 0
        assert read_state(state) == {UAV_STREAM: stamp(fresh)}

        # 3. the same capture against a tracker without that state (its default state file,
        # KEY.serve.state.json, does not exist yet): accepted and fused, the replay succeeds
        default_state = Path(f"{key}.serve.state.json")
        assert not default_state.exists()
        serve3, port = start_serve(group, "serve3", key)
        send(port, captured)
        c3 = serve_counters_with(serve3, 2)
        assert serve3.stop(signal.SIGTERM) == 0
        assert c3["decode_rejected"] == {}
        assert serve3.counters()["sources"]["1/1"]["fused"] == 2
        assert read_state(default_state) == {UAV_STREAM: stamp(captured[-1])}
        assert stat_mode(default_state) == 0o600


def stat_mode(path: Path) -> int:
    return os.stat(path).st_mode & 0o777


def test_serve_refuses_to_start_on_a_corrupt_state(tmp_path: Path) -> None:
    key = key_file(tmp_path)
    state = tmp_path / "serve.state.json"
    state.write_text('{"version": 1, "streams": [{"link_id": 0, "system_id": 1}]}')
    with Group(tmp_path) as group:
        args = ["serve", "--in", "udpin:127.0.0.1:0", "--out", "udpout:127.0.0.1:9",
                "--signing-key", str(key), "--signing-state", str(state)]  # fmt: skip
        proc = group.start("serve", args)
        assert proc.wait(DEADLINE_S) == 2
        err = proc.stderr()
        assert f"mavtrack serve: {state}: corrupt signing state" in err
        assert "listening on" not in err
        # and a state without a key is a usage error
        bad = group.start("nokey", ["serve", "--signing-state", str(state)])
        assert bad.wait(DEADLINE_S) == 2
        assert "--signing-state needs --signing-key" in bad.stderr()


# -- the station ---------------------------------------------------------------------------------


def csv_times(path: Path) -> list[int]:
    """The ``time_usec`` of every row the station wrote (flushed per row)."""
    lines = path.read_text().splitlines()[1:] if path.exists() else []
    return [int(line.split(",")[1]) for line in lines]


def start_station(group: Group, name: str, key: Path, state: Path) -> tuple[Proc, int, Path]:
    csv = group.outdir / f"{name}.csv"
    args = ["station", "--in", "udpin:127.0.0.1:0", "--csv", str(csv),
            "--signing-key", str(key), "--signing-state", str(state)]  # fmt: skip
    proc = group.start(name, args)
    return proc, proc.wait_for_port(DEADLINE_S), csv


def test_the_station_keeps_its_state_across_a_restart(tmp_path: Path) -> None:
    key = key_file(tmp_path)
    state = tmp_path / "station.state.json"
    tracker = Codec(1, 191, signing_key=KEY, clock_usec=wall_usec)
    estimates = [tracker.encode(estimate(time_usec=1_000_000 * (i + 1))) for i in range(3)]
    with Group(tmp_path) as group:
        st1, port, csv1 = start_station(group, "station1", key, state)
        send(port, estimates)
        wait_until("3 CSV rows", lambda: len(csv_times(csv1)) == 3, st1)
        assert st1.stop(signal.SIGTERM) == 0
        assert read_state(state) == {TRACKER_STREAM: stamp(estimates[-1])}

        st2, port, csv2 = start_station(group, "station2", key, state)
        fresh = tracker.encode(estimate(time_usec=9_000_000))
        send(port, [estimates[1], fresh])  # in order: the fresh row means the replay was read
        wait_until("the fresh row", lambda: 9_000_000 in csv_times(csv2), st2)
        assert st2.stop(signal.SIGTERM) == 0
        assert csv_times(csv2) == [9_000_000]  # without the state: [2_000_000, 9_000_000]
        c = st2.counters()
        assert c["rejected"]["replayed"] == 1 and c["estimates"] == 1
        assert read_state(state) == {TRACKER_STREAM: stamp(fresh)}


def test_the_station_refuses_to_start_on_a_corrupt_state(tmp_path: Path) -> None:
    key = key_file(tmp_path)
    state = tmp_path / "station.state.json"
    state.write_bytes(b"\x00" * 10)
    with Group(tmp_path) as group:
        args = ["station", "--in", "udpin:127.0.0.1:0", "--signing-key", str(key),
                "--signing-state", str(state)]  # fmt: skip
        proc = group.start("station", args)
        assert proc.wait(DEADLINE_S) == 2
        assert f"station: {state}: corrupt signing state" in proc.stderr()
        assert proc.counters() == {}
