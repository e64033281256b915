"""Helpers to run the real processes (``python -m mavtrack sim|serve|station``) in tests.

Each :class:`Proc` writes its stdout and stderr to files in the test's folder (so nothing can
block on a full pipe), is found by the ``listening on udpin:HOST:PORT`` line it prints, and is
stopped by a signal to its own pid. A :class:`Group` kills (SIGKILL, by pid) whatever is still
running when the test leaves it, pass or fail. Every wait has a deadline.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np

from mavtrack.demo import LISTENING
from mavtrack.evaluation.report import to_json
from mavtrack.mavlink import TRACK_ESTIMATE, TlogReader
from mavtrack.sim.station import StationEstimate, score
from mavtrack.sim.truth_csv import TruthRecord, read_truth_csv

ROOT = Path(__file__).resolve().parents[2]
SCENARIO2 = ROOT / "config" / "scenario2.toml"
TRACKER_TOML = ROOT / "config" / "tracker.toml"
TRACKER_IDS = (1, 191)  # the tracker's MAVLink system and component ids

# Scenario 2 shortened: 200 s, the turn at 150 s (the straight leg is what converges).
SHORT_DURATION_S = 200.0
SHORT_MANEUVER_S = 150.0
SHORT = [
    "--set",
    f"run.duration_s={SHORT_DURATION_S}",
    "--set",
    f"target.maneuver.start_s={SHORT_MANEUVER_S}",
]


def short_scenario_file(tmp_path: Path, duration_s: float, maneuver_s: float) -> Path:
    """Scenario 2 cut short, as a file (for processes that take ``--scenario``)."""
    text = SCENARIO2.read_text()
    text = text.replace("duration_s = 600.0", f"duration_s = {duration_s}")
    text = text.replace("start_s = 300.0", f"start_s = {maneuver_s}")
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def free_udp_port() -> int:
    """A UDP port on loopback that nobody holds right now (for a process restarted on it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


class Proc:
    """One ``python -m mavtrack ...`` child with its output in two files."""

    def __init__(self, name: str, args: list[str], outdir: Path) -> None:
        self.name = name
        self.stdout_path = outdir / f"{name}.stdout.log"
        self.stderr_path = outdir / f"{name}.stderr.log"
        self._out: IO[bytes] = self.stdout_path.open("wb")
        self._err: IO[bytes] = self.stderr_path.open("wb")
        path = [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
        env = os.environ | {"PYTHONPATH": os.pathsep.join(path)}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mavtrack", *args],
            stdout=self._out,
            stderr=self._err,
            cwd=ROOT,
            env=env,
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stdout(self) -> str:
        return self.stdout_path.read_text(errors="replace")

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def wait_for(self, pattern: re.Pattern[str], timeout_s: float = 30.0) -> re.Match[str]:
        """The first match of ``pattern`` on stderr; fails if the process ends or time runs out."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            match = pattern.search(self.stderr())
            if match:
                return match
            if not self.alive():
                break
            time.sleep(0.02)
        raise AssertionError(f"{self.name}: no {pattern.pattern!r} on stderr:\n{self.stderr()}")

    def wait_for_port(self, timeout_s: float = 30.0) -> int:
        return int(self.wait_for(LISTENING, timeout_s)["port"])

    def send_signal(self, sig: int) -> None:
        if self.alive():
            os.kill(self.pid, sig)

    def wait(self, timeout_s: float) -> int:
        """The exit code; a process still running after ``timeout_s`` is killed and fails."""
        try:
            rc = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)
            self._close()
            message = f"{self.name} did not exit in {timeout_s} s:\n{self.stderr()}"
            raise AssertionError(message) from None
        self._close()
        return rc

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 30.0) -> int:
        self.send_signal(sig)
        return self.wait(timeout_s)

    def kill(self) -> int:
        """SIGKILL: no chance to clean up."""
        self.send_signal(signal.SIGKILL)
        return self.wait(10.0)

    def final(self) -> dict[str, Any]:
        """The ``{"process": ..., "counters": ...}`` line the process prints at exit."""
        for line in reversed(self.stdout().splitlines()):
            if line.startswith('{"process"'):
                final: dict[str, Any] = json.loads(line)
                return final
        raise AssertionError(f"{self.name} printed no counters:\n{self.stdout()[-2000:]}")

    def counters(self) -> dict[str, Any]:
        counters: dict[str, Any] = self.final()["counters"]
        return counters

    def status_kb(self, field: str) -> int:
        """A memory figure from /proc/PID/status (``VmHWM``, ``VmRSS``), in kB."""
        text = Path(f"/proc/{self.pid}/status").read_text()
        match = re.search(rf"^{field}:\s+(\d+) kB", text, re.MULTILINE)
        assert match, f"no {field} in /proc/{self.pid}/status"
        return int(match[1])

    def _close(self) -> None:
        self._out.close()
        self._err.close()


class Group:
    """The processes of one test; leaving the block kills (by pid) those still running."""

    def __init__(self, outdir: Path) -> None:
        self.outdir = outdir
        self.procs: list[Proc] = []

    def start(self, name: str, args: list[str]) -> Proc:
        proc = Proc(name, args, self.outdir)
        self.procs.append(proc)
        return proc

    def station(self, name: str, port: int = 0, *extra: str) -> Proc:
        d = self.outdir
        args = ["station", "--in", f"udpin:127.0.0.1:{port}", "--csv", str(d / f"{name}.csv"),
                "--tlog", str(d / f"{name}.tlog"), "--json", str(d / f"{name}.json"),
                *extra]  # fmt: skip
        return self.start(name, args)

    def serve(self, name: str, in_port: int, out_port: int, *sets: str) -> Proc:
        args = ["serve", "--in", f"udpin:127.0.0.1:{in_port}",
                "--out", f"udpout:127.0.0.1:{out_port}",
                "--tlog", str(self.outdir / f"{name}.tlog")]  # fmt: skip
        if sets:  # --set is applied to a --config file only (see the report on cli.py)
            args += ["--config", str(TRACKER_TOML)]
            for s in sets:
                args += ["--set", s]
        return self.start(name, args)

    def sim(self, name: str, port: int, speed: float, seed: int = 1, *extra: str) -> Proc:
        d = self.outdir
        args = ["sim", "--scenario", str(SCENARIO2), "--out", f"udpout:127.0.0.1:{port}",
                "--speed", str(speed), "--seed", str(seed), "--tlog", str(d / f"{name}.tlog"),
                "--truth", str(d / "truth.csv"), *SHORT, *extra]  # fmt: skip
        return self.start(name, args)

    def __enter__(self) -> Group:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for p in self.procs:
            if p.alive():
                p.proc.kill()
                p.proc.wait(10)
            p._close()


# -- reading what the processes left ------------------------------------------------------------


def tlog_estimates(path: Path, sender: tuple[int, int] | None = None) -> list[StationEstimate]:
    """Every MAVTRACK_TRACK_ESTIMATE in a tlog (from ``sender`` if given), in record order,
    with the record's timestamp as the arrival time."""
    out = []
    for rec in TlogReader(path):
        m = rec.message
        if m.get_type() != TRACK_ESTIMATE:
            continue
        ids = (m.get_srcSystem(), m.get_srcComponent())
        if sender is None or ids == sender:
            out.append(StationEstimate.from_message(m, *ids, rec.timestamp_usec))
    return out


def report(estimates: list[StationEstimate], truth: TruthRecord) -> dict[str, Any]:
    """The station's scoring (``mavtrack scenario`` JSON) of these estimates."""
    return to_json(score(estimates, truth))


def truth_at(truth: TruthRecord, estimates: list[StationEstimate]) -> TruthRecord:
    """The truth at only the measurement times some estimate is at: scoring against it judges
    the track where the tracker said something, not where a datagram was lost."""
    times_usec = np.round(truth.times_s * 1e6).astype(np.int64)
    have = {e.time_usec for e in estimates}
    keep = np.array([int(u) in have for u in times_usec])
    return dataclasses.replace(
        truth,
        times_s=truth.times_s[keep],
        observer_enu_m=truth.observer_enu_m[keep],
        target_enu_m=truth.target_enu_m[keep],
        target_vel_enu_mps=truth.target_vel_enu_mps[keep],
    )


def read_truth(outdir: Path) -> TruthRecord:
    return read_truth_csv(outdir / "truth.csv")


def before(report_json: dict[str, Any]) -> dict[str, Any]:
    """Convergence before the maneuver, total (course, speed and elevation at once)."""
    total: dict[str, Any] = report_json["convergence"]["before"]["total"]
    return total


def table(report_json: dict[str, Any]) -> str:
    """One line per segment: the convergence times of course, speed, elevation and total."""
    rows = []
    for seg, qs in report_json["convergence"].items():
        cells = [f"{q} {v['median_s']}" for q, v in qs.items()]
        rows.append(f"{seg}: " + ", ".join(cells))
    return "; ".join(rows)
