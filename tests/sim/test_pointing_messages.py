"""`mavtrack sim --sensor-messages landing_target | gimbal_landing_target |
gimbal_distance_sensor`: the noisy readings as a pointing sensor's standard messages. Each plan
goes through real MAVLink 2 bytes and a receiver rebuilds range, bearing and elevation from the
decoded messages with its own rotations (explicit matrices, scipy for the quaternions): they
are the plan's readings to within the fields' resolution (float32, 1 cm)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtrack.config import load_scenario
from mavtrack.mavlink import Codec, dialect
from mavtrack.sim.uav_plan import UavPlan, plan
from tests.conftest import CONFIG_DIR

CFG = load_scenario(
    CONFIG_DIR / "scenario1.toml", ["run.duration_s=30", "target.maneuver.start_s=20"]
)
NEAR = load_scenario(  # within the rangefinder's 650 m
    CONFIG_DIR / "scenario1.toml",
    [
        "run.duration_s=60",
        "target.maneuver.start_s=50",
        "target.initial_range_m=300",
        "target.speed_mps=2",
        "observer.speed_mps=1",
    ],
)
ANGLE_TOL = 1e-6  # rad: float32 angles and quaternions, a few ulps of pi
HEAD = ["GLOBAL_POSITION_INT", "GPS_RAW_INT", "ATTITUDE"]


def wire(p: UavPlan) -> list[tuple[float, Any]]:
    """The plan's events as a receiver decodes them from MAVLink 2 bytes."""
    sender, receiver = Codec(1, 1), Codec(0, 0)
    out = []
    for t, m in p.events:
        (frame,) = receiver.decode(sender.encode(m)).frames
        assert frame.name == m.get_type()
        out.append((t, frame.message))
    return out


def at_readings(p: UavPlan) -> list[dict[str, Any]]:
    """Per reading time: the types sent at it, in order, and the messages by type."""
    events = wire(p)
    groups = []
    for t in p.truth.times_s.tolist():
        msgs = [m for s, m in events if s == t]
        groups.append({"types": [m.get_type() for m in msgs]} | {m.get_type(): m for m in msgs})
    return groups


def rz(yaw: float) -> np.ndarray:  # type: ignore[type-arg]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def gimbal_to_ned(att: Any, gimbal: Any) -> np.ndarray:  # type: ignore[type-arg]
    """The gimbal frame's axes in NED (columns): vehicle-frame q turned by ATTITUDE's yaw."""
    assert gimbal.flags == dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
    assert math.isnan(gimbal.delta_yaw) and gimbal.failure_flags == 0
    assert gimbal.time_boot_ms == att.time_boot_ms
    w, x, y, z = gimbal.q
    return rz(att.yaw) @ Rotation.from_quat([x, y, z, w]).as_matrix()


def rbe(p_ned: np.ndarray) -> tuple[float, float, float]:  # type: ignore[type-arg]
    n, e, d = p_ned
    return float(np.linalg.norm(p_ned)), math.atan2(e, n), math.atan2(-d, math.hypot(n, e))


def assert_direction(u_ned: np.ndarray, z: np.ndarray) -> None:  # type: ignore[type-arg]
    """The direction ``u_ned`` has the reading's bearing and elevation."""
    _, b, e = rbe(u_ned)
    assert abs((b - z[1] + math.pi) % (2 * math.pi) - math.pi) < ANGLE_TOL
    assert e == pytest.approx(z[2], abs=ANGLE_TOL)


def check_attitude(t: float, g: dict[str, Any]) -> None:
    att, fix = g["ATTITUDE"], g["GLOBAL_POSITION_INT"]
    assert att.time_boot_ms == round(t * 1e3) == fix.time_boot_ms
    assert att.roll == att.pitch == att.rollspeed == att.pitchspeed == att.yawspeed == 0
    # level, heading along the course over ground the fix reports (cm/s: ~1e-3 rad at 1 m/s)
    course = math.atan2(fix.vy, fix.vx)
    assert abs((att.yaw - course + math.pi) % (2 * math.pi) - math.pi) < 1e-2


def test_landing_target_is_the_body_frame_position() -> None:
    p = plan(CFG, 3, sensor_messages="landing_target")
    groups = at_readings(p)
    assert len(groups) == len(p.readings) == 31
    for k, (t, g) in enumerate(zip(p.truth.times_s.tolist(), groups, strict=True)):
        assert g["types"] == [*HEAD, "LANDING_TARGET"]
        check_attitude(t, g)
        lt = g["LANDING_TARGET"]
        assert lt.position_valid == 1 and lt.frame == dialect.MAV_FRAME_BODY_FRD
        assert lt.time_usec == round(t * 1e6) and lt.target_num == 0
        assert lt.type == dialect.LANDING_TARGET_TYPE_VISION_OTHER
        assert list(lt.q) == [1, 0, 0, 0]
        assert lt.angle_x == lt.angle_y == lt.size_x == lt.size_y == 0
        p_ned = rz(g["ATTITUDE"].yaw) @ np.array([lt.x, lt.y, lt.z])
        assert np.linalg.norm(p_ned) == pytest.approx(p.readings[k, 0], rel=1e-6)
        assert_direction(p_ned, p.readings[k])
        assert lt.distance == pytest.approx(p.readings[k, 0], rel=1e-7)


def test_gimbal_landing_target_is_the_angles_off_a_gimbal_a_step_behind() -> None:
    p = plan(CFG, 3, sensor_messages="gimbal_landing_target")
    groups = at_readings(p)
    off = []
    for k, (t, g) in enumerate(zip(p.truth.times_s.tolist(), groups, strict=True)):
        assert g["types"] == [*HEAD, "GIMBAL_DEVICE_ATTITUDE_STATUS", "LANDING_TARGET"]
        check_attitude(t, g)
        gimbal, lt = g["GIMBAL_DEVICE_ATTITUDE_STATUS"], g["LANDING_TARGET"]
        assert gimbal.time_boot_ms == round(t * 1e3) and gimbal.gimbal_device_id == 0
        rates = [gimbal.angular_velocity_x, gimbal.angular_velocity_y, gimbal.angular_velocity_z]
        assert np.isnan(rates).all()
        assert lt.position_valid == 0 and lt.frame == dialect.MAV_FRAME_BODY_FRD
        assert lt.time_usec == round(t * 1e6)
        c = gimbal_to_ned(g["ATTITUDE"], gimbal)
        # the boresight is the previous reading's line of sight (the first: its own), level
        assert_direction(c[:, 0], p.readings[max(k - 1, 0)])
        assert abs(math.asin(c[2, 1])) < ANGLE_TOL  # roll 0: the y axis stays horizontal
        los = np.array([1.0, math.tan(lt.angle_x), math.tan(lt.angle_y)])
        assert_direction(c @ los, p.readings[k])
        assert lt.distance == pytest.approx(p.readings[k, 0], rel=1e-7)
        off.append(math.hypot(lt.angle_x, lt.angle_y))
    assert off[0] == pytest.approx(0.0, abs=ANGLE_TOL) and min(off[1:]) > 1e-4


def test_gimbal_distance_sensor_is_a_rangefinder_on_the_boresight() -> None:
    p = plan(NEAR, 5, sensor_messages="gimbal_distance_sensor")
    groups = at_readings(p)
    assert len(groups) == 61
    for k, (t, g) in enumerate(zip(p.truth.times_s.tolist(), groups, strict=True)):
        assert g["types"] == [*HEAD, "GIMBAL_DEVICE_ATTITUDE_STATUS", "DISTANCE_SENSOR"]
        check_attitude(t, g)
        ds = g["DISTANCE_SENSOR"]
        assert ds.time_boot_ms == round(t * 1e3) and ds.id == 0
        assert ds.type == dialect.MAV_DISTANCE_SENSOR_LASER
        assert ds.orientation == dialect.MAV_SENSOR_ROTATION_CUSTOM
        assert list(ds.quaternion) == [0, 0, 0, 0]
        assert (ds.min_distance, ds.max_distance, ds.covariance) == (20, 65000, 255)
        assert ds.signal_quality == 0 and ds.horizontal_fov == ds.vertical_fov == 0
        c = gimbal_to_ned(g["ATTITUDE"], g["GIMBAL_DEVICE_ATTITUDE_STATUS"])
        assert ds.current_distance / 100.0 == pytest.approx(p.readings[k, 0], abs=0.005 + 1e-9)
        assert_direction(c[:, 0], p.readings[k])


def test_a_range_distance_sensor_cannot_carry_is_refused() -> None:
    assert plan(CFG, 3).readings[:, 0].max() > 650.0
    with pytest.raises(ValueError, match=r"DISTANCE_SENSOR carries .* 650 m"):
        plan(CFG, 3, sensor_messages="gimbal_distance_sensor")


def test_the_readings_are_the_same_in_every_form() -> None:
    base = plan(CFG, 3).readings
    measured = [
        m.range_m for _, m in plan(CFG, 3).events if m.get_type() == "MAVTRACK_TARGET_MEASUREMENT"
    ]
    assert np.allclose(base[:, 0], measured, rtol=1e-7)
    for form in ("landing_target", "gimbal_landing_target"):
        assert np.array_equal(plan(CFG, 3, sensor_messages=form).readings, base)
