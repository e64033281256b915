"""Tracks on a map: GeoJSON (RFC 7946) and KML 2.2 (Google Earth). Pure: points in, text out.

GeoJSON: a FeatureCollection with, per target, a LineString of its estimates in time order
(``"kind": "track"``) and a Point per estimate (``"kind": "estimate"``) with its time and
status; the truth, when given, is one more LineString (``"kind": "truth"``). Positions are
``[longitude, latitude, altitude]`` in that order (RFC 7946 section 3.1.1), degrees WGS-84 and
metres above the WGS-84 ellipsoid, which is what the estimates carry: no conversion. A target
with a single estimate has its Point and no LineString (which needs two positions).

KML: a Document with a Folder per target (its path as a LineString, each estimate a Placemark
stamped with the receive time when known, so Google Earth's time slider plays the track) and
one for the truth. KML's ``absolute`` altitude is above mean sea level, where the estimates'
is above the ellipsoid: in Google Earth the paths sit the local geoid height (tens of metres)
off; their horizontal positions are exact.

Times: ``time_s`` is the estimate's own time (the UAV's clock, seconds since its boot), the
same as the CSV's ``time_usec``; ``wall_time`` (ISO 8601, UTC) is when it was received, when
known (the station's clock, or the tlog's record time in a replay).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from .geodesy import enu_to_geodetic
from .track_status import TrackStatus

MapFormat = Literal["geojson", "kml"]
MAP_SUFFIXES: Final[dict[str, MapFormat]] = {".geojson": "geojson", ".kml": "kml"}
KML_NS: Final = "http://www.opengis.net/kml/2.2"


def status_name(status: int) -> str:
    """The MAVTRACK_TRACK_STATUS name, or ``UNKNOWN_<n>``."""
    try:
        return TrackStatus(status).name
    except ValueError:
        return f"UNKNOWN_{status}"


@dataclass(frozen=True)
class MapPoint:
    """One estimate, where and when it puts its target."""

    target_id: int
    time_usec: int  # the estimate's time (the UAV's clock)
    lat_deg: float  # WGS-84
    lon_deg: float
    alt_m: float  # above the WGS-84 ellipsoid
    status: str  # MAVTRACK_TRACK_STATUS name
    wall_time_usec: int | None = None  # when it was received (Unix time), when known

    @classmethod
    def from_fields(cls, fields: Mapping[str, Any], wall_time_usec: int | None = None) -> MapPoint:
        """From MAVTRACK_TRACK_ESTIMATE's fields by wire name (``lat``/``lon`` degE7), as
        ``mavtrack replay`` gives them."""
        return cls(
            target_id=int(fields["target_id"]),
            time_usec=int(fields["time_usec"]),
            lat_deg=int(fields["lat"]) / 1e7,  # degE7: the decimal degrees, digit for digit
            lon_deg=int(fields["lon"]) / 1e7,
            alt_m=float(fields["alt_m"]),
            status=status_name(int(fields["status"])),
            wall_time_usec=wall_time_usec,
        )

    @property
    def finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m))


@dataclass(frozen=True)
class TruthPath:
    """The target's true path: per time, WGS-84 degrees and metres above the ellipsoid."""

    times_s: tuple[float, ...]
    lat_deg: tuple[float, ...]
    lon_deg: tuple[float, ...]
    alt_m: tuple[float, ...]

    @classmethod
    def from_enu(
        cls,
        times_s: np.ndarray,
        target_enu_m: np.ndarray,
        origin_lat_deg: float,
        origin_lon_deg: float,
        origin_alt_m: float,
    ) -> TruthPath:
        """From the truth's (T, 3) positions in the scenario's ENU frame tied to the origin."""
        geo = enu_to_geodetic(
            np.asarray(target_enu_m, dtype=np.float64), origin_lat_deg, origin_lon_deg,
            origin_alt_m,
        )  # fmt: skip
        return cls(_floats(times_s), _floats(geo.lat_deg), _floats(geo.lon_deg), _floats(geo.alt_m))

    def positions(self) -> list[tuple[float, float, float]]:
        """``(lon, lat, alt)`` per time, the finite ones."""
        return [
            (lon, lat, alt)
            for lat, lon, alt in zip(self.lat_deg, self.lon_deg, self.alt_m, strict=True)
            if math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)
        ]


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in np.atleast_1d(values))


def map_format(path: str | Path) -> MapFormat:
    """The format a map file's name asks for (by its extension); ValueError for another."""
    suffix = Path(path).suffix.lower()
    if suffix not in MAP_SUFFIXES:
        known = " or ".join(MAP_SUFFIXES)
        raise ValueError(f"{path}: a map is {known} (by the file's extension)")
    return MAP_SUFFIXES[suffix]


def map_text(path: str | Path, points: Iterable[MapPoint], truth: TruthPath | None = None) -> str:
    """The map for ``path``'s extension: :func:`geojson` or :func:`kml`."""
    return (geojson if map_format(path) == "geojson" else kml)(points, truth)


def by_target(points: Iterable[MapPoint]) -> dict[int, list[MapPoint]]:
    """The finite points per target (targets in id order), each in time order."""
    out: dict[int, list[MapPoint]] = {}
    for p in points:
        if p.finite:
            out.setdefault(p.target_id, []).append(p)
    return {t: sorted(out[t], key=lambda p: p.time_usec) for t in sorted(out)}


def _position(p: MapPoint) -> list[float]:
    return [p.lon_deg, p.lat_deg, round(p.alt_m, 3)]  # mm: the wire's resolution is coarser


def _wall_time(usec: int) -> str:
    """ISO 8601 UTC to the microsecond, ``Z``-suffixed (KML's xsd:dateTime too)."""
    t = datetime.fromtimestamp(usec // 1_000_000, UTC).replace(microsecond=usec % 1_000_000)
    return t.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _point_properties(p: MapPoint) -> dict[str, Any]:
    props: dict[str, Any] = {
        "kind": "estimate",
        "target_id": p.target_id,
        "time_s": p.time_usec / 1e6,
        "time_usec": p.time_usec,
        "status": p.status,
    }
    if p.wall_time_usec is not None:
        props["wall_time"] = _wall_time(p.wall_time_usec)
    return props


def geojson(points: Iterable[MapPoint], truth: TruthPath | None = None) -> str:
    """The tracks (and the truth) as an RFC 7946 FeatureCollection."""
    features: list[dict[str, Any]] = []
    for target_id, track in by_target(points).items():
        if len(track) >= 2:
            features.append(
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "LineString",
                        "coordinates": [_position(p) for p in track],
                    },
                    "properties": {
                        "kind": "track",
                        "target_id": target_id,
                        "estimates": len(track),
                        "first_time_s": track[0].time_usec / 1e6,
                        "last_time_s": track[-1].time_usec / 1e6,
                    },
                }
            )
        features += [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": _position(p)},
                "properties": _point_properties(p),
            }
            for p in track
        ]
    if truth is not None:
        positions = truth.positions()
        if len(positions) >= 2:
            features.append(
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "LineString",
                        "coordinates": [[lon, lat, round(alt, 3)] for lon, lat, alt in positions],
                    },
                    "properties": {
                        "kind": "truth",
                        "first_time_s": truth.times_s[0],
                        "last_time_s": truth.times_s[-1],
                    },
                }
            )
    return json.dumps({"type": "FeatureCollection", "features": features}, allow_nan=False) + "\n"


def _kml_coordinates(positions: Sequence[tuple[float, float, float]]) -> str:
    return " ".join(f"{lon!r},{lat!r},{round(alt, 3)!r}" for lon, lat, alt in positions)


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    element = ET.SubElement(parent, f"{{{KML_NS}}}{tag}", attrib)
    if text is not None:
        element.text = text
    return element


def _line(folder: ET.Element, name: str, style: str, coordinates: str) -> None:
    placemark = _sub(folder, "Placemark")
    _sub(placemark, "name", name)
    _sub(placemark, "styleUrl", f"#{style}")
    line = _sub(placemark, "LineString")
    _sub(line, "altitudeMode", "absolute")
    _sub(line, "coordinates", coordinates)


def _style(doc: ET.Element, style_id: str, line_color: str, icon_scale: float) -> None:
    """KML colours are aabbggrr."""
    style = _sub(doc, "Style", id=style_id)
    line = _sub(style, "LineStyle")
    _sub(line, "color", line_color)
    _sub(line, "width", "2")
    icon = _sub(style, "IconStyle")
    _sub(icon, "color", line_color)
    _sub(icon, "scale", f"{icon_scale:g}")
    _sub(_sub(style, "LabelStyle"), "scale", "0")  # a name per point would hide the map


def kml(points: Iterable[MapPoint], truth: TruthPath | None = None) -> str:
    """The tracks (and the truth) as a KML 2.2 document."""
    ET.register_namespace("", KML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _sub(root, "Document")
    _sub(doc, "name", "mavtrack")
    _style(doc, "track", "ff0000ff", 0.5)  # red
    _style(doc, "truth", "ff00ff00", 0.5)  # green
    for target_id, track in by_target(points).items():
        folder = _sub(doc, "Folder")
        _sub(folder, "name", f"target {target_id}")
        if len(track) >= 2:
            coords = _kml_coordinates([(p.lon_deg, p.lat_deg, p.alt_m) for p in track])
            _line(folder, f"target {target_id} track", "track", coords)
        for p in track:
            placemark = _sub(folder, "Placemark")
            _sub(placemark, "name", f"target {target_id} t={p.time_usec / 1e6:.3f}s {p.status}")
            if p.wall_time_usec is not None:
                _sub(_sub(placemark, "TimeStamp"), "when", _wall_time(p.wall_time_usec))
            _sub(placemark, "styleUrl", "#track")
            data = _sub(placemark, "ExtendedData")
            for key, value in _point_properties(p).items():
                _sub(_sub(data, "Data", name=key), "value", str(value))
            point = _sub(placemark, "Point")
            _sub(point, "altitudeMode", "absolute")
            _sub(point, "coordinates", _kml_coordinates([(p.lon_deg, p.lat_deg, p.alt_m)]))
    if truth is not None and len(truth.positions()) >= 2:
        folder = _sub(doc, "Folder")
        _sub(folder, "name", "truth")
        _line(folder, "truth", "truth", _kml_coordinates(truth.positions()))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"
