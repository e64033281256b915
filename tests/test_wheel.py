"""The wheel installs and runs anywhere: built from the tree, installed into an empty virtual
environment outside the repository (its dependencies from the package index, through pip's
cache), and run from a directory that has nothing of the tree in it.

The wheel holds one top-level package, ``mavtrack``: the simulator and the scenarios go in as
``mavtrack/sim`` and ``mavtrack/scenarios`` (links in the tree to ``sim/`` and ``config/``).
The install has the runtime dependencies only (no matplotlib): the demo says it draws no
figures, and does everything else.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow

INSTALL_TIMEOUT_S = 900.0  # a first install downloads numpy, scipy, pydantic and pymavlink


def _env() -> dict[str, str]:
    """The environment without anything that points back into the tree."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return env | {"PYTHONDONTWRITEBYTECODE": "1", "PIP_DISABLE_PIP_VERSION_CHECK": "1"}


def _run(
    args: list[str], cwd: Path, timeout_s: float = 300.0, check: bool = True
) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(
        args, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=timeout_s
    )
    if check:
        assert done.returncode == 0, f"{args}: exit {done.returncode}\n{done.stdout}{done.stderr}"
    return done


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
         cwd=out, timeout_s=INSTALL_TIMEOUT_S)  # fmt: skip
    (built,) = out.glob("mavtrack-*.whl")
    return built


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bin/ of an empty venv with the wheel installed."""
    venv = tmp_path_factory.mktemp("venv")
    assert not venv.resolve().is_relative_to(ROOT.resolve())
    _run([sys.executable, "-m", "venv", str(venv)], cwd=venv)
    _run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", str(wheel)], cwd=venv,
         timeout_s=INSTALL_TIMEOUT_S)  # fmt: skip
    return venv / "bin"


def test_the_wheel_holds_mavtrack_only(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
    top = {n.split("/", 1)[0] for n in names}
    (metadata,) = top - {"mavtrack"}  # no sim, no config, no tests: one package
    assert metadata.startswith("mavtrack-") and metadata.endswith(".dist-info"), top
    assert "mavtrack/scenarios/scenario2.toml" in names
    assert "mavtrack/sim/__init__.py" in names and "mavtrack/sim/station/__init__.py" in names
    assert "mavtrack/mavlink/generated/mavtrack.py" in names
    assert not [n for n in names if "/tests/" in n or n.startswith(("sim/", "config/", "tests/"))]


def test_installed_commands_run_from_anywhere(installed: Path, tmp_path: Path) -> None:
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run([str(installed / "python"), "-c", "import mavtrack; print(mavtrack.__file__)"],
                 cwd=work).stdout.strip()  # fmt: skip
    assert Path(where).is_relative_to(installed.parent), where  # the install, not the tree

    demo = _run([str(installed / "mavtrack"), "demo", "--speed", "50", "--outdir", "D"], cwd=work)
    assert "demo: no figures: matplotlib is not installed" in demo.stderr
    summary = json.loads((work / "D" / "demo.json").read_text())
    assert summary["exit_codes"] == {"sim": 0, "serve": 0, "station": 0}

    _run([str(installed / "mavtrack"), "scenario", "scenario2", "--runs", "2", "--json", "F"],
         cwd=work)  # fmt: skip
    results = json.loads((work / "F").read_text())
    assert results["runs"] == 2 and results["convergence"]["before"]

    replay = _run([str(installed / "mavtrack"), "replay", "D/tracker.tlog"], cwd=work)
    assert json.loads(replay.stdout)["matches_recording"] is True
