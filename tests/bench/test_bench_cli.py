"""``mavtrack bench`` without its peers, and the bench package's lazy imports (no extra needed)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from mavtrack import bench
from mavtrack.bench import scale
from mavtrack.bench.loopback import percentile
from mavtrack.bench.traffic import ESTIMATE_ID, MEASUREMENT_ID, make_traffic, message_id
from mavtrack.cli import main
from mavtrack.mavlink import Codec


def test_bench_says_what_is_missing(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(bench, "missing_peers", lambda: ["filterpy", "stonesoup"])
    assert main(["bench", "--quick"]) == 2
    assert "pip install '.[bench]'" in capsys.readouterr().err


def test_importing_the_bench_imports_no_peer() -> None:
    code = "import sys, mavtrack.bench; print(sorted({'filterpy', 'stonesoup'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_traffic_is_one_fix_then_every_target() -> None:
    tr = make_traffic(targets=3, rounds=2, round_s=0.5, start_s=2.0)
    assert tr.measurement == [False, True, True, True] * 2 and tr.measurements == 6
    frames = [f for raw in tr.frames for f in Codec(0, 0).decode(raw).frames]
    assert [f.name for f in frames[:2]] == ["GLOBAL_POSITION_INT", "MAVTRACK_TARGET_MEASUREMENT"]
    assert [f.message.target_id for f in frames[5:8]] == [1, 2, 3]
    assert {f.message.time_usec for f in frames[5:8]} == {2_500_000}
    assert message_id(tr.frames[1]) == MEASUREMENT_ID != ESTIMATE_ID
    assert message_id(b"\xfe\x00") == -1


def test_percentile_interpolates() -> None:
    assert percentile([3.0, 1.0, 2.0, 4.0], 50) == 2.5
    assert percentile([1.0, 2.0], 100) == 2.0
    assert percentile([], 50) != percentile([], 50)  # NaN


def test_bench_figures_names_what_it_takes(capsys: pytest.CaptureFixture[str]) -> None:
    for bad in ("nosuch", "scale,nosuch", ","):
        with pytest.raises(SystemExit) as exc:
            main(["bench", "--figures", bad])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "--figures" in err and "unknown figure" in err and "monte_carlo_memory" in err


def test_bench_runs_only_the_figures_asked_and_writes_the_curve(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    seen: list[tuple[str, ...]] = []

    def fake_run_bench(quick: bool, figures: tuple[str, ...], progress: object) -> dict[str, Any]:
        seen.append(figures)
        return {"figures": {"scale": {"tracks": [1]}}, "targets": []}

    written: list[Path] = []
    monkeypatch.setattr(bench, "missing_peers", lambda: [])
    monkeypatch.setattr(bench, "run_bench", fake_run_bench)
    monkeypatch.setattr(bench, "format_table", lambda report: "the table")
    monkeypatch.setattr(scale, "write_scale_figure", lambda fig, path: written.append(path) or path)
    out = tmp_path / "r.json"
    args = ["bench", "--quick", "--figures", "scale,junk", "--json", str(out)]
    assert main([*args, "--plots", str(tmp_path)]) == 0
    assert seen == [("scale", "junk")] and written == [tmp_path / "scale.png"]
    assert json.loads(out.read_text())["command"] == "mavtrack bench --quick --figures scale,junk"
    captured = capsys.readouterr()
    assert (
        captured.out.startswith("the table\n") and f"wrote {tmp_path / 'scale.png'}" in captured.err
    )


def test_bench_plots_makes_its_directory(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The figure comes after a long run: a --plots directory not there yet is made, as every
    other --plots does, rather than losing the figure to a FileNotFoundError."""
    monkeypatch.setattr(bench, "missing_peers", lambda: [])
    monkeypatch.setattr(
        bench, "run_bench", lambda quick, figures, progress: {"figures": {"scale": {}}}
    )
    monkeypatch.setattr(bench, "format_table", lambda report: "the table")
    monkeypatch.setattr(
        scale, "write_scale_figure", lambda fig, path: path.write_bytes(b"") or path
    )
    out = tmp_path / "not" / "yet"
    assert main(["bench", "--quick", "--figures", "scale", "--plots", str(out)]) == 0
    assert (out / "scale.png").exists()
