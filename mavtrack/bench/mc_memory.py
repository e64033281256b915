"""Monte Carlo memory: the peak RSS of ``mavtrack scenario scenario2 --runs R`` against R.

Each size is one child process, ``mavtrack scenario scenario2 --runs R --seed 1 --json F``
(the study a chunk of runs at a time, as a user runs it). Its peak RSS is the high-water mark
of the child's own memory (VmHWM, which the child writes when it is done:
:mod:`mavtrack.bench.child_peak`; ``wait4``'s figure carries a large parent's size across
``exec``), beside the child's wall time. Bytecode is cached first (in a temporary
PYTHONPYCACHEPREFIX, as an installed package has it): compiling the MAVLink dialect without
it peaks above the study itself and would hide it. Memory is flat when the largest study's
peak is within 1.25x the smallest's.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavtrack.progress import FORCE_ENV

from .footprint import bytecode_env

SCENARIO = "scenario2"
FLAT_RATIO = 1.25
LARGEST_MB = 500.0  # at 100,000 runs


@dataclass(frozen=True)
class MemorySample:
    runs: int
    peak_mb: float
    seconds: float
    exit_code: int


def measure(runs: int, workdir: Path, env: dict[str, str]) -> MemorySample:
    """One child process's peak RSS and wall time for ``runs`` runs."""
    out = workdir / f"scenario_{runs}.json"
    peak = workdir / f"scenario_{runs}.peak_kb"
    argv = [sys.executable, "-m", "mavtrack.bench.child_peak", str(peak)]
    argv += ["scenario", SCENARIO, "--runs", str(runs), "--seed", "1", "--json", str(out)]
    start = time.perf_counter()
    code = subprocess.run(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, check=False
    ).returncode
    seconds = time.perf_counter() - start
    peak_kb = int(peak.read_text(encoding="ascii")) if code == 0 and peak.exists() else 0
    return MemorySample(runs, peak_kb / 1024.0, seconds, code)


def run_mc_memory(sizes: tuple[int, ...]) -> list[MemorySample]:
    """Every size, smallest first, after a run that caches the bytecode."""
    with tempfile.TemporaryDirectory(prefix="mavtrack-mc-memory-") as tmp:
        env = {**bytecode_env("cached", Path(tmp) / "pycache"), FORCE_ENV: "0"}
        measure(1, Path(tmp), env)
        return [measure(runs, Path(tmp), env) for runs in sorted(sizes)]


def mc_memory_json(samples: list[MemorySample]) -> dict[str, Any]:
    smallest, largest = samples[0], samples[-1]
    return {
        "unit": f"MB peak RSS (VmHWM) of mavtrack scenario {SCENARIO} --runs R",
        "runs": [s.runs for s in samples],
        "median": {f"runs={s.runs}": s.peak_mb for s in samples},
        "seconds": {f"runs={s.runs}": s.seconds for s in samples},
        "exit_codes": {f"runs={s.runs}": s.exit_code for s in samples},
        "ratio": {f"runs={smallest.runs}": largest.peak_mb / smallest.peak_mb},
        "largest": {"runs": largest.runs, "peak_mb": largest.peak_mb},
    }
