"""``mavtrack station --map``: what it received, and the truth, as GeoJSON or KML on exit."""

from __future__ import annotations

import asyncio
import csv
import json
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.geodesy import enu_to_geodetic
from mavtrack.map_out import KML_NS
from mavtrack.mavlink import Codec, Message
from mavtrack.service.udp import UdpLink
from mavtrack.sim.station import run_station
from mavtrack.sim.truth_csv import TruthRecord, write_truth_csv
from tests.conftest import without_maneuver
from tests.sim.test_station import truth_estimates, truth_record

TIMEOUT_S = 10.0


def _rows(path: Path) -> int:
    with path.open(newline="") as f:
        return sum(1 for _ in csv.reader(f)) - 1


async def _station(tmp_path: Path, messages: list[Message], **options: Any) -> dict[str, Any]:
    """A station fed ``messages`` (as the tracker), stopped once it recorded every one."""
    listening: asyncio.Future[str] = asyncio.get_running_loop().create_future()
    stop = asyncio.Event()
    csv_path = tmp_path / "estimates.csv"
    station = asyncio.create_task(
        run_station(
            "udpin:127.0.0.1:0", csv_path=csv_path, stop=stop,
            on_listening=listening.set_result, **options,
        )
    )  # fmt: skip
    port = int((await asyncio.wait_for(listening, TIMEOUT_S)).rsplit(":", 1)[1])
    codec = Codec(1, 191)
    async with await UdpLink.open(f"udpout:127.0.0.1:{port}") as tracker:
        for m in messages:
            tracker.send(codec.encode(m))
        deadline = time.monotonic() + TIMEOUT_S
        while _rows(csv_path) < len(messages):
            assert time.monotonic() < deadline, "the station did not record every estimate"
            await asyncio.sleep(0.02)
    stop.set()
    outcome: dict[str, Any] = await asyncio.wait_for(station, 60.0)
    return outcome


@pytest.fixture
def record(scenario2: ScenarioConfig) -> TruthRecord:
    straight = without_maneuver(scenario2, 0.0)
    run = straight.run.model_copy(update={"duration_s": 30.0})
    return truth_record(straight.model_copy(update={"run": run}), seed=11)


def test_the_station_maps_its_track_and_the_truth(tmp_path: Path, record: TruthRecord) -> None:
    write_truth_csv(tmp_path / "truth.csv", record)
    sent = truth_estimates(record)
    outcome = asyncio.run(
        _station(tmp_path, sent, truth_path=tmp_path / "truth.csv", map_path=tmp_path / "m.geojson")
    )
    assert "score_error" not in outcome
    doc = json.loads((tmp_path / "m.geojson").read_text())
    features = {f["properties"]["kind"]: f for f in doc["features"]}  # one of each, the last
    assert features["track"]["geometry"]["coordinates"] == [
        [m.lon / 1e7, m.lat / 1e7, round(m.alt_m, 3)] for m in sent
    ]
    points = [f for f in doc["features"] if f["properties"]["kind"] == "estimate"]
    assert [p["properties"]["time_usec"] for p in points] == [m.time_usec for m in sent]
    assert {p["properties"]["status"] for p in points} == {"TRACKING"}
    assert all(p["properties"]["wall_time"].endswith("Z") for p in points)  # received at
    o = record.scenario.origin
    geo = enu_to_geodetic(record.target_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    truth = features["truth"]["geometry"]["coordinates"]
    assert len(truth) == record.times_s.shape[0]
    for (lon, lat, alt), la, lo, al in zip(truth, geo.lat_deg, geo.lon_deg, geo.alt_m, strict=True):
        assert (lon, lat) == (float(lo), float(la)) and alt == round(float(al), 3)


def test_a_kml_map_without_a_readable_truth(tmp_path: Path, record: TruthRecord) -> None:
    """A truth file still not there when the station stops (it may be written after the start):
    a score error, and the map all the same, without the truth."""
    sent = truth_estimates(record)[:5]
    outcome = asyncio.run(
        _station(tmp_path, sent, truth_path=tmp_path / "truth.csv", map_path=tmp_path / "m.kml")
    )
    assert "score_error" in outcome
    root = ET.parse(tmp_path / "m.kml").getroot()
    names = [
        e.text for e in root.iterfind(f"{{{KML_NS}}}Document/{{{KML_NS}}}Folder/{{{KML_NS}}}name")
    ]
    assert names == ["target 1"]
