"""Where one measurement's time goes in ``serve``: the service's own code, in this process.

``python -m mavtrack.bench.stages [--targets N] [--rounds N] [--repeats N]`` runs the bench's
traffic (:mod:`mavtrack.bench.traffic`: one ownship fix, then every target, per round) through
:meth:`TrackerService.process_datagram` with an output link that sends nowhere, first as it is
(the total), then with each stage's function wrapped in a timer (what is inside a timed call is
not counted twice: a stage's time is its own, its callees' stages taken out). Each figure is the
minimum over repeats, per measurement; the stages are then scaled to sum to the unwrapped total
(the timers' own cost is spread over them). The socket's part (receive, send) is not in here:
the ``service`` figure measures those with real processes.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from mavtrack.cli import _positive_int
from mavtrack.config import TrackerConfig
from mavtrack.frames import LocalFrame
from mavtrack.mavlink import codec
from mavtrack.ownship import OwnshipHistory
from mavtrack.service import pipeline, serve
from mavtrack.tracker import Track

from .scale import NullLink
from .traffic import make_traffic

# (owner, attribute, stage): the functions a measurement goes through, by what they do
STAGES: tuple[tuple[Any, str, str], ...] = (
    (codec.Codec, "decode", "decode"),
    (pipeline, "invalid_measurement", "validate"),
    (OwnshipHistory, "at", "ownship interpolation"),
    (LocalFrame, "to_geodetic", "geodesy: the observer"),
    (LocalFrame, "rotation_to_local", "geodesy: the observer"),
    (pipeline, "range_bearing_elevation", "measurement model"),
    (pipeline, "measurement_noise_fast", "measurement model"),
    (Track, "process", "filter step"),
    (Track, "healthy", "covariance health check"),
    (pipeline, "locate", "geodesy: the estimate"),
    (pipeline, "estimate_message", "build MAVTRACK_TRACK_ESTIMATE"),
    (pipeline, "adsb_message", "build ADSB_VEHICLE"),
    (codec.Codec, "encode", "encode (2 frames)"),
    (serve.TrackerService, "record", "tlog"),
    (pipeline.TrackerPipeline, "handle", "pipeline bookkeeping"),
    (serve.TrackerService, "process_datagram", "service bookkeeping"),
)


@dataclass(frozen=True)
class StageFigure:
    measurements: int
    total_us: float  # per measurement, unwrapped
    instrumented_us: float
    stages_us: dict[str, float]  # per measurement, scaled to total_us

    def as_dict(self) -> dict[str, Any]:
        return {
            "unit": "us per measurement (in process, no sockets)",
            "measurements": self.measurements,
            "total_us": self.total_us,
            "instrumented_us": self.instrumented_us,
            "stages_us": self.stages_us,
        }


@contextlib.contextmanager
def timed_stages(times: dict[str, float]) -> Iterator[None]:
    """Every :data:`STAGES` function wrapped to add its own time (callees' stages taken out)
    to ``times[stage]`` while in the block; the originals are put back after it."""
    stack: list[float] = []
    clock = time.perf_counter
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in STAGES]

    def wrap(f: Callable[..., Any], stage: str) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            stack.append(0.0)
            try:
                return f(*args, **kwargs)
            finally:
                dt = clock() - t0
                inner = stack.pop()
                times[stage] = times.get(stage, 0.0) + dt - inner
                if stack:
                    stack[-1] += dt

        return timed

    try:
        for (owner, name, stage), (_, _, f) in zip(STAGES, saved, strict=True):
            setattr(owner, name, wrap(f, stage))
        yield
    finally:
        for owner, name, f in saved:
            setattr(owner, name, f)


def _one_run(targets: int, rounds: int, times: dict[str, float] | None) -> tuple[float, int]:
    """Seconds for the timed rounds (after the tracks were started) and their measurements."""
    with contextlib.redirect_stderr(io.StringIO()):  # the service's event lines
        return _timed_rounds(targets, rounds, times)


def _timed_rounds(targets: int, rounds: int, times: dict[str, float] | None) -> tuple[float, int]:
    service = serve.TrackerService(TrackerConfig())
    out, addr = NullLink(), ("127.0.0.1", 5000)
    for raw in make_traffic(targets, 5, 0.2, start_s=1.0).frames:  # the tracks, started
        service.process_datagram(raw, out, addr)
    traffic = make_traffic(targets, rounds, 0.2, start_s=2.0)
    if times is not None:
        times.clear()
    t0 = time.perf_counter()
    for raw in traffic.frames:
        service.process_datagram(raw, out, addr)
    return time.perf_counter() - t0, traffic.measurements


def run_stages(targets: int = 100, rounds: int = 50, repeats: int = 5) -> StageFigure:
    totals, instrumented, runs = [], [], []
    n = 0
    for _ in range(repeats):
        seconds, n = _one_run(targets, rounds, None)
        totals.append(seconds / n * 1e6)
    for _ in range(repeats):
        times: dict[str, float] = {}
        with timed_stages(times):
            seconds, n = _one_run(targets, rounds, times)
        instrumented.append(seconds / n * 1e6)
        runs.append({k: v / n * 1e6 for k, v in times.items()})
    total = min(totals)
    stages = {k: min(r.get(k, 0.0) for r in runs) for k in runs[0]}
    scale = total / sum(stages.values())
    ordered = sorted(stages.items(), key=lambda kv: -kv[1])
    return StageFigure(n, total, min(instrumented), {k: v * scale for k, v in ordered})


def format_stages(f: StageFigure) -> str:
    lines = [
        f"{f.measurements:,} measurements: {f.total_us:.1f} us each in process "
        f"({f.instrumented_us:.1f} with the timers); by stage, scaled to the total:",
        "",
        "| stage | us per measurement | share |",
        "|---|---|---|",
    ]
    for stage, us in f.stages_us.items():
        lines.append(f"| {stage} | {us:.1f} | {us / f.total_us:.0%} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mavtrack.bench.stages", description=__doc__)
    for name, default in (("--targets", 100), ("--rounds", 50), ("--repeats", 5)):
        parser.add_argument(name, type=_positive_int, default=default)
    args = parser.parse_args(argv)
    print(format_stages(run_stages(args.targets, args.rounds, args.repeats)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
