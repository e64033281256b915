"""The scale figure end to end: ``mavtrack serve`` over loopback at a few track counts.

One server process per track count (each its own sockets, its own UAV clock), all started at
once and measured in turn, repeat by repeat, by :func:`.loopback.closed_loop` (a window of
measurements in flight). Every round is one GLOBAL_POSITION_INT and one measurement per
target, so at 1 track half the datagrams are fixes and at 1,000 one in a thousand: the cost
per measurement here carries the fixes' share (``datagrams_per_measurement`` says how much),
which the in-process figure (:mod:`.scale`) times apart. Not the flatness target.
"""

from __future__ import annotations

import contextlib
import math
import statistics
from typing import Any

from mavtrack.config import TrackerConfig

from .loopback import Loopback, closed_loop
from .server import serve_args, server
from .traffic import make_traffic

ROUND_S = 0.2
WARM_ROUNDS = 3  # the two of initiation and one more


def run_scale_loopback(
    tracks: tuple[int, ...], measurements: int, repeats: int, window: int = 64
) -> dict[str, Any]:
    """Capacity of ``serve`` at each of ``tracks`` (one vehicle), as us per measurement."""
    default = TrackerConfig().track.max_tracks_per_vehicle
    bound = max(default, *tracks)
    args = serve_args()
    if bound > default:
        args += ["--set", f"track.max_tracks_per_vehicle={bound}"]
    next_s = dict.fromkeys(tracks, 1.0)
    rates: dict[int, list[float]] = {n: [] for n in tracks}
    lost = dict.fromkeys(tracks, 0)
    datagrams = dict.fromkeys(tracks, 0)
    sent = dict.fromkeys(tracks, 0)

    def traffic(n: int, rounds: int) -> Any:
        tr = make_traffic(n, rounds, ROUND_S, start_s=next_s[n])
        next_s[n] += rounds * ROUND_S
        return tr

    with contextlib.ExitStack() as stack:
        links = {n: stack.enter_context(Loopback()) for n in tracks}
        servers = {n: stack.enter_context(server(args, links[n].reply_port)) for n in tracks}
        for n in tracks:  # tracks started, code paths warm
            closed_loop(links[n], servers[n].port, traffic(n, WARM_ROUNDS), window, 60.0)
        for rep in range(repeats):
            order = tracks[rep % len(tracks) :] + tracks[: rep % len(tracks)]
            for n in order:
                tr = traffic(n, math.ceil(measurements / n))
                ex = closed_loop(links[n], servers[n].port, tr, window, 120.0)
                rates[n].append(ex.rate_mps)
                lost[n] += ex.lost
                datagrams[n] += len(tr.frames)
                sent[n] += ex.measurements_sent
    median_us = [1e6 / statistics.median(rates[n]) for n in tracks]
    return {
        "unit": "us per measurement, end to end (closed loop, fixes included)",
        "tracks": list(tracks),
        "max_tracks_per_vehicle": bound,
        "window": window,
        "repeats": repeats,
        "median_us": median_us,
        "rate_mps": [statistics.median(rates[n]) for n in tracks],
        "datagrams_per_measurement": [datagrams[n] / max(1, sent[n]) for n in tracks],
        "lost": [lost[n] for n in tracks],
        "ratio": median_us[-1] / median_us[0],
    }
