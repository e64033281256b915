"""The map writer: GeoJSON (RFC 7946: [lon, lat, alt]) and KML, from estimates and a truth."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from mavtrack.map_out import KML_NS, MapPoint, TruthPath, geojson, kml, map_format, map_text
from mavtrack.track_status import TrackStatus

K = {"k": KML_NS}
WALL_USEC = 1_765_584_000_000_000  # 2025-12-13 00:00 UTC


def fields(target_id: int, t_s: float, lat_e7: int, lon_e7: int, alt_m: float, status: int):
    """MAVTRACK_TRACK_ESTIMATE's fields that the map reads, as a replay gives them."""
    return {
        "target_id": target_id,
        "time_usec": round(t_s * 1e6),
        "lat": lat_e7,
        "lon": lon_e7,
        "alt_m": alt_m,
        "status": status,
    }


ESTIMATES = [
    fields(1, 0.0, -353362831, 1491653045, 993.926, TrackStatus.INITIATING),
    fields(2, 0.5, -353000000, 1491000000, 500.0, TrackStatus.INITIATING),  # one estimate only
    fields(1, 1.0, -353396728, 1491655530, 983.8461, TrackStatus.TRACKING),
    fields(1, 2.0, -353432896, 1491668059, 1009.109, TrackStatus.COASTING),
]
POINTS = [MapPoint.from_fields(f, WALL_USEC + round(f["time_usec"])) for f in ESTIMATES]
TRUTH = TruthPath((0.0, 1.0, 2.0), (-35.3363, -35.3397, -35.3433), (149.1653, 149.1656, 149.1668),
                  (1000.0, 1000.0, 1000.0))  # fmt: skip


def test_geojson_is_rfc7946_lon_lat_alt_and_matches_the_estimates() -> None:
    doc = json.loads(geojson(POINTS, TRUTH))
    assert doc["type"] == "FeatureCollection"
    feats = doc["features"]
    tracks = [f for f in feats if f["properties"]["kind"] == "track"]
    points = [f for f in feats if f["properties"]["kind"] == "estimate"]
    (truth,) = [f for f in feats if f["properties"]["kind"] == "truth"]
    # target 1: a LineString in time order; target 2 (one estimate): a Point and no line
    assert [t["properties"]["target_id"] for t in tracks] == [1]
    assert tracks[0]["geometry"]["type"] == "LineString"
    mine = [e for e in ESTIMATES if e["target_id"] == 1]
    assert tracks[0]["geometry"]["coordinates"] == [
        [e["lon"] / 1e7, e["lat"] / 1e7, round(e["alt_m"], 3)] for e in mine
    ]
    by_time = sorted(ESTIMATES, key=lambda e: (e["target_id"], e["time_usec"]))
    assert [p["geometry"]["type"] for p in points] == ["Point"] * 4
    assert [p["geometry"]["coordinates"] for p in points] == [
        [e["lon"] / 1e7, e["lat"] / 1e7, round(e["alt_m"], 3)] for e in by_time
    ]
    for p, e in zip(points, by_time, strict=True):
        lon, lat, _ = p["geometry"]["coordinates"]
        assert -180 <= lon <= 180 and -90 <= lat <= 90 and lon > 100  # not swapped
        props = p["properties"]
        assert props["target_id"] == e["target_id"] and props["time_usec"] == e["time_usec"]
        assert props["time_s"] == e["time_usec"] / 1e6
        assert props["status"] == TrackStatus(e["status"]).name
        assert props["wall_time"].startswith("2025-12-13T00:00:0") and props["wall_time"][-1] == "Z"
    assert truth["geometry"]["coordinates"] == [
        [lon, lat, alt]
        for lat, lon, alt in zip(TRUTH.lat_deg, TRUTH.lon_deg, TRUTH.alt_m, strict=True)
    ]
    assert "truth" not in {f["properties"]["kind"] for f in json.loads(geojson(POINTS))["features"]}


def test_kml_parses_and_carries_the_same_positions() -> None:
    root = ET.fromstring(kml(POINTS, TRUTH).encode())
    assert root.tag == f"{{{KML_NS}}}kml"
    folders = root.findall("k:Document/k:Folder", K)
    assert [f.findtext("k:name", namespaces=K) for f in folders] == [
        "target 1",
        "target 2",
        "truth",
    ]
    line = folders[0].find("k:Placemark/k:LineString/k:coordinates", K)
    assert line is not None and line.text is not None
    got = [[float(v) for v in c.split(",")] for c in line.text.split()]
    mine = [e for e in ESTIMATES if e["target_id"] == 1]
    assert got == [[e["lon"] / 1e7, e["lat"] / 1e7, round(e["alt_m"], 3)] for e in mine]
    marks = folders[0].findall("k:Placemark[k:Point]", K)
    assert len(marks) == 3
    when = [m.findtext("k:TimeStamp/k:when", namespaces=K) for m in marks]
    assert when == ["2025-12-13T00:00:00.000000Z", "2025-12-13T00:00:01.000000Z",
                    "2025-12-13T00:00:02.000000Z"]  # fmt: skip
    status = [
        m.findtext("k:ExtendedData/k:Data[@name='status']/k:value", namespaces=K) for m in marks
    ]
    assert status == ["INITIATING", "TRACKING", "COASTING"]
    assert folders[1].find("k:Placemark/k:LineString", K) is None  # one estimate: no line
    assert folders[2].find("k:Placemark/k:LineString/k:coordinates", K) is not None


def test_non_finite_positions_are_left_out_and_json_stays_strict() -> None:
    bad = MapPoint(3, 0, math.nan, 149.0, 100.0, "TRACKING")
    doc = json.loads(geojson([*POINTS, bad]))
    assert 3 not in {f["properties"].get("target_id") for f in doc["features"]}
    ET.fromstring(kml([bad]).encode())


def test_the_format_is_the_file_s_extension() -> None:
    assert map_format("out/a.geojson") == "geojson" and map_format("A.KML") == "kml"
    with pytest.raises(ValueError, match=r"\.geojson or \.kml"):
        map_format("a.json")
    assert json.loads(map_text("x.geojson", POINTS))["type"] == "FeatureCollection"
    assert map_text("x.kml", POINTS).startswith("<?xml")


def test_truth_from_the_scenario_frame_is_placed_on_the_earth() -> None:
    path = TruthPath.from_enu(
        np.array([0.0, 1.0]), np.array([[0.0, 0.0, 0.0], [0.0, 1000.0, 0.0]]), -35.0, 149.0, 10.0
    )
    assert path.lat_deg[0] == pytest.approx(-35.0) and path.lon_deg[0] == pytest.approx(149.0)
    assert path.alt_m[0] == pytest.approx(10.0, abs=1e-6)
    assert path.lat_deg[1] > -35.0 and path.lon_deg[1] == pytest.approx(149.0)  # 1 km north
