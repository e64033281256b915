"""``mavtrack serve`` as its own process against what a real link brings (issue 11, the items
about processes): a "no return" range, a flood of fresh target ids packed into a few
datagrams, a stranger's junk on a signed link, and a stranger with the UAV's own ids.

Each UAV, stranger and station here is a real UDP socket on loopback; nothing sleeps to let
traffic settle: every wait is for an event, with a deadline.
"""

from __future__ import annotations

import hashlib
import json
import signal
import socket
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mavtrack.mavlink import TRACK_ESTIMATE, Codec
from mavtrack.mavlink.signing import SigningKey
from mavtrack.service.clock import wall_usec
from tests.integration.procs import TRACKER_IDS, Group, Proc
from tests.service.conftest import measurement_frame, ownship_frame

FLT_MAX = 3.4028234663852886e38
KEY_TEXT = b"mavtrack hostile-link test key\n"
KEY = SigningKey(hashlib.sha256(KEY_TEXT.strip()).digest())


def udp_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
    return s


def port_of(s: socket.socket) -> int:
    port: int = s.getsockname()[1]
    return port


def drain(s: socket.socket, codec: Codec) -> list:
    """Every message waiting on ``s`` (non-blocking)."""
    out = []
    s.setblocking(False)
    try:
        while True:
            data = s.recv(65536)
            out += codec.decode(data).messages
    except BlockingIOError:
        pass
    finally:
        s.setblocking(True)
    return out


def wait_for(condition: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def start_serve(g: Group, name: str, out_port: int, *extra: str) -> tuple[Proc, int]:
    proc = g.start(
        name,
        ["serve", "--in", "udpin:127.0.0.1:0", "--out", f"udpout:127.0.0.1:{out_port}",
         "--config", str(Path(__file__).parents[2] / "config" / "tracker.toml"),
         "--set", "service.counters_interval_s=0.5", *extra],
    )  # fmt: skip
    return proc, proc.wait_for_port()


def fly(uav: socket.socket, port: int, codec: Codec, t0: float, t1: float, target_id: int = 1):
    for k in range(round(t0 * 5), round(t1 * 5) + 1):
        t = k / 5
        uav.sendto(ownship_frame(codec, t), ("127.0.0.1", port))
        if k % 5 == 0:
            raw = measurement_frame(codec, t, np.random.default_rng(k), target_id=target_id)
            uav.sendto(raw, ("127.0.0.1", port))


def test_a_no_return_range_is_refused_and_serve_lives_to_exit_0(tmp_path: Path) -> None:
    with Group(tmp_path) as g:
        station, uav = udp_socket(), udp_socket()
        serve, port = start_serve(g, "serve", port_of(station))
        codec = Codec(1, 1)
        fly(uav, port, codec, 0.0, 10.0)
        for value in (FLT_MAX, 1e22):
            uav.sendto(measurement_frame(codec, 10.1, None, range_m=value), ("127.0.0.1", port))
        uav.sendto(measurement_frame(codec, 10.2, None, range_sigma_m=1e30), ("127.0.0.1", port))
        fly(uav, port, codec, 10.4, 20.0)
        serve.wait_for_port()
        wait_for(lambda: '"estimates_sent": 21' in serve.stderr(), 30.0, "all 21 estimates")
        assert serve.alive()
        assert serve.stop(signal.SIGTERM) == 0
        counters = serve.counters()
    src = counters["sources"]["1/1"]
    assert src["rejected"]["range_beyond_limit"] == 2
    assert src["rejected"]["sigma_beyond_limit"] == 1
    assert src["received"] == src["fused"] + sum(src["rejected"].values()) + sum(
        src["ignored"].values()
    )


def test_fresh_target_ids_packed_in_datagrams_stay_bounded(tmp_path: Path) -> None:
    with Group(tmp_path) as g:
        station, uav = udp_socket(), udp_socket()
        serve, port = start_serve(g, "serve", port_of(station))
        codec = Codec(1, 1)
        fly(uav, port, codec, 0.0, 5.0)
        wait_for(lambda: received(serve) == 32, 30.0, "the first 5 s")
        rss_before_kb = serve.status_kb("VmHWM")
        sent = 0
        for _batch in range(6):  # 10 datagrams of ~1,000 measurements (64 kB) at a time
            for _ in range(10):
                frames = [
                    measurement_frame(codec, 5.1, None, target_id=100_000 + sent + i)
                    for i in range(1_000)
                ]
                uav.sendto(b"".join(frames), ("127.0.0.1", port))
                sent += len(frames)
            wait_for(lambda n=sent: received(serve) == 32 + n, 60.0, f"{sent} measurements")
        fly(uav, port, codec, 5.2, 20.0)  # lost_after_s later: the one-measurement tracks go
        wait_for(lambda: newest_counters(serve).get("tracks") == 1, 30.0, "the aging")
        rss_after_kb = serve.status_kb("VmHWM")
        assert serve.stop(signal.SIGTERM) == 0
        counters = serve.counters()
    print(f"peak RSS {rss_before_kb / 1024:.1f} MB before {sent} fresh ids, "
          f"{rss_after_kb / 1024:.1f} MB after")  # fmt: skip
    life = counters["lifecycle"]
    assert counters["tracks"] == 1
    assert life["tracks_evicted"] + life["tracks_expired_initiating"] == sent
    assert rss_after_kb - rss_before_kb < 10 * 1024  # before: +45 MB for 60,000 ids


def newest_counters(proc: Proc) -> dict:
    """The newest counters line on stderr (every 0.5 s here)."""
    for line in reversed(proc.stderr().splitlines()):
        if line.startswith("counters "):
            counters: dict = json.loads(line[len("counters ") :])
            return counters
    return {}


def received(proc: Proc) -> int:
    return int(newest_counters(proc).get("sources", {}).get("1/1", {}).get("received", 0))


def test_a_strangers_junk_does_not_take_the_replies_of_a_signed_link(tmp_path: Path) -> None:
    key_file = tmp_path / "key.txt"
    key_file.write_bytes(KEY_TEXT)
    key_file.chmod(0o600)
    with Group(tmp_path) as g:
        station, uav, stranger = udp_socket(), udp_socket(), udp_socket()
        serve, port = start_serve(g, "serve", port_of(station), "--signing-key", str(key_file))
        codec = Codec(1, 1, signing_key=KEY, clock_usec=wall_usec)
        rx = Codec(255, 190, signing_key=KEY, clock_usec=wall_usec)
        heard_by_uav: list = []
        k = 0
        while len([m for m in heard_by_uav if m.get_type() == "HEARTBEAT"]) < 4:
            uav.sendto(ownship_frame(codec, k / 5), ("127.0.0.1", port))
            stranger.sendto(b"\xfd\x09junk" + bytes(20), ("127.0.0.1", port))  # after the UAV
            heard_by_uav += drain(uav, rx)
            k += 1
            time.sleep(0.05)  # pacing the sender at 20 Hz, as a UAV does
            assert k < 400, "no four heartbeats reached the UAV in 20 s"
        assert serve.stop(signal.SIGTERM) == 0
        heard_by_stranger = drain(stranger, Codec(0, 0))
        raw_to_stranger = serve.counters()["links"]["in"]
    assert heard_by_stranger == []
    assert raw_to_stranger["peer_changes"] == 0


def test_a_stranger_with_the_uavs_ids_on_another_port_is_not_fused(tmp_path: Path) -> None:
    with Group(tmp_path) as g:
        station, uav, stranger = udp_socket(), udp_socket(), udp_socket()
        serve, port = start_serve(g, "serve", port_of(station))
        codec = Codec(1, 1)
        fly(uav, port, codec, 0.0, 10.0)
        wait_for(lambda: '"estimates_sent": 11' in serve.stderr(), 30.0, "11 estimates")
        forged = Codec(1, 1)  # the UAV's ids, from the stranger's port
        for k in range(20):
            t = 10.05 + k * 0.5
            raw = measurement_frame(forged, t, None, bearing_rad=0.3)  # the target 1.5 km off
            stranger.sendto(raw, ("127.0.0.1", port))
        fly(uav, port, codec, 10.2, 20.0)
        wait_for(lambda: '"estimates_sent": 21' in serve.stderr(), 30.0, "21 estimates")
        assert serve.stop(signal.SIGTERM) == 0
        counters = serve.counters()
        estimates = [m for m in drain(station, Codec(255, 190)) if m.get_type() == TRACK_ESTIMATE]
    src = counters["sources"]["1/1"]
    assert src["rejected"]["source_address_mismatch"] == 20
    assert len(estimates) == 21 and all(m.nis < 30 for m in estimates[2:])
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in estimates} == {TRACKER_IDS}
