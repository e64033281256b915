"""Figures 3 and 5: ``mavtrack serve`` on loopback, beside a bare pymavlink loop, and its memory.

Each server is a separate OS process (``python -m mavtrack serve`` or
``python -m mavtrack.bench.bare``) listening on 127.0.0.1 on a port the OS picks; this process
sends it pre-encoded MAVLink frames from one socket and receives its answers on another, both
on loopback only, every loop bounded in count and time.

- **capacity** (closed loop): at most ``window`` measurements in flight (sent, their estimate
  not yet back), so neither the kernel's buffers nor the service's queue can overflow; the
  rate is measurements over the time from the first send to the last estimate.
- **sustained** (open loop): a fixed offered rate for a fixed time, paced by the clock; zero
  loss means every measurement's estimate came back and the service dropped nothing.
- **latency**: paced at a moderate rate, the time from a measurement's send to the receipt of
  its MAVTRACK_TRACK_ESTIMATE, on this process's clock.
- **memory**: the service's peak resident set (``VmHWM`` in ``/proc/PID/status``) after a
  short and after a long run with the same targets: the difference is growth per message.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass
from typing import Any

from .loopback import Loopback, closed_loop, open_loop
from .server import Server, bare_args, serve_args, server
from .traffic import Traffic


@dataclass(frozen=True)
class ServiceSizes:
    targets: int = 100
    rounds: int = 100  # per capacity repeat: targets * rounds measurements
    repeats: int = 5
    window: int = 64
    sustained_s: float = 10.0
    latency_rate_mps: float = 100.0
    latency_measurements: int = 2000  # the same targets, measured less often
    memory_short: int = 10_000  # measurements
    memory_long: int = 60_000


@dataclass(frozen=True)
class ServiceFigure:
    serve_capacity_mps: list[float]  # one per repeat
    bare_capacity_mps: list[float]
    capacity_lost: int  # measurements without an estimate over all capacity repeats (serve)
    sustained: list[dict[str, Any]]  # each open-loop try: offered, achieved, lost, dropped
    latency_rate_mps: float
    latency_s: list[float]
    latency_lost: int
    memory_kb: dict[str, int]  # "short", "long": VmHWM
    memory_measurements: dict[str, int]

    def sustained_zero_loss_mps(self) -> float | None:
        """The highest offered rate with every estimate back, nothing dropped, and kept up
        with (estimates at 90% of the offered rate or more: no backlog growing)."""
        ok = [t["offered_mps"] for t in self.sustained if kept_up(t)]
        return max(ok) if ok else None


class _Clock:
    """Hands out traffic on one continuing UAV clock (a replayed time would be refused)."""

    def __init__(self, round_s: float = 0.2) -> None:
        self.next_s = 1.0
        self.round_s = round_s

    def traffic(self, targets: int, rounds: int, round_s: float | None = None) -> Traffic:
        from .traffic import make_traffic

        step = self.round_s if round_s is None else round_s
        tr = make_traffic(targets, rounds, step, start_s=self.next_s)
        self.next_s += rounds * step
        return tr


def _capacity(
    link: Loopback, srv: Server, clock: _Clock, sizes: ServiceSizes
) -> tuple[list[float], int]:
    rates, lost = [], 0
    warm = clock.traffic(sizes.targets, 5)  # tracks started, code paths warm
    closed_loop(link, srv.port, warm, sizes.window, 30.0)
    for _ in range(sizes.repeats):
        ex = closed_loop(
            link, srv.port, clock.traffic(sizes.targets, sizes.rounds), sizes.window, 120.0
        )
        rates.append(ex.rate_mps)
        lost += ex.lost
    return rates, lost


def run_service_figure(sizes: ServiceSizes) -> ServiceFigure:
    with Loopback() as link:
        bare_clock = _Clock()
        with server(bare_args(), link.reply_port) as bare:
            bare_rates, _ = _capacity(link, bare, bare_clock, sizes)
        link.drain()
        clock = _Clock()
        with server(serve_args(), link.reply_port) as srv:
            serve_rates, lost = _capacity(link, srv, clock, sizes)
            sustained = []
            offered = 0.9 * sorted(serve_rates)[len(serve_rates) // 2]
            for _ in range(3):
                rounds = max(1, round(offered * sizes.sustained_s / sizes.targets))
                before = _dropped_so_far(srv)
                ex = open_loop(link, srv.port, clock.traffic(sizes.targets, rounds), offered)
                sustained.append(
                    {
                        "offered_mps": offered,
                        "achieved_mps": ex.rate_mps,
                        "measurements": ex.measurements_sent,
                        "lost": ex.lost,
                        "dropped": _dropped_so_far(srv) - before,
                    }
                )
                if kept_up(sustained[-1]):
                    break
                offered *= 0.8
            link.drain()
            # the same targets (a track left unmeasured would coast and send estimates of its
            # own), each measured every targets / rate seconds of the UAV's clock
            lat_rounds = max(1, sizes.latency_measurements // sizes.targets)
            lat_traffic = clock.traffic(
                sizes.targets, lat_rounds, sizes.targets / sizes.latency_rate_mps
            )
            ex = open_loop(link, srv.port, lat_traffic, sizes.latency_rate_mps, latency=True)
            latencies, lat_lost = ex.latencies_s, ex.measurements_sent - len(ex.latencies_s)
        memory = {}
        for label, count in (("short", sizes.memory_short), ("long", sizes.memory_long)):
            mem_clock = _Clock()
            with server(serve_args(), link.reply_port) as srv:
                rounds = max(1, count // sizes.targets)
                chunk = 50
                while rounds > 0:
                    tr = mem_clock.traffic(sizes.targets, min(chunk, rounds))
                    closed_loop(link, srv.port, tr, sizes.window, 120.0)
                    rounds -= chunk
                memory[label] = srv.peak_rss_kb()
            link.drain()
    return ServiceFigure(
        serve_rates,
        bare_rates,
        lost,
        sustained,
        sizes.latency_rate_mps,
        latencies,
        lat_lost,
        memory,
        {"short": sizes.memory_short, "long": sizes.memory_long},
    )


def kept_up(t: dict[str, Any]) -> bool:
    return bool(
        t["lost"] == 0 and t["dropped"] == 0 and t["achieved_mps"] >= 0.9 * t["offered_mps"]
    )


def _dropped_so_far(srv: Server) -> int:
    """The service's queue overflows so far, from the counters line it prints on stderr.

    The line comes every ``counters_interval_s``; between lines this under-counts, but a drop
    it misses is also an estimate that never comes back, and ``kept_up`` wants none lost.
    """
    last = 0
    for line in srv.stderr_path.read_text(errors="replace").splitlines():
        if line.startswith("counters "):
            with contextlib.suppress(ValueError):
                c = json.loads(line[len("counters ") :])
                last = int(c.get("links", {}).get("in", {}).get("datagrams_dropped_overflow", 0))
    return last
