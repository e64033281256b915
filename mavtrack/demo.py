"""``mavtrack demo``: the simulated UAV, the tracker and the station as three OS processes.

They talk real MAVLink 2 over real UDP on loopback, each on a port the OS picks (each prints
the one it bound, and the next is pointed at it). At the end: the station's convergence table,
every process's counters, the end-to-end latency (measurement sent by the UAV to estimate
received by the station, from the two tlogs' timestamps), and tlogs, CSVs and figures in the
output folder. Exit status 0 only if every process ended cleanly, every measurement the UAV sent
reached the station as an estimate, and the track converged before the maneuver.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from .config import load_scenario, load_tracker
from .evaluation.plots import missing_matplotlib
from .evaluation.report import format_table
from .mavlink import TARGET_MEASUREMENT, TRACK_ESTIMATE, TlogReader
from .shipped import resolve_scenario

LISTENING = re.compile(r"listening on udpin:(?P<host>[^\s]+):(?P<port>\d+)")
STDERR_LINES = 5  # of a child that failed, shown by the demo


class DemoError(RuntimeError):
    pass


class Process:
    """A child ``python -m mavtrack ...`` with its output in two log files."""

    def __init__(self, name: str, args: list[str], outdir: Path) -> None:
        self.name = name
        self.stdout_path = outdir / f"{name}.stdout.log"
        self.stderr_path = outdir / f"{name}.stderr.log"
        self._out: IO[bytes] = self.stdout_path.open("wb")
        self._err: IO[bytes] = self.stderr_path.open("wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mavtrack", *args], stdout=self._out, stderr=self._err
        )

    def wait_for_port(self, timeout_s: float = 20.0) -> int:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            match = LISTENING.search(self.stderr_path.read_text(errors="replace"))
            if match:
                return int(match["port"])
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        said = "".join(f"\n  {line}" for line in self.last_lines())
        raise DemoError(f"{self.name} did not start listening (see {self.stderr_path}){said}")

    def last_lines(self, n: int = STDERR_LINES) -> list[str]:
        """The last ``n`` lines the child wrote on stderr (its own error, when it failed)."""
        try:
            text = self.stderr_path.read_text(errors="replace")
        except OSError:
            return []
        return [line for line in text.splitlines() if line.strip()][-n:]

    def stop(self, timeout_s: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        return self.wait(timeout_s)

    def wait(self, timeout_s: float) -> int:
        try:
            rc = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self._out.close()
        self._err.close()
        return rc

    def final_counters(self) -> dict[str, Any]:
        for line in reversed(self.stdout_path.read_text(errors="replace").splitlines()):
            if line.startswith('{"process"'):
                counters: dict[str, Any] = json.loads(line)["counters"]
                return counters
        return {}


def _keyed_times(path: Path, name: str) -> dict[tuple[int, int], int]:
    """(target_id, time_usec) -> tlog wall timestamp (us) of the first such message; none if
    there is no tlog (a process that failed before it wrote one)."""
    out: dict[tuple[int, int], int] = {}
    if not path.is_file():
        return out
    for rec in TlogReader(path):
        if rec.message.get_type() == name:
            out.setdefault((rec.message.target_id, rec.message.time_usec), rec.timestamp_usec)
    return out


def latency_ms(uav_tlog: Path, station_tlog: Path) -> dict[str, Any]:
    sent = _keyed_times(uav_tlog, TARGET_MEASUREMENT)
    received = _keyed_times(station_tlog, TRACK_ESTIMATE)
    lat = np.array([received[k] - sent[k] for k in sent if k in received], dtype=float) / 1000.0
    if lat.size == 0:
        return {"measurements_sent": len(sent), "estimates_received": len(received)}
    return {
        "measurements_sent": len(sent),
        "estimates_received": len(received),
        "matched": int(lat.size),
        "p50_ms": float(np.percentile(lat, 50)),
        "p99_ms": float(np.percentile(lat, 99)),
        "max_ms": float(lat.max()),
    }


@dataclass(frozen=True)
class DemoRun:
    """What one demo runs: the scenario and how, and where everything is written."""

    scenario: Path
    speed: float
    seed: int
    outdir: Path
    duration_s: float
    name: str
    sim_args: tuple[str, ...] = ()  # more for ``mavtrack sim``, e.g. --ownship-tlog FILE
    serve_args: tuple[str, ...] = ()  # more for ``mavtrack serve``: --config FILE, --set K=V
    figures: bool = True  # the station's --plots (False without matplotlib, an optional extra)

    def path(self, key: str) -> Path:
        return self.outdir / OUTPUTS[key]


OUTPUTS = {
    "truth": "truth.csv",
    "estimates": "estimates.csv",
    "uav_tlog": "uav.tlog",
    "tracker_tlog": "tracker.tlog",
    "station_tlog": "station.tlog",
    "station_json": "station.json",
    "figures": "figures",
}


def run_demo(
    scenario: str | Path,
    speed: float,
    outdir: Path,
    seed: int = 1,
    ownship_tlog: Path | None = None,
    tracker_config: Path | None = None,
    tracker_set: tuple[str, ...] = (),
) -> int:
    """Run the three processes; ``tracker_config`` and ``tracker_set`` go to ``mavtrack serve``
    as its ``--config`` and ``--set`` (``filter.method="imm"`` runs the IMM); ``scenario`` is a
    path or a shipped scenario's name."""
    from mavtrack.sim.scenario import recorded_target  # the demo composes the sim: it may import it

    scenario = resolve_scenario(scenario)  # a ScenarioNotFound (ValueError) lists the names
    cfg = load_scenario(scenario)  # fail early, with the config's own error, on a bad file
    recorded_target(cfg)  # and on a recording the sim could not fly (a ConfigError)
    load_tracker(tracker_config, tracker_set)  # and on a bad tracker configuration
    outdir.mkdir(parents=True, exist_ok=True)
    extra = ("--ownship-tlog", str(ownship_tlog)) if ownship_tlog is not None else ()
    serve_extra: tuple[str, ...] = ("--config", str(tracker_config)) if tracker_config else ()
    serve_extra += tuple(a for kv in tracker_set for a in ("--set", kv))
    missing = missing_matplotlib()
    if missing is not None:
        print(f"demo: no figures: {missing}", file=sys.stderr, flush=True)
    run = DemoRun(
        scenario, speed, seed, outdir, cfg.run.duration_s, cfg.name, extra, serve_extra,
        figures=missing is None,
    )  # fmt: skip
    for key in ("station_json", "truth", "uav_tlog", "tracker_tlog", "station_tlog"):
        run.path(key).unlink(missing_ok=True)  # nothing of an earlier run is taken for this one
    procs: list[Process] = []
    try:
        codes = _run_processes(run, procs)
    except DemoError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 1
    finally:
        for p in procs:
            if p.proc.poll() is None:
                p.proc.kill()
    return _summarize(codes, procs, run)


def _run_processes(run: DemoRun, procs: list[Process]) -> dict[str, int]:
    """Start station, serve and sim in that order (each pointed at the last's port); wait."""
    p = run.path
    station = Process(
        "station",
        ["station", "--in", "udpin:127.0.0.1:0", "--csv", str(p("estimates")),
         "--truth", str(p("truth")), "--tlog", str(p("station_tlog")),
         "--json", str(p("station_json")),
         *(("--plots", str(p("figures"))) if run.figures else ())],
        run.outdir,
    )  # fmt: skip
    procs.append(station)
    station_port = station.wait_for_port()
    serve = Process(
        "serve",
        ["serve", "--in", "udpin:127.0.0.1:0", "--out", f"udpout:127.0.0.1:{station_port}",
         "--tlog", str(p("tracker_tlog")), *run.serve_args],
        run.outdir,
    )  # fmt: skip
    procs.append(serve)
    serve_port = serve.wait_for_port()
    print(f"station on udp port {station_port}, tracker on udp port {serve_port}")
    sim = Process(
        "sim",
        ["sim", "--scenario", str(run.scenario), "--out", f"udpout:127.0.0.1:{serve_port}",
         "--speed", str(run.speed), "--seed", str(run.seed), "--tlog", str(p("uav_tlog")),
         "--truth", str(p("truth")), *run.sim_args],
        run.outdir,
    )  # fmt: skip
    procs.append(sim)
    expected_s = run.duration_s / run.speed
    print(f"running {run.name}: {run.duration_s:.0f} s at {run.speed:g}x, ~{expected_s:.0f} s")
    rc_sim = sim.wait(expected_s + 60.0)
    time.sleep(0.5)  # the last datagrams in flight
    rc_serve = serve.stop()
    time.sleep(0.3)
    rc_station = station.stop(timeout_s=120.0)
    return {"sim": rc_sim, "serve": rc_serve, "station": rc_station}


def _summarize(codes: dict[str, int], procs: list[Process], run: DemoRun) -> int:
    counters = {p.name: p.final_counters() for p in procs}
    latency = latency_ms(run.path("uav_tlog"), run.path("station_tlog"))
    station_json = run.path("station_json")
    report = json.loads(station_json.read_text()) if station_json.exists() else None
    if report is not None and "convergence" not in report:  # {"station": ..., "score_error"}
        report = None
    summary = {"exit_codes": codes, "latency": latency, "counters": counters, "report": report}
    (run.outdir / "demo.json").write_text(json.dumps(summary, indent=1) + "\n")

    if report is not None:
        print(format_table(report))
    print(f"latency, measurement sent -> estimate received: {json.dumps(latency)}")
    for name, c in counters.items():
        print(f"{name} counters: {json.dumps(c)}")
    print(f"exit codes: {codes}; outputs in {run.outdir}")
    problems = [f"{k} exited {v}" for k, v in codes.items() if v != 0]
    if latency.get("estimates_received") != latency.get("measurements_sent"):
        problems.append(
            f"{latency.get('measurements_sent')} measurements sent, "
            f"{latency.get('estimates_received')} estimates received"
        )
    if report is None:
        problems.append("the station wrote no score")
    elif report["convergence"]["before"]["total"]["converged_fraction"] < 1.0:
        problems.append("the track did not converge before the maneuver")
    for p in problems:
        print(f"demo: {p}", file=sys.stderr)
    # each failed child's own words, upstream first (sim, serve, station): a sim that failed
    # fails the station's score too
    by_name = {proc.name: proc for proc in procs}
    for name, code in codes.items():
        proc = by_name.get(name)
        if proc is not None and code != 0:
            print(f"demo: {proc.name} said (the end of {proc.stderr_path}):", file=sys.stderr)
            for line in proc.last_lines():
                print(f"  {line}", file=sys.stderr)
    return 0 if not problems else 1
