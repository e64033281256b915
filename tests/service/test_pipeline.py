from __future__ import annotations

import math

import numpy as np

from mavtrack import geodesy
from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec, covariance_from_upper_triangle, dialect
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.tracker import TrackStatus
from tests.service.conftest import (
    ORIGIN,
    frames,
    measurement_frame,
    ownship_frame,
    target_enu,
)


def feed(pipeline: TrackerPipeline, raw: bytes) -> list:
    out = []
    for f in frames(raw):
        out += pipeline.handle(f).messages
    return out


def run(pipeline: TrackerPipeline, seconds: int, rng: np.random.Generator | None) -> list:
    uav = Codec(1, 1)
    estimates = []
    for k in range(seconds * 5 + 1):
        t = k / 5
        feed(pipeline, ownship_frame(uav, t))
        if k % 5 == 0:
            estimates += feed(pipeline, measurement_frame(uav, t, rng))
    return estimates


def test_estimates_follow_the_target_geodetically() -> None:
    pipeline = TrackerPipeline(TrackerConfig())
    out = run(pipeline, 120, np.random.default_rng(1))
    est = [m for m in out if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"]
    adsb = [m for m in out if m.get_type() == "ADSB_VEHICLE"]
    assert len(est) == len(adsb) == 121  # one estimate (and its traffic twin) per measurement
    assert [e.status for e in est[:3]] == [
        TrackStatus.INITIATING,
        TrackStatus.TRACKING,
        TrackStatus.TRACKING,
    ]
    assert [e.update_count for e in est[:3]] == [1, 2, 3]
    last = est[-1]
    true_lat, true_lon, true_alt = geodesy.enu_to_geodetic(target_enu(120.0), *ORIGIN)
    err_enu = geodesy.geodetic_to_enu(
        last.lat * 1e-7, last.lon * 1e-7, last.alt_m, true_lat, true_lon, true_alt
    )
    assert np.linalg.norm(err_enu[:2]) < 30.0, err_enu  # metres, at ~30 km range
    # velocity reported in the target's local frame: (100, -250, 0) rotated by < 0.1 deg
    assert math.isclose(last.speed_mps, math.hypot(100.0, 250.0), abs_tol=1.0)
    course = math.degrees(math.atan2(100.0, -250.0)) % 360
    assert abs(math.degrees(last.course_rad) - course) < 0.5
    p = covariance_from_upper_triangle(last.covariance)
    assert np.all(np.linalg.eigvalsh(p) > 0)
    # the ADS-B twin carries the same position and course for a stock ground station
    assert adsb[-1].lat == last.lat and adsb[-1].lon == last.lon
    assert abs(adsb[-1].heading / 100 - math.degrees(last.course_rad)) < 0.01
    assert adsb[-1].ICAO_address == TrackerConfig().service.adsb_icao_base + 1
    c = pipeline.sources[(1, 1)]
    assert c.received == 601 + 121 and c.fused == c.received - c.rejected.total()
    assert c.reconciles()


def test_frame_rotation_matters_far_from_the_frame_origin(monkeypatch) -> None:
    """The sensor measures in the observer's level frame; 45 km from the tracker's origin that
    is turned ~0.4 deg from the tracker's ENU, more than the bearing noise."""
    from mavtrack.config import FrameConfig, OriginConfig
    from mavtrack.frames import LocalFrame

    far = OriginConfig(latitude_deg=ORIGIN[0], longitude_deg=ORIGIN[1] - 0.5, altitude_m=ORIGIN[2])
    cfg = TrackerConfig(frame=FrameConfig(origin=far))

    def position_error_m(pipeline: TrackerPipeline) -> float:
        out = run(pipeline, 30, rng=None)
        last = [m for m in out if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"][-1]
        truth = geodesy.enu_to_geodetic(target_enu(30.0), *ORIGIN)
        err = geodesy.geodetic_to_enu(last.lat * 1e-7, last.lon * 1e-7, last.alt_m, *truth)
        return float(np.linalg.norm(err))

    exact = position_error_m(TrackerPipeline(cfg))
    assert exact < 0.5  # noise-free measurements: centimetres to decimetres
    monkeypatch.setattr(LocalFrame, "rotation_to_local", lambda self, lat, lon: np.eye(3))
    flat = position_error_m(TrackerPipeline(cfg))
    assert flat > 20.0  # ~0.3 deg of the ~5 km range, plus the vertical tilt


def test_rejections_are_counted_with_reasons() -> None:
    pipeline = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    assert feed(pipeline, measurement_frame(uav, 0.0, None)) == []  # no ownship yet
    for k in range(6):
        feed(pipeline, ownship_frame(uav, k / 5))
    feed(pipeline, measurement_frame(uav, 0.0, None))
    bad = [
        measurement_frame(uav, 0.5, None, range_m=float("nan")),
        measurement_frame(uav, 0.5, None, range_m=-5.0),
        measurement_frame(uav, 0.5, None, elevation_rad=2.0),
        measurement_frame(uav, 0.5, None, bearing_sigma_rad=0.0),
        measurement_frame(uav, 0.0, None),  # not newer than the last fused one
        measurement_frame(uav, 9.0, None),  # far in the future of the ownship clock
        measurement_frame(uav, 1.7, None),  # 0.7 s past the last fix: no extrapolating that far
        ownship_frame(uav, 0.4),  # a second fix at a time it already has
        Codec(1, 1).encode(
            dialect.MAVLink_global_position_int_message(1300, 910_000_000, 0, 0, 0, 0, 0, 0, 0)
        ),  # latitude 91 deg
    ]
    for raw in bad:
        assert feed(pipeline, raw) == []
    c = pipeline.sources[(1, 1)]
    assert dict(c.rejected) == {
        "no_ownship_fix": 1,
        "not_finite": 1,
        "range_not_positive": 1,
        "elevation_out_of_range": 1,
        "sigma_not_positive": 1,
        "duplicate": 1,
        "ownship_extrapolation_limit": 1,
        "time_in_future": 1,
        "ownship_duplicate_time": 1,
        "ownship_position_invalid": 1,
    }
    assert c.reconciles()


def test_a_late_ownship_fix_is_fused_in_its_place() -> None:
    """UDP reorders: the fix of 0.8 s after that of 1.0 s still serves a measurement at 0.9 s,
    which without it would fall in a gap (0.6 to 1.0 s) longer than ``max_gap_s``."""
    from mavtrack.config import OwnshipConfig

    pipeline = TrackerPipeline(TrackerConfig(ownship=OwnshipConfig(max_gap_s=0.3)))
    uav = Codec(1, 1)
    for t in (0.0, 0.2, 0.4, 0.6, 1.0, 0.8):
        feed(pipeline, ownship_frame(uav, t))
    c = pipeline.sources[(1, 1)]
    assert c.fused == 6 and c.rejected.total() == 0
    history = pipeline.vehicles[1].ownship
    assert len(history) == 6 and history.last_time_s == 1.0  # the late one among them
    assert feed(pipeline, measurement_frame(uav, 0.9, None)) != []
    assert c.reconciles()


def test_other_messages_are_ignored_and_counted() -> None:
    from mavtrack.mavlink import dialect

    pipeline = TrackerPipeline(TrackerConfig())
    hb = dialect.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
    for f in frames(Codec(1, 1).encode(hb)):
        assert len(pipeline.handle(f).messages) == 0
    assert pipeline.sources[(1, 1)].ignored == {"HEARTBEAT": 1}


def test_targets_are_tracked_separately() -> None:
    pipeline = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    for k in range(11):
        feed(pipeline, ownship_frame(uav, k / 5))
    feed(pipeline, measurement_frame(uav, 1.0, None, target_id=7))
    feed(pipeline, measurement_frame(uav, 1.0, None, target_id=9))
    assert sorted(pipeline.vehicles[1].tracks) == [7, 9]
    assert pipeline.sources[(1, 1)].rejected.total() == 0


def test_the_service_runs_the_imm_too() -> None:
    from mavtrack.config import FilterConfig

    pipeline = TrackerPipeline(TrackerConfig(filter=FilterConfig(method="imm")))
    est = [
        m
        for m in run(pipeline, 60, np.random.default_rng(4))
        if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"
    ]
    assert len(est) == 61
    assert all(math.isnan(v) for v in est[0].mode_probability)  # initiating: no modes yet
    # the chain's stationary mix, proportional to the sojourns 120, 30, 30 s
    np.testing.assert_allclose(est[1].mode_probability[:3], [4 / 6, 1 / 6, 1 / 6], rtol=1e-6)
    probs = np.array(est[-1].mode_probability)
    assert np.isnan(probs[3]) and math.isclose(probs[:3].sum(), 1.0, rel_tol=1e-5)
    assert probs[0] > 0.5  # a straight target: the constant-velocity mode leads
    paper = [m for m in run(TrackerPipeline(TrackerConfig()), 60, np.random.default_rng(4))
             if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"]  # fmt: skip
    assert all(math.isnan(v) for v in paper[-1].mode_probability)
    assert est[-1].lat != paper[-1].lat  # a different estimator, really used


def test_a_four_mode_imm_fills_every_probability_on_the_wire() -> None:
    from mavtrack.config import FilterConfig, ImmConfig

    modes = ("cv", "right", "left", "maneuver")
    cfg = TrackerConfig(filter=FilterConfig(method="imm", imm=ImmConfig(modes=modes)))
    est = [
        m
        for m in run(TrackerPipeline(cfg), 30, np.random.default_rng(4))
        if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"
    ]
    probs = np.array(est[-1].mode_probability)
    assert np.isfinite(probs).all() and math.isclose(probs.sum(), 1.0, rel_tol=1e-5)
    assert probs[0] == probs.max()


def test_track_status_on_the_wire_is_the_trackers() -> None:
    """tracker.py cannot import the wire (filter <- tracker <- service), so it has its own enum."""
    from mavtrack.mavlink import TrackStatus as WireStatus

    assert {s.name: s.value for s in TrackStatus} == {s.name: s.value for s in WireStatus}
