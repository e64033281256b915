"""The scale figure: the service's cost per measurement for 1 to 1,000 concurrent tracks, and
for several vehicles on one service at the same total tracks.

What is timed is :meth:`TrackerService.process_datagram`, the code ``serve`` runs for each
datagram (decode, pipeline, both answers encoded), in-process, with a null output link, on the
simulator's pre-encoded MAVLink 2 datagrams (:func:`mavtrack.bench.traffic.make_traffic`). Each
round, every vehicle sends one GLOBAL_POSITION_INT (untimed, its cost kept as ``ownship_us``)
and then its targets are measured round-robin across all tracks (timed, per measurement).
The first two rounds start the tracks (two-point initiation): timed apart (``initiation_us``),
then a warm-up; every timed measurement must be fused into an existing track (counted).
The cases live in one process and take turns, a slice of measurements each (a shared
machine's load shifts: every case sees the same), ``block_measurements`` each per repeat; GC
is collected before each repeat and off while it runs (:mod:`.timing`'s rule). The median
over repeats is the figure. Nothing here asserts a time.

The target, chosen before measuring: a track is found by a dict lookup and aged at a fix by
the front of its queues, so the cost per measurement has no term in the number of tracks; at
1,000 tracks it may be at most 1.5x the cost at 1 track (the margin is cache and allocator
effects of a larger live set); more is a growth term. The same for 16 vehicles against one at
1,000 tracks (a vehicle is a dict lookup too).

The track table's bound is ``track.max_tracks_per_vehicle`` (256 by default, per key space):
1,000 tracks of one vehicle do not fit. The timed cases run with the bound raised to hold
them (``bound`` in the JSON says so); the default is run apart as ``default_bound`` to show
what it does to 1,000 tracks of one vehicle measured round-robin.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import io
import math
import statistics
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from mavtrack.config import TrackerConfig, from_overrides
from mavtrack.mavlink import TARGET_MEASUREMENT, Codec
from mavtrack.service.serve import TrackerService
from mavtrack.service.udp import Address, LinkCounters

from .traffic import make_traffic

ROUND_S = 0.2  # each track measured at 5 Hz of the UAV's clock
INITIATION_ROUNDS = 2  # two-point initiation: the first two measurements of a track
FLAT_RATIO = 1.5  # the target: cost at the most tracks (vehicles) over the fewest
VEHICLE_LAG_S = 7.3  # between one vehicle's place and time on the path and the next one's


@dataclass(frozen=True)
class ScaleSizes:
    tracks: tuple[int, ...] = (1, 10, 100, 1000)
    vehicles: tuple[int, ...] = (1, 4, 16)
    vehicle_tracks: int = 1000  # the total tracks of the vehicles figure
    block_measurements: int = 1000  # per case per repeat
    slice_measurements: int = 100  # the cases take turns at this grain (a shared machine)
    repeats: int = 15
    warmup_rounds: int = 3
    # (tracks of one vehicle, max_tracks_per_vehicle or None for the default): run, untimed
    # in the target, to show what the bound does to more tracks than it holds
    over_bound: tuple[int, int | None] | None = (1000, None)
    loopback_tracks: tuple[int, ...] = (1, 1000)  # end to end through serve; () for none
    loopback_measurements: int = 2000
    loopback_repeats: int = 5


QUICK_SCALE = ScaleSizes(
    block_measurements=200,
    slice_measurements=50,
    repeats=5,
    loopback_measurements=1000,
    loopback_repeats=3,
)


class NullLink:
    """An output link that sends nowhere: it counts what it is given."""

    def __init__(self) -> None:
        self._counters = LinkCounters()

    @property
    def counters(self) -> LinkCounters:
        return self._counters

    @property
    def local_address(self) -> Address:
        return ("0.0.0.0", 0)

    @property
    def peer(self) -> Address | None:
        return None

    def send(self, data: bytes) -> bool:
        self._counters.datagrams_sent += 1
        self._counters.bytes_sent += len(data)
        return True

    async def recv(self) -> tuple[bytes, Address]:
        raise OSError("a null link receives nothing")

    def pending(self) -> int:
        return 0

    def take_waiting(self, limit: int) -> int:
        return 0

    def answer(self, addr: Address) -> bool:
        return True

    def refresh_kernel_drops(self) -> int | None:
        return None

    def close(self) -> None:
        pass

    async def aclose(self) -> None:
        pass

    async def __aenter__(self) -> NullLink:
        return self

    async def __aexit__(self, *exc: object) -> None:
        pass


Datagram = tuple[bytes, Address]


@dataclass(frozen=True)
class Round:
    fixes: list[Datagram]  # one per vehicle
    measurements: list[Datagram]  # round-robin across every vehicle's targets


def split(total: int, parts: int) -> list[int]:
    """``total`` tracks over ``parts`` vehicles, as even as whole numbers go."""
    return [total // parts + (j < total % parts) for j in range(parts)]


def vehicle_rounds(tracks: int, vehicles: int, rounds: int, start_s: float = 1.0) -> list[Round]:
    """``rounds`` rounds of ``vehicles`` UAVs (system ids 1..V, each its own address, its own
    ownship and its own targets 1..n) with ``tracks`` targets in all. Vehicle j flies the
    simulator's path ``j * VEHICLE_LAG_S`` later on its own clock: each is somewhere else
    (146 m apart) at its own times, as distinct vehicles are."""
    if vehicles < 1 or tracks < vehicles:
        raise ValueError(f"need 1 <= vehicles <= tracks, got {vehicles}, {tracks}")
    reader = Codec(0, 0)
    per: list[list[list[bytes]]] = []  # vehicle, round, [fix, measurements...]
    for j, n in enumerate(split(tracks, vehicles)):
        tr = make_traffic(n, rounds, ROUND_S, start_s + j * VEHICLE_LAG_S)
        frames = tr.frames
        if j > 0:  # the simulator's UAV is system 1: the others re-encoded with their own id
            codec = Codec(j + 1, 1)
            frames = [codec.encode(reader.decode(f).frames[0].message) for f in frames]
        per.append([frames[r * (n + 1) : (r + 1) * (n + 1)] for r in range(rounds)])
    addresses = [("127.0.0.1", 14550 + j) for j in range(vehicles)]
    out = []
    for r in range(rounds):
        fixes = [(per[j][r][0], addresses[j]) for j in range(vehicles)]
        meas = [
            (per[j][r][1 + k], addresses[j])
            for k in range(max(len(p[r]) - 1 for p in per))
            for j in range(vehicles)
            if k < len(per[j][r]) - 1
        ]
        out.append(Round(fixes, meas))
    return out


def fused_measurements(service: TrackerService) -> int:
    return sum(s.fused_by[TARGET_MEASUREMENT] for s in service.pipeline.sources.values())


Item = tuple[bytes, Address, bool]  # a datagram, its sender, whether it is a measurement


@dataclass
class Case:
    """One service and its traffic, flattened (each round's fixes, then its measurements) and
    consumed in order, a slice at a time; every datagram timed on its own."""

    label: str
    tracks: int
    vehicles: int
    cfg: TrackerConfig
    rounds: list[Round]
    service: TrackerService = field(init=False)
    items: list[Item] = field(init=False)
    link: NullLink = field(default_factory=NullLink)
    cursor: int = 0
    meas_s: list[float] = field(default_factory=list)  # per repeat: s per measurement
    fix_s: list[float] = field(default_factory=list)  # per repeat with a fix: s per fix
    initiation_s: list[float] = field(default_factory=list)  # per initiation round
    timed: int = 0  # measurements timed
    fused_before: int = 0
    estimates_before: int = 0
    evicted_before: int = 0
    _sums: list[float] = field(default_factory=lambda: [0.0, 0.0, 0, 0])

    def __post_init__(self) -> None:
        self.service = TrackerService(self.cfg)
        self.items = [
            item
            for rnd in self.rounds
            for item in (
                *((d, a, False) for d, a in rnd.fixes),
                *((d, a, True) for d, a in rnd.measurements),
            )
        ]

    def run(self, measurements: int) -> None:
        """The next ``measurements`` measurements and the fixes before them, each timed and
        summed into the current repeat."""
        pd, link, clock = self.service.process_datagram, self.link, time.perf_counter
        items, i = self.items, self.cursor
        meas_s = fix_s = 0.0
        n_meas = n_fix = 0
        while n_meas < measurements:
            if i == len(items):
                raise RuntimeError(f"{self.label}: the traffic ran out")  # a sizing bug
            data, addr, is_meas = items[i]
            t0 = clock()
            pd(data, link, addr)
            dt = clock() - t0
            if is_meas:
                meas_s += dt
                n_meas += 1
            else:
                fix_s += dt
                n_fix += 1
            i += 1
        self.cursor = i
        sums = self._sums
        sums[0] += meas_s
        sums[1] += fix_s
        sums[2] += n_meas
        sums[3] += n_fix

    def close_repeat(self, keep: bool = True) -> None:
        """The current repeat's sums as one sample each (``keep``), then zeroed."""
        meas_s, fix_s, n_meas, n_fix = self._sums
        if keep:
            self.meas_s.append(meas_s / n_meas)
            if n_fix:
                self.fix_s.append(fix_s / n_fix)
            self.timed += int(n_meas)
        self._sums = [0.0, 0.0, 0, 0]

    def checks(self) -> dict[str, Any]:
        """What the timed part did: every measurement fused, one estimate each, no track
        started, evicted or lost."""
        p = self.service.pipeline
        fused = fused_measurements(self.service) - self.fused_before
        estimates = p.estimates_sent - self.estimates_before
        tracking = sum(
            1
            for v in p.vehicles.values()
            for k in v.tracks.ids()
            if (t := v.tracks.get(k)) is not None and t.state is not None
        )
        return {
            "timed": self.timed,
            "fused": fused,
            "estimates": estimates,
            "tracks": p.track_count,
            "tracking": tracking,
            "vehicles": len(p.vehicles),
            "evicted": p.lifecycle["tracks_evicted"] - self.evicted_before,
            "lifecycle": dict(p.lifecycle),
            "fused_all": fused == estimates == self.timed and tracking == self.tracks,
        }


def _config(max_tracks: int | None) -> TrackerConfig:
    over = [] if max_tracks is None else [f"track.max_tracks_per_vehicle={max_tracks}"]
    return from_overrides(TrackerConfig, over)


def _case(label: str, tracks: int, vehicles: int, cfg: TrackerConfig, sizes: ScaleSizes) -> Case:
    timed = sizes.repeats * _slices(sizes) * sizes.slice_measurements
    total = INITIATION_ROUNDS + sizes.warmup_rounds + math.ceil(timed / tracks)
    return Case(label, tracks, vehicles, cfg, vehicle_rounds(tracks, vehicles, total))


def run_scale(sizes: ScaleSizes = ScaleSizes()) -> dict[str, Any]:
    """Measure the figure; returns its JSON (see the module's docstring). The services' log
    lines (track events, rate limited) are dropped: the checks count what happened."""
    with contextlib.redirect_stderr(io.StringIO()):
        out = _in_process(sizes)
    out["loopback"] = None
    if sizes.loopback_tracks:
        from .scale_loopback import run_scale_loopback

        out["loopback"] = run_scale_loopback(
            sizes.loopback_tracks, sizes.loopback_measurements, sizes.loopback_repeats
        )
    return out


def _in_process(sizes: ScaleSizes) -> dict[str, Any]:
    default_bound = TrackerConfig().track.max_tracks_per_vehicle
    most = max((*sizes.tracks, sizes.vehicle_tracks // min(sizes.vehicles)))
    bound = max(default_bound, most)
    cfg = _config(bound if bound > default_bound else None)
    cases = [_case(f"tracks={n}", n, 1, cfg, sizes) for n in sizes.tracks]
    for v in sizes.vehicles:
        n = sizes.vehicle_tracks
        same = next((c for c in cases if c.tracks == n and c.vehicles == v), None)
        if same is None:
            cases.append(_case(f"vehicles={v}", n, v, cfg, sizes))
    over = None
    if sizes.over_bound is not None:
        n, cap = sizes.over_bound
        over = _case("over_bound", n, 1, _config(cap), sizes)
    everyone = cases + ([over] if over is not None else [])
    for c in everyone:  # initiation, timed apart round by round, then the warm-up
        for _ in range(INITIATION_ROUNDS):
            c.run(c.tracks)
            c.close_repeat()
            c.initiation_s.append(c.meas_s.pop())
            c.fix_s.pop()
            c.timed = 0
        c.run(sizes.warmup_rounds * c.tracks)
        c.close_repeat(keep=False)
        c.fused_before = fused_measurements(c.service)
        c.estimates_before = c.service.pipeline.estimates_sent
        c.evicted_before = c.service.pipeline.lifecycle["tracks_evicted"]
    for rep in range(sizes.repeats):  # the cases take turns, slice by slice
        gc.collect()
        gc.disable()
        try:
            k = rep % len(everyone)
            turn = everyone[k:] + everyone[:k]
            for _ in range(_slices(sizes)):
                for c in turn:
                    c.run(sizes.slice_measurements)
        finally:
            gc.enable()
        for c in everyone:
            c.close_repeat()
    return _json(sizes, cases, over, bound, default_bound)


def _slices(sizes: ScaleSizes) -> int:
    return math.ceil(sizes.block_measurements / sizes.slice_measurements)


def _us(values: list[float]) -> float:
    return float(statistics.median(values)) * 1e6


def _json(
    sizes: ScaleSizes, cases: list[Case], over: Case | None, bound: int, default_bound: int
) -> dict[str, Any]:
    def find(tracks: int, vehicles: int) -> Case:
        return next(c for c in cases if c.tracks == tracks and c.vehicles == vehicles)

    by_tracks = [find(n, 1) for n in sizes.tracks]
    by_vehicles = [find(sizes.vehicle_tracks, v) for v in sizes.vehicles]
    median = {f"tracks={c.tracks}": _us(c.meas_s) for c in by_tracks}
    median.update({f"vehicles={c.vehicles}": _us(c.meas_s) for c in by_vehicles})
    first_t, last_t = by_tracks[0], by_tracks[-1]
    first_v, last_v = by_vehicles[0], by_vehicles[-1]
    checks = {c.label: c.checks() for c in cases}
    out: dict[str, Any] = {
        "unit": "us per measurement",
        "timed": "TrackerService.process_datagram in-process (decode, pipeline, both answers "
        "encoded; null output link), each datagram on its own, measurements only; GC off",
        "principle": f"no per-measurement term in the number of tracks or vehicles: the "
        f"most over the fewest at most {FLAT_RATIO}x",
        "round_s": ROUND_S,
        "block_measurements": sizes.block_measurements,
        "slice_measurements": sizes.slice_measurements,
        "repeats": sizes.repeats,
        "tracks": list(sizes.tracks),
        "median_us": [_us(c.meas_s) for c in by_tracks],
        "repeats_us": [[s * 1e6 for s in c.meas_s] for c in by_tracks],
        "vehicles": list(sizes.vehicles),
        "vehicles_tracks": sizes.vehicle_tracks,
        "vehicles_split": [split(sizes.vehicle_tracks, v) for v in sizes.vehicles],
        "vehicles_median_us": [_us(c.meas_s) for c in by_vehicles],
        "median": median,
        "ratio": {
            last_t.label: _us(last_t.meas_s) / _us(first_t.meas_s),
            f"vehicles={last_v.vehicles}": _us(last_v.meas_s) / _us(first_v.meas_s),
        },
        "ownship_us": {c.label: _us(c.fix_s) for c in cases},
        "initiation_us": {c.label: [s * 1e6 for s in c.initiation_s] for c in cases},
        "bound": {
            "default_max_tracks_per_vehicle": default_bound,
            "used_max_tracks_per_vehicle": bound,
            "raised": bound > default_bound,
        },
        "checks": checks,
        "fused_all": all(ch["fused_all"] for ch in checks.values()),
    }
    if over is not None:
        ch = over.checks()
        cap = over.cfg.track.max_tracks_per_vehicle
        out["over_bound"] = {
            "tracks_offered": over.tracks,
            "max_tracks_per_vehicle": cap,
            "is_default": cap == default_bound,
            "median_us": _us(over.meas_s),
            "tracks_held": ch["tracks"],
            "tracking": ch["tracking"],
            "tracks_evicted_per_measurement": ch["evicted"] / max(1, ch["timed"]),
            "checks": ch,
        }
    return out


def write_scale_figure(fig_json: dict[str, Any], path: Path) -> Path:
    """The curve (us per measurement against tracks, and against vehicles at the same total
    tracks) as a PNG; RuntimeError without matplotlib (an optional extra)."""
    from mavtrack.evaluation.plots import new_figure, save_figure

    fig = new_figure(figsize=(9.0, 3.6))
    left, right = fig.subplots(1, 2, sharey=True)
    tracks, med = fig_json["tracks"], fig_json["median_us"]
    for i, (n, reps) in enumerate(zip(tracks, fig_json["repeats_us"], strict=True)):
        label = "each repeat" if i == 0 else None
        left.plot([n] * len(reps), reps, ".", color="0.6", markersize=4, label=label)
    left.plot(tracks, med, "o-", label="in-process, median")
    left.axhline(
        FLAT_RATIO * med[0], color="C3", ls="--", lw=1, label=f"target: {FLAT_RATIO}x 1 track"
    )
    lb = fig_json.get("loopback")
    if lb:
        left.plot(lb["tracks"], lb["median_us"], "s", label="serve on loopback (fixes incl.)")
    ratio = med[-1] / med[0]
    left.set_title(f"{tracks[-1]:,} tracks over {tracks[0]:,}: {ratio:.2f}x", fontsize=9)
    left.set_xscale("log")
    left.set_xlabel("concurrent tracks (one vehicle)")
    left.set_ylabel(fig_json["unit"])
    left.set_ylim(bottom=0)
    left.legend(fontsize=8, loc="lower left")
    left.grid(True, alpha=0.3)
    veh = fig_json["vehicles"]
    right.plot(veh, fig_json["vehicles_median_us"], "o-", color="C2", label="in-process, median")
    right.axhline(FLAT_RATIO * fig_json["vehicles_median_us"][0], color="C3", ls="--", lw=1)
    vmed = fig_json["vehicles_median_us"]
    right.set_title(f"{veh[-1]} vehicles over {veh[0]}: {vmed[-1] / vmed[0]:.2f}x", fontsize=9)
    right.set_xscale("log", base=2)
    right.set_xticks(veh, [str(v) for v in veh])
    right.set_xlabel(f"vehicles ({fig_json['vehicles_tracks']:,} tracks in all)")
    right.grid(True, alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path)
    return path


def main(argv: list[str] | None = None) -> int:
    import json

    ap = argparse.ArgumentParser(prog="python -m mavtrack.bench.scale", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="smaller blocks, fewer repeats")
    ap.add_argument("--no-loopback", action="store_true", help="in-process only")
    ap.add_argument("--json", type=Path, help="write the figure's JSON here")
    ap.add_argument("--plot", type=Path, help="write the curve as a PNG here")
    ap.add_argument(
        "--from", dest="source", type=Path, help="plot this JSON (or a bench --json report's)"
    )
    args = ap.parse_args(argv)
    if args.source is not None:
        data = json.loads(args.source.read_text())
        fig_json = data.get("figures", {}).get("scale", data)
    else:
        sizes = QUICK_SCALE if args.quick else ScaleSizes()
        if args.no_loopback:
            sizes = replace(sizes, loopback_tracks=())
        fig_json = run_scale(sizes)
        text = json.dumps(fig_json, indent=2)
        if args.json is not None:
            args.json.write_text(text + "\n")
        else:
            print(text)
    if args.plot is not None:
        print(f"wrote {write_scale_figure(fig_json, args.plot)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
