"""matplotlib is optional (the ``plots`` extra): without it, every command given ``--plots``
(and the demo, whose station draws) says so in one line on stderr and does the rest, exit 0.

matplotlib is made unimportable in the child processes (and in theirs) by a package of that
name, first on PYTHONPATH, that raises ImportError as an absent one does.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.integration.procs import short_scenario_file

NOTE = "matplotlib is not installed (pip install matplotlib, or the extra mavtrack[plots])"


def run_without_matplotlib(
    args: list[str], tmp_path: Path, timeout_s: float = 120.0
) -> subprocess.CompletedProcess[str]:
    hidden = tmp_path / "hidden" / "matplotlib"
    hidden.mkdir(parents=True, exist_ok=True)
    (hidden / "__init__.py").write_text('raise ImportError("matplotlib is hidden by the test")\n')
    path = [str(hidden.parent), str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    env = os.environ | {"PYTHONPATH": os.pathsep.join(path), "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run(
        [sys.executable, "-m", "mavtrack", *args],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def notes(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "matplotlib" in line]


def test_the_hiding_works(tmp_path: Path) -> None:
    done = run_without_matplotlib(["--version"], tmp_path)
    assert done.returncode == 0
    env = os.environ | {"PYTHONPATH": str(tmp_path / "hidden")}
    probe = subprocess.run(
        [sys.executable, "-c", "import matplotlib"], env=env, capture_output=True
    )
    assert probe.returncode == 1 and b"hidden by the test" in probe.stderr


def test_scenario_plots(tmp_path: Path) -> None:
    done = run_without_matplotlib(
        ["scenario", "scenario2", "--runs", "2", "--json", "r.json", "--plots", "figures"], tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert notes(done.stderr) == [f"mavtrack scenario: --plots skipped: {NOTE}"], done.stderr
    assert json.loads((tmp_path / "r.json").read_text())["runs"] == 2
    assert "scenario2: 2 Monte Carlo runs" in done.stdout
    assert not (tmp_path / "figures").exists()


@pytest.mark.parametrize("sweep", [[], ["--sweep", "filter.sigma_w_mps2=0.1,1.0"]])
def test_compare_plots(tmp_path: Path, sweep: list[str]) -> None:
    args = ["compare", "scenario2", "--runs", "2", "--json", "c.json", "--plots", "figures"]
    done = run_without_matplotlib([*args, *sweep], tmp_path)
    assert done.returncode == 0, done.stderr
    assert notes(done.stderr) == [f"mavtrack compare: --plots skipped: {NOTE}"], done.stderr
    assert json.loads((tmp_path / "c.json").read_text())
    assert not (tmp_path / "figures").exists()


@pytest.mark.slow
def test_demo(tmp_path: Path) -> None:
    scenario = short_scenario_file(tmp_path, 150.0, 100.0)
    args = ["demo", "--scenario", str(scenario), "--speed", "25", "--outdir", "out"]
    done = run_without_matplotlib(args, tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert notes(done.stderr) == [f"demo: no figures: {NOTE}"], done.stderr
    out = tmp_path / "out"
    assert json.loads((out / "demo.json").read_text())["exit_codes"]["station"] == 0
    assert (out / "station.json").is_file() and not (out / "figures").exists()
    assert "matplotlib" not in (out / "station.stderr.log").read_text()
