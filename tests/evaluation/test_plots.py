"""The figures: six readable PNGs per run, and a clear error without matplotlib."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mavtrack.config import load_scenario
from mavtrack.evaluation.montecarlo import ScenarioResult
from mavtrack.evaluation.plots import FIGURES, _flagged_spans_s, write_figures
from mavtrack.scenario_runs import run_scenario

CONFIG = Path(__file__).resolve().parents[2] / "config"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> ScenarioResult:
    cfg = load_scenario(CONFIG / "scenario2.toml")
    cfg = cfg.model_copy(update={"run": cfg.run.model_copy(update={"duration_s": 400.0})})
    return run_scenario(cfg, runs=3, seed=7)


@pytest.mark.slow
def test_writes_six_nonblank_pngs(result: ScenarioResult, tmp_path: Path) -> None:
    image = pytest.importorskip("matplotlib.image")
    outdir = tmp_path / "figures"  # does not exist yet: write_figures creates it

    paths = write_figures(result, outdir, run_index=1)

    assert paths == [outdir / f"{name}.png" for name in FIGURES]
    assert sorted(p.name for p in outdir.iterdir()) == sorted(f"{n}.png" for n in FIGURES)
    for path in paths:
        assert path.read_bytes()[:8] == PNG_SIGNATURE, path.name
        pixels = image.imread(path)
        assert pixels.shape[0] > 300 and pixels.shape[1] > 500, path.name
        assert float(np.var(pixels[..., :3])) > 0.0, f"{path.name} is blank"


def test_rejects_a_run_the_result_does_not_hold(result: ScenarioResult, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    with pytest.raises(IndexError, match="run_index 3"):
        write_figures(result, tmp_path, run_index=3)
    assert list(tmp_path.iterdir()) == []


def test_without_matplotlib_says_how_to_install_it(
    result: ScenarioResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    outdir = tmp_path / "figures"

    with pytest.raises(RuntimeError, match=r"pip install 'mavtrack\[plots\]'"):
        write_figures(result, outdir)
    assert not outdir.exists()


def test_flagged_spans_cover_each_block_half_a_step_either_side() -> None:
    times_s = np.arange(8, dtype=np.float64) * 2.0
    flags = np.array([True, False, True, True, False, False, True, False])

    spans = _flagged_spans_s(times_s, flags)

    assert spans == [(-1.0, 1.0), (3.0, 7.0), (11.0, 13.0)]
    assert _flagged_spans_s(times_s, np.zeros(8, dtype=bool)) == []
