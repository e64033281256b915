"""The Monte Carlo memory figure's peak is the child's own, not its parent's: Linux carries
the high-water mark across exec (wait4's ru_maxrss), so a child of a large bench process
reported the bench's size (719 MB at every run count in a full bench)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from mavtrack.bench.child_peak import peak_kb


def test_the_child_reports_its_own_peak_not_its_large_parents(tmp_path: Path) -> None:
    if peak_kb() == 0:
        import pytest

        pytest.skip("no /proc/self/status here")
    ballast = np.ones(400 * 1024 * 1024 // 8)  # this process: 400 MB more, touched
    out = tmp_path / "peak_kb"
    argv = [sys.executable, "-m", "mavtrack.bench.child_peak", str(out), "--help"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    child_kb = int(out.read_text())
    assert 0 < child_kb < 200 * 1024  # mavtrack --help: a few tens of MB
    assert usage.ru_maxrss > 400 * 1024  # what wait4 says: the parent's size, carried over
    assert ballast[-1] == 1.0
