"""``mavtrack replay --csv --map --truth --plots`` end to end on the replay regression's tlog:
the station's CSV columns, the map's positions, the score and the figures, from a recording."""

from __future__ import annotations

import csv
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mavtrack.cli import main
from mavtrack.config import TrackerConfig, load_scenario
from mavtrack.map_out import KML_NS
from mavtrack.replay import replay
from mavtrack.sim.station import CSV_COLUMNS
from mavtrack.sim.truth_csv import write_truth_csv
from mavtrack.sim.uav_plan import plan
from mavtrack.track_status import TrackStatus
from tests.data.make_replay_regression import HERE, T0_USEC, TLOG

ESTIMATES = 61
FIGURES = {"paths", "speed", "course", "elevation", "maneuver", "rmse"}


@pytest.fixture(scope="module")
def truth_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The truth of the flight the tlog recorded (make_replay_regression's scenario, seed 1)."""
    cfg = load_scenario(
        HERE.parents[1] / "config" / "scenario2.toml",
        ["run.duration_s=60", "target.maneuver.start_s=30"],
    )
    path = tmp_path_factory.mktemp("truth") / "truth.csv"
    write_truth_csv(path, plan(cfg, seed=1).truth)
    return path


@pytest.fixture(scope="module")
def estimates() -> list[dict]:
    return replay(TLOG, TrackerConfig()).estimates


def test_replay_writes_the_csv_the_map_the_score_and_the_figures(
    tmp_path: Path, truth_csv: Path, estimates: list[dict], capsys
) -> None:
    out = tmp_path / "out"
    argv = ["replay", str(TLOG), "--csv", str(out / "r.csv"), "--map", str(out / "r.geojson"),
            "--truth", str(truth_csv), "--plots", str(out / "plots"),
            "--json", str(out / "r.json")]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out.split("\nwrote ")[0])
    assert summary["estimates"] == ESTIMATES == len(estimates)
    assert summary["scored"]["estimates_scored"] == ESTIMATES
    assert summary["report"]["convergence"]["before"]["total"]["converged_fraction"] == 1.0
    assert json.loads((out / "r.json").read_text())["scored"] == summary["scored"]

    with (out / "r.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == CSV_COLUMNS
    body = [dict(zip(CSV_COLUMNS, r, strict=True)) for r in rows[1:]]
    assert len(body) == ESTIMATES
    for row, e in zip(body, estimates, strict=True):
        assert int(row["time_usec"]) == e["time_usec"] and int(row["target_id"]) == e["target_id"]
        assert (
            row["lat_deg"] == f"{e['lat'] / 1e7:.7f}" and row["lon_deg"] == f"{e['lon'] / 1e7:.7f}"
        )
        assert row["status"] == TrackStatus(e["status"]).name
        # received at the recording's time of the measurement it answered (1 Hz from T0)
        assert int(row["wall_time_usec"]) == T0_USEC + e["time_usec"]

    doc = json.loads((out / "r.geojson").read_text())
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("track") == 1 and kinds.count("truth") == 1
    assert kinds.count("estimate") == ESTIMATES
    (track,) = [f for f in doc["features"] if f["properties"]["kind"] == "track"]
    assert track["geometry"]["coordinates"] == [
        [e["lon"] / 1e7, e["lat"] / 1e7, round(e["alt_m"], 3)] for e in estimates
    ]  # [lon, lat, alt]: RFC 7946's order, altitude to the millimetre

    assert {p.stem for p in (out / "plots").glob("*.png")} == FIGURES


def test_replay_writes_kml(tmp_path: Path, estimates: list[dict], capsys) -> None:
    path = tmp_path / "r.kml"
    assert main(["replay", str(TLOG), "--map", str(path)]) == 0
    root = ET.parse(path).getroot()
    k = {"k": KML_NS}
    line = root.find("k:Document/k:Folder/k:Placemark/k:LineString/k:coordinates", k)
    assert line is not None and line.text is not None
    got = [[float(v) for v in c.split(",")] for c in line.text.split()]
    assert got == [[e["lon"] / 1e7, e["lat"] / 1e7, round(e["alt_m"], 3)] for e in estimates]
    assert len(root.findall("k:Document/k:Folder/k:Placemark/k:Point", k)) == ESTIMATES


def test_replay_without_matplotlib_says_so_and_exits_0(
    tmp_path: Path, truth_csv: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)  # import raises ImportError
    plots = tmp_path / "plots"
    argv = ["replay", str(TLOG), "--truth", str(truth_csv), "--plots", str(plots),
            "--map", str(tmp_path / "r.geojson")]  # fmt: skip
    assert main(argv) == 0
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if "matplotlib" in line]
    assert lines == [
        "mavtrack replay: --plots skipped: matplotlib is not installed (pip install matplotlib, "
        "or the extra mavtrack[plots])"
    ]
    summary = json.loads(captured.out)
    assert summary["scored"]["estimates_scored"] == 61  # the rest is done all the same
    assert not plots.exists() and (tmp_path / "r.geojson").is_file()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--plots", "p"], "--plots needs --truth"),
        (["--to", "udpout:127.0.0.1:9", "--csv", "x.csv"], "not with --to"),
    ],
)
def test_replay_refuses_what_cannot_be_done_before_it_starts(
    tmp_path: Path, capsys, extra: list[str], message: str
) -> None:
    assert main(["replay", str(TLOG), *extra]) == 2
    assert message in capsys.readouterr().err


def test_a_map_file_of_another_kind_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["replay", str(TLOG), "--map", "track.txt"])
    assert info.value.code == 2
    assert ".geojson or .kml" in capsys.readouterr().err
