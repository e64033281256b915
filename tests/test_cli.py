from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from mavtrack.cli import main
from tests.conftest import CONFIG_DIR, ROOT


def test_scenario_command_prints_table_and_writes_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r.json"
    code = main(
        [
            "scenario",
            str(CONFIG_DIR / "scenario1.toml"),
            "--runs",
            "4",
            "--seed",
            "2",
            "--json",
            str(out),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "scenario1: 4 Monte Carlo runs, seed 2" in printed
    report = json.loads(out.read_text())
    assert report["runs"] == 4 and report["convergence"]["before"]["speed"]["paper_s"] == 84.0


def test_bad_config_exits_2_with_clear_message(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(
        (CONFIG_DIR / "scenario1.toml")
        .read_text()
        .replace("speed_mps = 400.0", "speed_kts = 777.0")
    )
    assert main(["scenario", str(bad), "--runs", "1"]) == 2
    err = capsys.readouterr().err
    assert (
        "configuration error" in err
        and "target.speed_kts: unknown key; did you mean 'speed_mps'?" in err
    )


def test_console_entry_point_runs_as_module() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "mavtrack", "--version"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    assert proc.stdout.startswith("mavtrack ")


def test_bad_connection_string_is_a_clear_error(capsys) -> None:
    assert main(["serve", "--in", "tcp:1.2.3.4:5", "--out", "udpout:127.0.0.1:9"]) == 2
    assert "bad connection string 'tcp:1.2.3.4:5'" in capsys.readouterr().err


def test_replay_of_a_recording_without_measurements(tmp_path: Path, capsys) -> None:
    from mavtrack.mavlink import Codec, TlogWriter, dialect

    log = tmp_path / "hb.tlog"
    with TlogWriter(log) as w:
        w.write(1_000_000, Codec(1, 1).encode(dialect.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)))
    assert main(["replay", str(log), "--json", str(tmp_path / "r.json")]) == 0
    captured = capsys.readouterr()
    assert "no target measurements" in captured.err
    summary = json.loads((tmp_path / "r.json").read_text())
    assert summary["messages_by_type"] == {"HEARTBEAT": 1} and summary["estimates"] == []


def test_compare_over_the_config_glob_skips_the_tracker_file(tmp_path: Path, capsys) -> None:
    """`mavtrack compare config/*.toml` takes in tracker.toml: skipped with a note, and every
    method of every scenario is in the JSON."""
    out = tmp_path / "out.json"
    files = [str(CONFIG_DIR / "tracker.toml"), str(CONFIG_DIR / "scenario1.toml")]
    argv = ["compare", *files, "--runs", "2", "--set", "run.duration_s=320", "--json", str(out)]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "skipping" in captured.err and "tracker.toml" in captured.err
    reports = json.loads(out.read_text())
    assert [(r["scenario"], r["method"]) for r in reports] == [
        ("scenario1", "paper"),
        ("scenario1", "imm"),
        ("scenario1", "vsimm"),
    ]


def test_compare_checks_every_file_before_running_any(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text((CONFIG_DIR / "scenario1.toml").read_text().replace("[run]", "[rnu]"))
    argv = ["compare", str(CONFIG_DIR / "scenario1.toml"), str(bad), "--runs", "2"]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "bad.toml" in captured.err and "summary" not in captured.out  # nothing ran
    assert main(["compare", str(CONFIG_DIR / "tracker.toml")]) == 2
    assert "no scenario" in capsys.readouterr().err
