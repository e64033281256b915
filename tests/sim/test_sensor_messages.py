"""`mavtrack sim --sensor-messages camera_tracking_geo`: the readings as a geolocating camera's
CAMERA_TRACKING_GEO_STATUS, the same noisy readings placed about the observer."""

from __future__ import annotations

import numpy as np
import pytest

from mavtrack.config import load_scenario
from mavtrack.geodesy import geodetic_to_enu
from mavtrack.mavlink import Codec
from sim.uav_plan import plan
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
        plan(CFG, 3, sensor_messages="landing_target")
