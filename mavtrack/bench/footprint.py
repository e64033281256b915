"""Figure: the footprint of ``mavtrack serve``, beside a bare pymavlink process's, and ``--help``.

Each repeat starts ``python -m mavtrack serve --in udpin:127.0.0.1:0 --out
udpout:127.0.0.1:PORT``, PORT a UDP socket this process listens on, and measures

- **start**: from just before the spawn to the first HEARTBEAT datagram received on PORT (the
  interpreter, every import, the configuration, the sockets, the event loop);
- **memory**: ``VmHWM`` (peak) and ``VmRSS`` from ``/proc/PID/status`` when that HEARTBEAT
  arrives, and again after it has idled ``idle_heartbeats`` more heartbeats (waited for as
  they come, not slept for);

then the same for the peer, :mod:`mavtrack.bench.bare_idle` (the same dialect, a UDP socket,
its HEARTBEAT once a second, nothing else), and the wall time of ``python -m mavtrack --help``
beside that of ``python -c pass``, the interpreter alone. Medians over the repeats, each
repeat measuring every process in turn.

Bytecode, measured as a user has it: pip compiles a wheel's modules at install, so the main
figure (``"bytecode": "cached"``) runs every process without PYTHONDONTWRITEBYTECODE and with
PYTHONPYCACHEPREFIX in a folder of this run's own, warmed by one unmeasured run of each
command. ``"cold"`` is the same with no bytecode at all (PYTHONDONTWRITEBYTECODE=1 and an
empty PYTHONPYCACHEPREFIX: every module compiled from source at each start, as an editable
install run with PYTHONDONTWRITEBYTECODE=1 compiles mavtrack's, the 1.8 MB dialect first).
"""

from __future__ import annotations

import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavtrack.mavlink import Codec

from .server import PROJECT_ROOT

START_TIMEOUT_S = 30.0  # to the first HEARTBEAT (a cold start on a loaded machine: seconds)
HEARTBEAT_TIMEOUT_S = 10.0  # between heartbeats once started (they come once a second)
STOP_TIMEOUT_S = 20.0
HELP_TIMEOUT_S = 30.0
BYTECODE = ("cached", "cold")
PROCESSES = ("serve", "bare_pymavlink")


@dataclass(frozen=True)
class FootprintSizes:
    repeats: int = 5
    idle_heartbeats: int = 3  # after the first one, before the idle reading


@dataclass(frozen=True)
class StartSample:
    """One process started: spawn to first HEARTBEAT, and /proc readings (kB)."""

    start_s: float
    first: dict[str, int]  # {"peak_kb", "rss_kb"} when the first HEARTBEAT arrived
    idle: dict[str, int]  # the same after the idle heartbeats


def _proc_status_kb(pid: int) -> dict[str, int]:
    """VmHWM and VmRSS of a live process (Linux)."""
    got: dict[str, int] = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmHWM", "VmRSS"):
            got["peak_kb" if key == "VmHWM" else "rss_kb"] = int(value.split()[0])
    if len(got) != 2:
        raise OSError(f"no VmHWM/VmRSS in /proc/{pid}/status")
    return got


def _is_heartbeat(codec: Codec, datagram: bytes) -> bool:
    return any(f.name == "HEARTBEAT" for f in codec.decode(datagram).frames)


def _wait_heartbeat(
    sock: socket.socket, codec: Codec, proc: subprocess.Popen[bytes], timeout_s: float
) -> float:
    """Receive until a HEARTBEAT arrives; its perf_counter time. Bounded by ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0 or proc.poll() is not None:
            raise RuntimeError(f"no HEARTBEAT within {timeout_s:g} s (exit {proc.poll()})")
        sock.settimeout(min(left, 0.5))  # to look at the process now and then
        try:
            data = sock.recv(65535)
        except TimeoutError:
            continue
        if _is_heartbeat(codec, data):
            return time.perf_counter()


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def measure_start(
    args: Sequence[str], env: Mapping[str, str], idle_heartbeats: int, workdir: Path
) -> StartSample:
    """Start ``python -m ARGS`` ("{port}" replaced by the port it is to send to) and measure it."""
    codec = Codec(0, 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = str(sock.getsockname()[1])
        argv = [sys.executable, "-m", *(a.replace("{port}", port) for a in args)]
        with open(workdir / "stdout", "wb") as out, open(workdir / "stderr", "wb") as err:
            t0 = time.perf_counter()
            proc = subprocess.Popen(argv, stdout=out, stderr=err, env=dict(env), cwd=workdir)
        try:
            try:
                t1 = _wait_heartbeat(sock, codec, proc, START_TIMEOUT_S)
            except RuntimeError as exc:
                tail = (workdir / "stderr").read_text(errors="replace")[-2000:]
                raise RuntimeError(f"{' '.join(argv)}: {exc}: {tail}") from None
            first = _proc_status_kb(proc.pid)
            for _ in range(idle_heartbeats):
                _wait_heartbeat(sock, codec, proc, HEARTBEAT_TIMEOUT_S)
            idle = _proc_status_kb(proc.pid)
        finally:
            _stop(proc)
    return StartSample(t1 - t0, first, idle)


def measure_exit(args: Sequence[str], env: Mapping[str, str], workdir: Path) -> float:
    """Wall time of ``python ARGS`` from spawn to exit (it must exit 0)."""
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, *args], env=dict(env), cwd=workdir, check=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=HELP_TIMEOUT_S,
    )  # fmt: skip
    return time.perf_counter() - t0


def bytecode_env(mode: str, pycache: Path) -> dict[str, str]:
    """This environment, the project on PYTHONPATH, and bytecode as ``mode`` says."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(PROJECT_ROOT), os.environ.get("PYTHONPATH", "")) if p
    )
    env["PYTHONPYCACHEPREFIX"] = str(pycache)
    if mode == "cold":
        env["PYTHONDONTWRITEBYTECODE"] = "1"  # and pycache stays empty: nothing is read either
    return env


SERVE_ARGS = ("mavtrack", "serve", "--in", "udpin:127.0.0.1:0", "--out", "udpout:127.0.0.1:{port}")
BARE_ARGS = ("mavtrack.bench.bare_idle", "{port}")
HELP_ARGS = ("-m", "mavtrack", "--help")
PYTHON_ARGS = ("-c", "pass")


@dataclass(frozen=True)
class FootprintFigure:
    idle_heartbeats: int
    starts: dict[str, dict[str, list[StartSample]]]  # bytecode -> process -> one per repeat
    exits: dict[str, dict[str, list[float]]]  # bytecode -> "help" / "python" -> seconds


def run_footprint(sizes: FootprintSizes) -> FootprintFigure:
    """Every process, every bytecode mode, in turn within each repeat."""
    starts: dict[str, dict[str, list[StartSample]]] = {
        b: {p: [] for p in PROCESSES} for b in BYTECODE
    }
    exits: dict[str, dict[str, list[float]]] = {b: {"help": [], "python": []} for b in BYTECODE}
    with tempfile.TemporaryDirectory(prefix="mavtrack-bench-footprint-") as tmp:
        root = Path(tmp)
        envs = {b: bytecode_env(b, root / f"pycache-{b}") for b in BYTECODE}
        workdir = root / "work"
        workdir.mkdir()
        commands = {"serve": SERVE_ARGS, "bare_pymavlink": BARE_ARGS}
        for args in commands.values():  # warm the cache: one unmeasured run of each
            measure_start(args, envs["cached"], 0, workdir)
        for args in (HELP_ARGS, PYTHON_ARGS):
            measure_exit(args, envs["cached"], workdir)
        for _ in range(sizes.repeats):
            for b in BYTECODE:
                for name, args in commands.items():
                    sample = measure_start(args, envs[b], sizes.idle_heartbeats, workdir)
                    starts[b][name].append(sample)
                exits[b]["help"].append(measure_exit(HELP_ARGS, envs[b], workdir))
                exits[b]["python"].append(measure_exit(PYTHON_ARGS, envs[b], workdir))
        if (root / "pycache-cold").exists():
            raise RuntimeError("bytecode was written in the cold runs")
    return FootprintFigure(sizes.idle_heartbeats, starts, exits)


def _mb(samples: list[StartSample], when: str, key: str) -> float:
    readings: list[int] = [(s.first if when == "first" else s.idle)[key] for s in samples]
    return statistics.median(readings) / 1024


def _medians(f: FootprintFigure, b: str) -> dict[str, float]:
    m: dict[str, float] = {}
    for name, samples in f.starts[b].items():
        m[f"{name}_idle_peak_mb"] = _mb(samples, "idle", "peak_kb")
        m[f"{name}_idle_rss_mb"] = _mb(samples, "idle", "rss_kb")
        m[f"{name}_first_peak_mb"] = _mb(samples, "first", "peak_kb")
        m[f"{name}_start_s"] = statistics.median(s.start_s for s in samples)
    m["help_s"] = statistics.median(f.exits[b]["help"])
    m["python_s"] = statistics.median(f.exits[b]["python"])
    return m


def _ratios(m: Mapping[str, float]) -> dict[str, float]:
    return {
        "bare_pymavlink_idle_peak": m["serve_idle_peak_mb"] / m["bare_pymavlink_idle_peak_mb"],
        "bare_pymavlink_start": m["serve_start_s"] / m["bare_pymavlink_start_s"],
        "python_help": m["help_s"] / m["python_s"],
    }


def footprint_json(f: FootprintFigure) -> dict[str, Any]:
    """``median``/``ratio`` with cached bytecode (what a user has), ``cold`` the same without."""
    cached, cold = _medians(f, "cached"), _medians(f, "cold")
    return {
        "unit": "MB (VmHWM peak, VmRSS) and s (spawn to first HEARTBEAT; --help to exit)",
        "bytecode": "cached",
        "idle_heartbeats": f.idle_heartbeats,
        "repeats": {name: len(s) for name, s in f.starts["cached"].items()},
        "median": cached,
        "ratio": _ratios(cached),
        "cold": {"bytecode": "none", "median": cold, "ratio": _ratios(cold)},
        "samples": {
            b: {
                name: [{"start_s": s.start_s, "first": s.first, "idle": s.idle} for s in samples]
                for name, samples in f.starts[b].items()
            }
            for b in BYTECODE
        },
        "exits_s": f.exits,
    }
