from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mavtrack.cli import _write_json, main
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


@pytest.mark.parametrize(
    ("argv", "why"),
    [
        (["serve", "--in", "tcp:1.2.3.4:0"], "tcp port must be in 1..65535"),
        (["serve", "--out", "tcpin::5760"], "host must not be empty"),
        (["sim", "--out", "/dev/ttyUSB0,fast"], "baud must be a number"),
        (["station", "--in", "ftp:h:1"], "scheme 'ftp' is not one of"),
    ],
)
def test_bad_connection_string_is_a_clear_error_exit_2(capsys, argv, why) -> None:
    with pytest.raises(SystemExit) as info:  # argparse: checked before anything starts
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"bad connection string {argv[2]!r}" in err and why in err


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


# --- a recorded target's recording is checked before anything runs ---------------------------

RECORDED = """\
name = "recorded"
[run]
duration_s = 60.0
measurement_interval_s = 1.0
[observer]
speed_mps = 20.0
course_deg = 90.0
[target]
initial_range_m = 8000.0
initial_bearing_deg = 30.0
initial_elevation_deg = 2.0
recording = "junk.tlog"
[sensor]
range_sigma_m = 10.0
bearing_sigma_deg = 0.33
elevation_sigma_deg = 0.33
"""


def bad_recording(tmp_path: Path) -> Path:
    """A recorded scenario that validates, whose recording (beside it) holds no flight."""
    (tmp_path / "junk.tlog").write_bytes(b"this is not a tlog at all\n" * 100)
    path = tmp_path / "recorded.toml"
    path.write_text(RECORDED)
    return path


def test_compare_checks_a_recording_before_running_any(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = bad_recording(tmp_path)
    argv = ["compare", str(CONFIG_DIR / "scenario1.toml"), str(bad), "--runs", "1"]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "scenario1" not in captured.out  # nothing ran
    junk = tmp_path / "junk.tlog"
    assert captured.err == (
        f"mavtrack: configuration error: target.recording {junk}: "
        "no GLOBAL_POSITION_INT in this recording\n"
    )


def test_demo_checks_the_recording_before_starting_a_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    outdir = tmp_path / "demo"
    argv = ["demo", "--scenario", str(bad_recording(tmp_path)), "--outdir", str(outdir)]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "station on udp port" not in captured.out and not outdir.exists()  # none started
    assert captured.err.startswith("mavtrack: configuration error: target.recording ")
    assert "junk.tlog: no GLOBAL_POSITION_INT in this recording" in captured.err


def test_json_reports_are_strict_json(tmp_path: Path) -> None:
    """The reports give a non-finite value as null: a NaN or an infinity is refused, nothing
    written; a replay's estimates keep the wire's NaN (its "unknown")."""
    out = tmp_path / "r.json"
    with pytest.raises(ValueError, match=r"r\.json: not written: Out of range float values"):
        _write_json(out, {"maneuver_intervals_s": [[10.0, float("inf")]]})
    assert not out.exists()
    _write_json(out, {"nis": float("nan")}, allow_nan=True)
    assert out.read_text() == '{\n "nis": NaN\n}\n'
    replayed = tmp_path / "replay.json"
    log = ROOT / "tests" / "data" / "replay_regression.tlog"
    assert main(["replay", str(log), "--json", str(replayed)]) == 0
    assert "NaN" in replayed.read_text()
