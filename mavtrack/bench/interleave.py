"""Peers timed in rounds: one repeat of each per round, under the same load of the machine."""

from __future__ import annotations

from collections.abc import Callable

from .timing import Timing, measure


def interleaved(jobs: list[tuple[Callable[[], object], int, int]]) -> list[Timing]:
    """Time each (function, repeats, warmup) in rounds, one repeat of each per round, so that a
    change of the shared machine's load reaches mavtrack and its peer alike (timing each in
    one block, a peer's minutes and mavtrack's seconds fall at different loads)."""
    for fn, _, warmup in jobs:
        for _ in range(warmup):
            fn()
    seconds: list[list[float]] = [[] for _ in jobs]
    for round_ in range(max(n for _, n, _ in jobs)):
        for (fn, n, _), out in zip(jobs, seconds, strict=True):
            if round_ < n:
                out.extend(measure(fn, 1, warmup=0).seconds)
    return [Timing(tuple(s)) for s in seconds]


def measure_in_turn(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, Timing]:
    """:func:`interleaved` by name: each function timed once per round, no warm-up."""
    found = interleaved([(fn, repeats, 0) for fn in fns.values()])
    return dict(zip(fns, found, strict=True))
