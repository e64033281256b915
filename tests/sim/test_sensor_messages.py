"""`mavtrack sim --sensor-messages camera_tracking_geo | adsb`: the readings as a geolocating
camera's CAMERA_TRACKING_GEO_STATUS or as ADSB_VEHICLE reports, the same noisy readings placed
about the observer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtrack.cli import build_parser
from mavtrack.config import load_scenario
from mavtrack.geodesy import enu_rotation, enu_to_geodetic, geodetic_to_enu
from mavtrack.mavlink import Codec, dialect
from mavtrack.sim.sensor_messages import SENSOR_MESSAGES
from mavtrack.sim.uav_plan import plan
from tests.conftest import CONFIG_DIR

CFG = load_scenario(
    CONFIG_DIR / "scenario1.toml", ["run.duration_s=120", "target.maneuver.start_s=100"]
)


def test_each_reading_is_the_same_noisy_point_with_its_accuracy() -> None:
    own = plan(CFG, 3)
    cam = plan(CFG, 3, sensor_messages="camera_tracking_geo")
    readings = [m for _, m in own.events if m.get_type() == "MAVTRACK_TARGET_MEASUREMENT"]
    fixes = [m for _, m in cam.events if m.get_type() == "CAMERA_TRACKING_GEO_STATUS"]
    assert len(fixes) == len(readings) == 121
    assert cam.counts()["GLOBAL_POSITION_INT"] == own.counts()["GLOBAL_POSITION_INT"]
    o = CFG.origin
    truth = cam.truth
    for k in (0, 60, 120):
        m = fixes[k]
        assert m.tracking_status == 1 and np.isnan(m.vel_n)
        enu = geodetic_to_enu(m.lat * 1e-7, m.lon * 1e-7, m.alt, o.latitude_deg, o.longitude_deg,
                              o.altitude_m)  # fmt: skip
        err = np.asarray(enu) - truth.target_enu_m[k]
        # the noisy reading's position: within 4 sigma of the truth, not exactly on it
        assert np.hypot(err[0], err[1]) < 4 * m.h_acc and abs(err[2]) < 4 * m.v_acc
        assert np.linalg.norm(err) > 1e-3
        assert m.dist == pytest.approx(readings[k].range_m)
        # the accuracy is the reading's: range 10 m along, 0.33 deg across at that range
        across_m = readings[k].range_m * np.radians(0.33)
        assert m.h_acc == pytest.approx(max(10.0, across_m), rel=0.05)


def test_the_messages_go_on_the_wire() -> None:
    cam = plan(CFG, 3, sensor_messages="camera_tracking_geo")
    codec = Codec(1, 1)
    m = next(m for _, m in cam.events if m.get_type() == "CAMERA_TRACKING_GEO_STATUS")
    (frame,) = Codec(2, 1).decode(codec.encode(m)).frames
    assert frame.name == "CAMERA_TRACKING_GEO_STATUS" and frame.message.lat == m.lat
    with pytest.raises(ValueError, match="sensor_messages"):
        plan(CFG, 3, sensor_messages="no_such_form")


def test_every_form_is_offered_by_the_cli() -> None:
    assert SENSOR_MESSAGES == (
        "mavtrack",
        "camera_tracking_geo",
        "adsb",
        "landing_target",
        "gimbal_landing_target",
        "gimbal_distance_sensor",
    )
    for form in SENSOR_MESSAGES:
        assert build_parser().parse_args(["sim", "--sensor-messages", form]).sensor_messages == form
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sim", "--sensor-messages", "no_such_form"])


ADSB_CFG = load_scenario(
    CONFIG_DIR / "scenario1.toml", ["run.duration_s=30", "target.maneuver.start_s=20"]
)


def test_adsb_is_the_noisy_point_half_a_second_late_with_the_true_velocity() -> None:
    p = plan(ADSB_CFG, 3, sensor_messages="adsb")
    sender, receiver = Codec(1, 1), Codec(0, 0)
    sent = []
    for t, m in p.events:
        (frame,) = receiver.decode(sender.encode(m)).frames
        if frame.name == "ADSB_VEHICLE":
            sent.append((t, frame.message))
    times = p.truth.times_s
    assert len(sent) == len(times) == len(p.readings) == 31
    # each report goes out 0.5 s after the time of the position it carries
    assert np.allclose([t for t, _ in sent] - times, 0.5, rtol=0, atol=1e-12)
    o = ADSB_CFG.origin
    obs = enu_to_geodetic(p.truth.observer_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    tgt = enu_to_geodetic(p.truth.target_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    flags = (
        dialect.ADSB_FLAGS_VALID_COORDS
        | dialect.ADSB_FLAGS_VALID_ALTITUDE
        | dialect.ADSB_FLAGS_VALID_HEADING
        | dialect.ADSB_FLAGS_VALID_VELOCITY
        | dialect.ADSB_FLAGS_VALID_CALLSIGN
    )
    for k, (_, m) in enumerate(sent):
        assert m.ICAO_address == 0x3C4D5E and not 0xA7C000 <= m.ICAO_address <= 0xA7C000 + 65535
        assert m.altitude_type == dialect.ADSB_ALTITUDE_TYPE_GEOMETRIC and m.flags == flags
        assert m.callsign == "MAVTRK1" and m.tslc == 0 and m.squawk == 0
        assert m.emitter_type == dialect.ADSB_EMITTER_TYPE_NO_INFO
        # the point in the observer's local ENU: the reading, to the fields' resolution
        # (half of 1e-7 deg, ~0.6 cm, and of 1 mm: under 1 cm of position)
        e, n, u = geodetic_to_enu(m.lat * 1e-7, m.lon * 1e-7, m.altitude * 1e-3,
                                  obs.lat_deg[k], obs.lon_deg[k], obs.alt_m[k])  # fmt: skip
        r, z = math.sqrt(e * e + n * n + u * u), p.readings[k]
        assert r == pytest.approx(z[0], abs=0.01)
        bearing_err = (math.atan2(e, n) - z[1] + math.pi) % (2 * math.pi) - math.pi
        assert abs(bearing_err) < 0.01 / r
        assert math.atan2(u, math.hypot(e, n)) == pytest.approx(z[2], abs=0.01 / r)
        # the true velocity in the target's own ENU: cm/s and cdeg
        v_ecef = enu_rotation(o.latitude_deg, o.longitude_deg).T @ p.truth.target_vel_enu_mps[k]
        ve, vn, vu = enu_rotation(tgt.lat_deg[k], tgt.lon_deg[k]) @ v_ecef
        assert m.hor_velocity == pytest.approx(100 * math.hypot(ve, vn), abs=0.5)
        assert m.ver_velocity == pytest.approx(100 * vu, abs=0.5)
        heading_err = (m.heading / 100 - math.degrees(math.atan2(ve, vn)) + 180) % 360 - 180
        assert abs(heading_err) <= 0.005 + 1e-9
    assert len({m.heading for _, m in sent}) > 5  # the target turns at 20 s
