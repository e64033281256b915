"""This process's side of a service figure: two loopback sockets, and bounded exchanges of
pre-encoded frames with a server (a closed loop with a window in flight, an open loop at a rate).
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from mavtrack.mavlink import Codec

from .traffic import ESTIMATE_ID, Traffic, message_id

BUFFER_BYTES = 4 * 1024 * 1024


class Loopback:
    """This process's two sockets: ``tx`` sends to the server, ``rx`` gets its answers."""

    def __init__(self) -> None:
        self.rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for sock in (self.rx, self.tx):
            for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
                sock.setsockopt(socket.SOL_SOCKET, opt, BUFFER_BYTES)
        self.rx.bind(("127.0.0.1", 0))
        self.rx.setblocking(False)
        self.tx.setblocking(False)
        self.reply_port: int = self.rx.getsockname()[1]

    def close(self) -> None:
        self.rx.close()
        self.tx.close()

    def __enter__(self) -> Loopback:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def drain(self) -> list[tuple[float, bytes]]:
        """Every datagram waiting on ``rx``, with its receipt time."""
        got: list[tuple[float, bytes]] = []
        while True:
            try:
                data = self.rx.recv(65535)
            except BlockingIOError:
                return got
            got.append((time.perf_counter(), data))


@dataclass
class Exchange:
    """What one bounded exchange with a server measured."""

    measurements_sent: int = 0
    estimates_received: int = 0
    first_send_s: float = 0.0
    last_estimate_s: float = 0.0
    latencies_s: list[float] = field(default_factory=list)

    @property
    def lost(self) -> int:
        return self.measurements_sent - self.estimates_received

    @property
    def rate_mps(self) -> float:
        elapsed = self.last_estimate_s - self.first_send_s
        return self.estimates_received / elapsed if elapsed > 0 else 0.0


def closed_loop(
    link: Loopback, port: int, traffic: Traffic, window: int, timeout_s: float
) -> Exchange:
    """Send with at most ``window`` measurements in flight; stop when all came back."""
    ex = Exchange()
    dest = ("127.0.0.1", port)
    frames, is_meas = traffic.frames, traffic.measurement
    total = traffic.measurements
    i, n = 0, len(frames)
    ex.first_send_s = time.perf_counter()
    deadline = ex.first_send_s + timeout_s
    last_progress = ex.first_send_s
    while ex.estimates_received < total:
        while i < n and ex.measurements_sent - ex.estimates_received < window:
            link.tx.sendto(frames[i], dest)
            ex.measurements_sent += is_meas[i]
            i += 1
        ready, _, _ = select.select([link.rx], [], [], 0.05)
        now = time.perf_counter()
        if ready:
            for t, data in link.drain():
                if message_id(data) == ESTIMATE_ID:  # not the heartbeats, counters, ADS-B
                    ex.estimates_received += 1
                    ex.last_estimate_s = t
                    last_progress = t
        if now > deadline or now - last_progress > 2.0:
            break  # lost: what did not come back is counted as lost
    return ex


def open_loop(
    link: Loopback,
    port: int,
    traffic: Traffic,
    rate_mps: float,
    latency: bool = False,
    settle_s: float = 1.0,
) -> Exchange:
    """Send at ``rate_mps`` measurements per second (frames spread evenly), then wait until
    answers stop coming for ``settle_s``. With ``latency``, time each measurement's estimate."""
    ex = Exchange()
    dest = ("127.0.0.1", port)
    frames, is_meas = traffic.frames, traffic.measurement
    frame_interval_s = traffic.measurements / len(frames) / rate_mps
    codec = Codec(0, 0)
    sent_at: dict[tuple[int, int], float] = {}
    meas_keys = traffic.keys
    start = time.perf_counter()
    ex.first_send_s = start
    i, n = 0, len(frames)
    end_s = float("inf")
    # a backlog still draining is waited for (late is not lost), up to a bound
    hard_end_s = start + len(frames) * frame_interval_s + 30.0
    while True:
        now = time.perf_counter()
        while i < n and start + i * frame_interval_s <= now:
            link.tx.sendto(frames[i], dest)
            if is_meas[i]:
                ex.measurements_sent += 1
                if latency:
                    sent_at[meas_keys[i]] = time.perf_counter()
            i += 1
        if i == n and end_s == float("inf"):
            end_s = now + settle_s
        if i == n and ex.last_estimate_s > 0:
            end_s = max(end_s, min(ex.last_estimate_s + settle_s, now + settle_s, hard_end_s))
        if now > end_s or ex.estimates_received >= traffic.measurements:
            break
        due = start + i * frame_interval_s if i < n else end_s
        ready, _, _ = select.select([link.rx], [], [], max(0.0, min(due - now, 0.05)))
        if ready:
            for t, data in link.drain():
                if message_id(data) != ESTIMATE_ID:
                    continue
                ex.estimates_received += 1
                ex.last_estimate_s = t
                if latency:
                    for frame in codec.decode(data).frames:
                        m = frame.message
                        key = (int(m.target_id), int(m.time_usec))
                        if key in sent_at:
                            ex.latencies_s.append(t - sent_at.pop(key))
    return ex


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0-100), linear between order statistics; NaN if empty."""
    if not values:
        return float("nan")
    s = sorted(values)
    pos = (len(s) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)
