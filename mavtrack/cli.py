"""Command line: argument parsing only; the work is done by the packages it calls.

Each command imports what it uses inside its own function: this module's imports are the
standard library's and mavtrack's lightest modules, so ``mavtrack --help`` loads neither numpy
nor pydantic nor the MAVLink dialect, and ``mavtrack serve`` no plotting, simulation or
evaluation (tests/test_lazy_imports.py keeps it so).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Final

from . import __version__
from .errors import ConfigError
from .progress import ProgressLine
from .shipped import DEFAULT_SCENARIO, ScenarioNotFound, resolve_scenario

if TYPE_CHECKING:
    from .config import TrackerConfig
    from .mavlink.signing import SigningKey


def _scenario(args: argparse.Namespace) -> int:
    from .config import load_scenario
    from .evaluation.report import format_table, to_json
    from .scenario_runs import run_scenario, scenario_stats

    cfg = load_scenario(args.file, args.set)
    _plots_need_matplotlib(args)
    _check_scheduler(args, figures_need_runs=True)
    with _progress_line(MONTE_CARLO_PROGRESS_DELAY_S) as line:
        on_step = _monte_carlo_steps(line, f"scenario {cfg.name} ({args.runs} runs)")
        # the figures need every run's arrays; the tables only statistics, a chunk at a time
        whole = None
        if args.plots is not None:
            whole = run_scenario(cfg, args.runs, args.seed, on_step=on_step)
        stats = whole or scenario_stats(
            cfg, args.runs, args.seed, scheduler=args.scheduler, on_step=on_step
        )
    report = to_json(stats)
    print(format_table(report))
    if args.json is not None:
        _write_json(args.json, report)
    if whole is not None:
        from .evaluation.plots import write_figures

        for path in write_figures(whole, args.plots):
            print(f"wrote {path}")
    return 0


def _check_scheduler(args: argparse.Namespace, figures_need_runs: bool) -> None:
    """--scheduler: Dask's distributed installed, and no --plots that needs every run here."""
    if args.scheduler is None:
        return
    from .evaluation.dask_runs import missing_distributed

    why = missing_distributed()
    if why is not None:
        raise ValueError(why)
    if figures_need_runs and args.plots is not None:
        raise ValueError(
            "--plots draws every run, so the runs are made in this process: "
            "leave out --scheduler (or --plots)"
        )


def _compare(args: argparse.Namespace) -> int:
    from .config import load_scenario
    from .evaluation.compare import comparison_json, format_comparison
    from .scenario_runs import compare

    args.files = _scenario_files(args.files, args.set)
    _plots_need_matplotlib(args)
    _check_scheduler(args, figures_need_runs=args.sweep is None)  # a sweep's figure needs none
    if args.sweep is not None:
        return _sweep(args)
    reports: list[dict[str, object]] = []
    with _progress_line(MONTE_CARLO_PROGRESS_DELAY_S) as line:
        for i, file in enumerate(args.files, start=1):
            cfg = load_scenario(file, args.set)
            where = f"compare {i}/{len(args.files)} {cfg.name} ({args.runs} runs)"
            comparison = compare(
                cfg, args.runs, args.seed, on_step=_monte_carlo_steps(line, where),
                keep_runs=args.plots is not None, scheduler=args.scheduler,
            )  # fmt: skip
            line.clear()  # the table goes to the same terminal
            print(format_comparison(comparison), end="\n\n", flush=True)
            reports += comparison_json(comparison)
            if args.plots is not None:
                from .evaluation.compare_plots import write_comparison_figures

                for path in write_comparison_figures(comparison, args.plots):
                    print(f"wrote {path}")
    if args.json is not None:
        _write_json(args.json, reports)
    return 0


def _plots_need_matplotlib(args: argparse.Namespace) -> None:
    """--plots without matplotlib (an optional extra): one line on stderr, then the command
    does everything else (--plots dropped), exit 0."""
    from .evaluation.plots import missing_matplotlib

    missing = None if args.plots is None else missing_matplotlib()
    if missing is not None:
        print(f"mavtrack {args.command}: --plots skipped: {missing}", file=sys.stderr)
        args.plots = None


def _scenario_files(files: list[Path], overrides: list[str]) -> list[Path]:
    """The scenarios among ``files``, each checked before any run starts (a bad one stops the
    command at once, not after the others have run), a recorded target's recording too; the
    tracker's own configuration, which a glob like ``config/*.toml`` takes in, is skipped with
    a note."""
    import tomllib

    from mavtrack.config import TrackerConfig, load_scenario
    from mavtrack.sim.scenario import (
        recorded_target,  # the CLI is a composition root: it may import sim
    )

    tracker_tables = set(TrackerConfig.model_fields)
    scenarios: list[Path] = []
    for file in files:
        try:
            tables = set(tomllib.loads(Path(file).read_text()))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            tables = set()  # load_scenario reports it, naming the file
        if tables and tables <= tracker_tables:
            print(f"skipping {file}: a tracker configuration, not a scenario", file=sys.stderr)
            continue
        recorded_target(load_scenario(file, overrides))  # a ConfigError naming the file's key
        scenarios.append(file)
    if not scenarios:
        raise ConfigError("no scenario among the files given")
    return scenarios


def _sweep(args: argparse.Namespace) -> int:
    from .config import load_scenario
    from .evaluation.sweep import format_sweep, label, parse_sweep, sweep_json
    from .scenario_runs import compare

    sweep = parse_sweep(args.sweep)  # a ValueError says what is wrong with it
    reports: list[dict[str, object]] = []
    with _progress_line(MONTE_CARLO_PROGRESS_DELAY_S) as line:
        n_files, n_values = len(args.files), len(sweep.values)
        for i, file in enumerate(args.files, start=1):
            comparisons = []
            for j, v in enumerate(sweep.values, start=1):
                cfg = load_scenario(file, [*args.set, sweep.override(v)])
                where = (
                    f"compare {i}/{n_files} {cfg.name}, {sweep.key}={label(v)} ({j}/{n_values}, "
                    f"{args.runs} runs)"
                )
                on_step = _monte_carlo_steps(line, where)
                comparison = compare(
                    cfg, args.runs, args.seed, on_step=on_step, keep_runs=False,
                    scheduler=args.scheduler,
                )  # fmt: skip
                comparisons.append(comparison)
            line.clear()  # the table goes to the same terminal
            print(format_sweep(sweep, comparisons), end="\n\n", flush=True)
            reports += sweep_json(sweep, comparisons)
            if args.plots is not None:
                from .evaluation.compare_plots import write_sweep_figure

                labels = [label(v) for v in sweep.values]
                print(f"wrote {write_sweep_figure(sweep.key, labels, comparisons, args.plots)}")
    if args.json is not None:
        _write_json(args.json, reports)
    return 0


# a run that ends sooner shows no progress line (on stderr, and only if it is a terminal)
MONTE_CARLO_PROGRESS_DELAY_S = 3.0
REPLAY_PROGRESS_DELAY_S = 1.0


def _progress_line(delay_s: float) -> ProgressLine:
    """A progress line on stderr (mavtrack.progress: a terminal's only), a line a second after
    ``delay_s``; the clock is read here, the composition root, and handed to it."""
    return ProgressLine(sys.stderr, time.monotonic(), delay_s=delay_s, elapsed=True)


def _monte_carlo_steps(line: ProgressLine, where: str) -> Callable[[str, int, int], None] | None:
    """What mavtrack.scenario_runs tells how far it is (None without a line to show it on):
    ``scenario scenario2 (100 runs): imm step 300/601 [4 s]``."""
    if not line.enabled:
        return None

    def on_step(stage: str, done: int, total: int) -> None:
        what = (
            f"drawing runs {done}/{total}" if stage == "draw"
            else f"runs done {done}/{total}" if stage == "runs"
            else f"{stage} step {done}/{total}"
        )  # fmt: skip
        line.update(time.monotonic(), f"{where}: {what}")

    return on_step


def _replay_records(line: ProgressLine) -> Callable[[int, int, int], None]:
    """``replay: 120000 records, 35.2/120.0 MB (29%) [3 s]``, from mavtrack.replay's counts."""

    def on_record(records: int, read: int, size: int) -> None:
        line.update(
            time.monotonic(),
            lambda: (
                f"replay: {records} records, {read / 1e6:.1f}/{size / 1e6:.1f} MB "
                f"({read / max(size, 1):.0%})"
            ),
        )

    return on_record


def _write_json(path: Path, data: object, *, allow_nan: bool = False) -> None:
    """``data`` as JSON at ``path``. Strict JSON by default: the reports (scenario, compare,
    sweep) give a non-finite value as null, so a NaN or an infinity here is a bug, refused
    before anything is written. ``allow_nan`` for what holds them as data: a replay's estimates
    (the wire's NaN is its "unknown") and the bench's (no latency measured)."""
    try:
        text = json.dumps(data, indent=1, allow_nan=allow_nan)
    except ValueError as exc:
        raise ValueError(f"{path}: not written: {exc} (a NaN or an infinity in it)") from exc
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text + "\n", encoding="utf-8")
    print(f"wrote {path}")


def _tracker_config(args: argparse.Namespace) -> TrackerConfig:
    """--config (or the built-in defaults, which are config/tracker.toml's), then --set."""
    from .config import load_tracker

    return load_tracker(args.config, args.set)


def _signing_key(args: argparse.Namespace) -> SigningKey | None:
    """The key from --signing-key, its warnings on stderr (the key itself never printed)."""
    if args.signing_key is None:
        return None
    from .mavlink.signing import load_key

    key = load_key(args.signing_key)
    for warning in key.warnings:
        print(f"mavtrack {args.command}: warning: {warning}", file=sys.stderr)
    return key


def _signing_state(args: argparse.Namespace) -> Path | None:
    """--signing-state, by default next to the key: KEY.serve.state.json, KEY.station.state.json
    (one per command, so a tracker and a station sharing a key never share a state file)."""
    if args.signing_key is None:
        if args.signing_state is not None:
            raise ValueError("--signing-state needs --signing-key")
        return None
    if args.signing_state is not None:
        return Path(args.signing_state)
    return Path(f"{args.signing_key}.{args.command}.state.json")


def _sim(args: argparse.Namespace) -> int:
    from mavtrack.config import load_scenario
    from mavtrack.sim.uav import main

    cfg = load_scenario(args.scenario, args.set)
    key = _signing_key(args)
    return main(
        cfg,
        args.out,
        args.speed,
        args.seed,
        args.tlog,
        args.truth,
        signing_key=key,
        ownship_tlog=args.ownship_tlog,
        sensor_messages=args.sensor_messages,
    )


def _serve(args: argparse.Namespace) -> int:
    from .service.serve import main

    key, state = _signing_key(args), _signing_state(args)
    return main(
        _tracker_config(args), args.listen, args.out, args.tlog, signing_key=key,
        signing_state=state,
    )  # fmt: skip


def _station(args: argparse.Namespace) -> int:
    from mavtrack.sim.station import main

    key, state = _signing_key(args), _signing_state(args)
    return main(
        args.listen, args.csv, args.truth, args.tlog, args.idle_exit, args.json, args.plots,
        signing_key=key, signing_state=state, trackers=args.tracker, target_id=args.target,
        map_path=args.map,
    )  # fmt: skip


def _replay(args: argparse.Namespace) -> int:
    cfg = _tracker_config(args)
    files = {"csv_path": args.csv, "map_path": args.map, "truth_path": args.truth}
    if args.to is not None and any(v is not None for v in [*files.values(), args.plots]):
        raise ValueError("--csv, --map, --truth and --plots are for a replay, not with --to")
    if args.plots is not None and args.truth is None:
        raise ValueError("--plots needs --truth: the figures compare the track with the truth")
    if args.truth is not None:  # before the replay, not after it
        from mavtrack.sim.station.process import check_truth_at_start

        check_truth_at_start(args.truth, may_come=False)
    _plots_need_matplotlib(args)
    if args.to is not None:
        import asyncio

        from .replay import resend

        own = (cfg.service.system_id, cfg.service.component_id)
        sent = asyncio.run(resend(args.file, args.to, args.speed, skip_source=own))
        print(json.dumps({"process": "replay", "sent": sent}))
        return 0
    from .replay import replay

    with _progress_line(REPLAY_PROGRESS_DELAY_S) as line:
        result = replay(args.file, cfg, on_record=_replay_records(line) if line.enabled else None)
    summary = result.summary()
    if any(v is not None for v in files.values()):
        from mavtrack.sim.station.offline import add_replay_files, replay_estimates

        estimates = replay_estimates(result, (cfg.service.system_id, cfg.service.component_id))
        add_replay_files(summary, estimates, **files, plots_dir=args.plots)
    print(json.dumps(summary, indent=1))
    if result.measurements == 0:
        print(f"{args.file}: no target measurements in this recording", file=sys.stderr)
    if args.json is not None:
        _write_json(args.json, {**summary, "estimates": result.estimates}, allow_nan=True)
    if "score_error" in summary:
        print(f"mavtrack replay: scoring failed: {summary['score_error']}", file=sys.stderr)
        return 1
    return 0 if result.matches_recording is not False else 1


def _demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    return run_demo(
        args.scenario,
        args.speed,
        args.outdir,
        args.seed,
        args.ownship_tlog,
        args.config,
        tuple(args.set),
    )


def _bench(args: argparse.Namespace) -> int:
    from .bench import format_table, missing_peers, run_bench

    missing = missing_peers()
    if missing:
        print(f"mavtrack bench needs {', '.join(missing)}: pip install '.[bench]'", file=sys.stderr)
        return 2
    figures = tuple(args.figures) if args.figures else BENCH_FIGURES

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    report = run_bench(args.quick, figures=figures, progress=say)
    report["command"] = (
        "mavtrack bench"
        + (" --quick" if args.quick else "")
        + (f" --figures {','.join(args.figures)}" if args.figures else "")
    )
    print(format_table(report))
    if args.json is not None:
        _write_json(args.json, report, allow_nan=True)
    if args.plots is not None and "scale" in report["figures"]:
        from .bench.scale import write_scale_figure

        try:
            args.plots.mkdir(parents=True, exist_ok=True)  # as every --plots: made if needed
            say(f"wrote {write_scale_figure(report['figures']['scale'], args.plots / 'scale.png')}")
        except RuntimeError as exc:  # matplotlib is an optional extra
            say(f"bench: no figure: {exc}")
    return 0


def _bench_figures(text: str) -> list[str]:
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in BENCH_FIGURES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown figure {', '.join(unknown) or repr(text)}: one or more, comma separated, of "
            + ", ".join(BENCH_FIGURES)
        )
    return names


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


def _scenario_file(text: str) -> Path:
    """A scenario: a path, or a shipped scenario's name (mavtrack.shipped); neither exits 2,
    listing the shipped names."""
    try:
        return resolve_scenario(text)
    except ScenarioNotFound as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


# mavtrack.bench.harness.FIGURES, written out for the same reason (the harness imports the
# filters and the peers); tests/test_lazy_imports.py checks the two agree
BENCH_FIGURES: Final = (
    *("filter_step", "imm_step", "monte_carlo", "service", "replay", "memory", "scale"),
    *("replay_foreign", "junk", "footprint", "monte_carlo_memory"),
)

# mavtrack.sim.sensor_messages.SENSOR_MESSAGES, written out so that building the parser imports
# no simulation (numpy, pydantic, the dialect); tests/test_lazy_imports.py checks the two agree
SENSOR_MESSAGES: Final = (
    "mavtrack",
    "camera_tracking_geo",
    "adsb",
    "landing_target",
    "gimbal_landing_target",
    "gimbal_distance_sensor",
)

_SCENARIO_HELP = f"a shipped scenario's name (default {DEFAULT_SCENARIO}) or a scenario TOML"


def _link(text: str) -> str:
    """A connection string (mavtrack.mavlink.endpoints), checked here: a bad one exits 2."""
    from .mavlink.endpoints import parse_endpoint

    try:
        parse_endpoint(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


_MAP_HELP = (
    "on exit, write the track (and the truth, with --truth) as a map: FILE.geojson (RFC 7946) "
    "or FILE.kml (Google Earth)"
)


def _map_file(text: str) -> Path:
    """A map file's name: .geojson or .kml, checked here (another exits 2)."""
    from .map_out import map_format

    try:
        map_format(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return Path(text)


def _add_set(
    p: argparse.ArgumentParser,
    what: str = "override a value of the config file, e.g. filter.sigma_w_mps2=1.0",
) -> None:
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help=f"{what} (repeatable)"
    )


def _add_scheduler(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the chunks of runs on the Dask cluster whose scheduler is at ADDRESS "
        "(e.g. tcp://10.0.0.5:8786; the extra mavtrack[dask]): the same numbers as here",
    )


def _add_signing(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing: a 32-byte key, or a passphrase (SHA-256, as MAVProxy); "
        "every packet sent is signed and only genuine, fresh signed packets are accepted",
    )


def _add_signing_state(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--signing-state",
        type=Path,
        metavar="FILE",
        help="with --signing-key: keep the signed streams' last timestamps here across restarts "
        "(default: KEY.COMMAND.state.json); a corrupt file stops the start (exit 2)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mavtrack", description="MAVLink-connected maneuvering-target tracker"
    )
    parser.add_argument("--version", action="version", version=f"mavtrack {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    sc = sub.add_parser("scenario", help="Monte Carlo reproduction of the paper's Table 2")
    sc.add_argument(
        "file",
        type=_scenario_file,
        help=f"a shipped scenario's name, e.g. {DEFAULT_SCENARIO}, or a scenario TOML",
    )
    sc.add_argument("--runs", type=_positive_int, default=100, help="Monte Carlo runs (100)")
    sc.add_argument("--seed", type=int, default=1, help="base seed (default 1)")
    sc.add_argument("--json", type=Path, help="write the results as JSON here")
    sc.add_argument("--plots", type=Path, help="write PNG figures into this folder")
    _add_scheduler(sc)
    _add_set(sc)
    sc.set_defaults(func=_scenario)

    co = sub.add_parser("compare", help="every method on the same runs: convergence, bound, NEES")
    co.add_argument(
        "files", type=_scenario_file, nargs="+", metavar="SCENARIO", help="shipped names or TOMLs"
    )
    co.add_argument("--runs", type=_positive_int, default=100, help="Monte Carlo runs (100)")
    co.add_argument("--seed", type=int, default=1, help="base seed (default 1)")
    co.add_argument("--json", type=Path, help="write one object per scenario and method here")
    co.add_argument("--plots", type=Path, help="write PNG figures into DIR/SCENARIO/")
    co.add_argument(
        "--sweep",
        metavar="KEY=V1,V2,...",
        help="run everything once per value of one setting (as --set), a summary per value",
    )
    _add_scheduler(co)
    _add_set(co)
    co.set_defaults(func=_compare)

    si = sub.add_parser("sim", help="the simulated UAV: ownship and target measurements")
    si.add_argument(
        "--scenario", type=_scenario_file, default=DEFAULT_SCENARIO, help=_SCENARIO_HELP
    )
    si.add_argument(
        "--out",
        type=_link,
        default="udpout:127.0.0.1:14560",
        help="where to send: udpout:H:P, udpbcast:A:P, tcp:H:P, tcpin:H:P, DEVICE,BAUD",
    )
    si.add_argument("--speed", type=_positive_float, default=1.0, help="times real time")
    si.add_argument("--seed", type=int, default=1)
    si.add_argument("--tlog", type=Path, help="record what is sent")
    si.add_argument("--truth", type=Path, help="write the truth CSV for scoring")
    si.add_argument(
        "--ownship-tlog",
        type=Path,
        help="fly the observer along this recording's GLOBAL_POSITION_INT track (any tlog)",
    )
    si.add_argument(
        "--sensor-messages",
        choices=SENSOR_MESSAGES,
        default="mavtrack",
        help="send the target readings as MAVTRACK_TARGET_MEASUREMENT (mavtrack, default), a "
        "geolocating camera's CAMERA_TRACKING_GEO_STATUS (camera_tracking_geo), ADSB_VEHICLE "
        "reports (adsb), ATTITUDE + LANDING_TARGET with the body-frame position "
        "(landing_target), ATTITUDE + GIMBAL_DEVICE_ATTITUDE_STATUS + LANDING_TARGET angles off "
        "a tracking gimbal's camera (gimbal_landing_target), or ATTITUDE + "
        "GIMBAL_DEVICE_ATTITUDE_STATUS + DISTANCE_SENSOR, a rangefinder on the gimbal, at most "
        "650 m (gimbal_distance_sensor)",
    )
    _add_signing(si)
    _add_set(si)
    si.set_defaults(func=_sim)

    se = sub.add_parser("serve", help="the tracker service")
    se.add_argument("--in", dest="listen", type=_link, default="udpin:0.0.0.0:14560")
    se.add_argument("--out", type=_link, default="udpout:127.0.0.1:14570")
    se.add_argument(
        "--config",
        type=Path,
        help="tracker TOML (default: built-in defaults, the same as config/tracker.toml)",
    )
    se.add_argument("--tlog", type=Path, help="record what is received and sent")
    _add_signing(se)
    _add_signing_state(se)
    _add_set(se)
    se.set_defaults(func=_serve)

    st = sub.add_parser("station", help="the guidance-station receiver")
    st.add_argument("--in", dest="listen", type=_link, default="udpin:0.0.0.0:14570")
    st.add_argument("--csv", type=Path, help="write every estimate here")
    st.add_argument("--truth", type=Path, help="truth CSV from 'mavtrack sim --truth': score it")
    st.add_argument("--tlog", type=Path)
    st.add_argument(
        "--idle-exit", type=_positive_float, help="exit after S s without data from the tracker"
    )
    st.add_argument("--json", type=Path, help="write the score and counters here")
    st.add_argument("--plots", type=Path, help="write figures of the scored run here")
    st.add_argument("--map", type=_map_file, metavar="FILE", help=_MAP_HELP)
    st.add_argument(
        "--tracker",
        action="append",
        default=[],
        metavar="SYS/COMP[@HOST[:PORT]]",
        help="accept estimates only from this source (repeatable; HOST an IP address); "
        "default: the first source heard with a valid estimate, at its first address",
    )
    st.add_argument(
        "--target",
        type=int,
        metavar="ID",
        help="score this target (default: every target on truth times, the most-estimated first)",
    )
    _add_signing(st)
    _add_signing_state(st)
    st.set_defaults(func=_station)

    de = sub.add_parser("demo", help="sim, serve and station as three processes on loopback")
    de.add_argument(
        "--scenario", type=_scenario_file, default=DEFAULT_SCENARIO, help=_SCENARIO_HELP
    )
    de.add_argument("--speed", type=_positive_float, default=50.0, help="times real time (50)")
    de.add_argument("--outdir", type=Path, default=Path("out/demo"))
    de.add_argument("--seed", type=int, default=1)
    de.add_argument(
        "--ownship-tlog", type=Path, help="fly the UAV along a recorded flight (as 'mavtrack sim')"
    )
    de.add_argument("--config", type=Path, help="the tracker's TOML (as 'mavtrack serve --config')")
    _add_set(de, "override a value of the tracker's config, e.g. filter.method='\"imm\"'")
    de.set_defaults(func=_demo)

    rp = sub.add_parser("replay", help="run the tracker over a tlog, or re-send it over UDP")
    rp.add_argument("file", type=Path)
    rp.add_argument("--json", type=Path, help="write the summary and estimates here")
    rp.add_argument("--config", type=Path, help="tracker TOML (default: built-in defaults)")
    rp.add_argument("--to", help="instead, re-send the recording to udpout:HOST:PORT")
    rp.add_argument("--speed", type=_positive_float, default=1.0, help="with --to: times pace")
    rp.add_argument("--csv", type=Path, help="write every estimate here (the station's columns)")
    rp.add_argument("--map", type=_map_file, metavar="FILE", help=_MAP_HELP)
    rp.add_argument("--truth", type=Path, help="truth CSV from 'mavtrack sim --truth': score it")
    rp.add_argument("--plots", type=Path, help="with --truth: write figures of the scored run here")
    _add_set(rp)
    rp.set_defaults(func=_replay)

    be = sub.add_parser("bench", help="benchmarks against FilterPy, Stone Soup and pymavlink")
    be.add_argument("--quick", action="store_true", help="smaller sizes (under two minutes)")
    be.add_argument("--json", type=Path, help="write the report as JSON here")
    be.add_argument(
        "--figures",
        type=_bench_figures,
        metavar="NAME[,NAME...]",
        help=f"only these figures (default: all): {', '.join(BENCH_FIGURES)}",
    )
    be.add_argument(
        "--plots",
        type=Path,
        metavar="DIR",
        help="write the scale figure's curve here (scale.png; needs matplotlib)",
    )
    be.set_defaults(func=_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except ConfigError as exc:
        print(f"mavtrack: configuration error: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:
        print(f"mavtrack {args.command}: {exc}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":
    sys.exit(main())
