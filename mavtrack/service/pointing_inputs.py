"""The vehicle's own pointing sensors (common.xml), each message checked into a plain value.

A range along a known line of sight is a target's relative position: these messages give the
two parts, at times of their own, and :mod:`.pointing` combines them.

- **ATTITUDE** (the autopilot's, roll/pitch/yaw of the body in NED): what turns a body-fixed
  camera's line of sight into the earth's, and a gimbal's "vehicle frame" yaw into north's.
- **GIMBAL_DEVICE_ATTITUDE_STATUS**: the gimbal's attitude, its boresight being its x axis.
  In the earth frame (``YAW_IN_EARTH_FRAME``, or for backwards compatibility neither YAW_IN_*
  flag and ``YAW_LOCK``) it is used as sent; in the vehicle frame (``YAW_IN_VEHICLE_FRAME``, or
  neither flag and no ``YAW_LOCK``) yaw is the vehicle's heading's, added from ``delta_yaw``
  (common.xml: ``q_earth = q_delta_yaw * q_vehicle``) or, when that is NaN, from ATTITUDE's yaw
  at the same time. Both flags set, a failure flag, or a quaternion that is not a rotation:
  refused; of the failure flags, those that make the attitude wrong (encoder, power, motor,
  software, comms, calibration running), not those at a limit or without a manager.
- **DISTANCE_SENSOR**: a range along the gimbal's boresight, from the rangefinder named
  ``inputs.gimbal_rangefinder_id`` only (any other is a fixed rangefinder measuring the
  ground: ignored). ``current_distance`` (cm, a uint16: 655 m at most) outside the sensor's
  own ``min_distance`` .. ``max_distance`` is its "no reading" (refused); ``covariance``
  (cm^2) gives the sigma unless it is UINT8_MAX ("unknown") or 0 (no sensor's variance, and
  what ArduPilot sends when it has none), then ``inputs.rangefinder_sigma_m``.
- **LANDING_TARGET**: angles and distance of a camera's target. ``position_valid`` 0: the
  angles from the image centre with ``distance``, the camera fixed to the body looking down
  (``inputs.landing_target_camera = "body"``, ArduPilot's precision-landing convention: line of
  sight ``(-tan angle_y, tan angle_x, 1)`` in body FRD) or on the gimbal (``"gimbal"``:
  ``(1, tan angle_x, tan angle_y)`` about its boresight). ``position_valid`` 1: ``x, y, z``
  relative to the vehicle in ``MAV_FRAME_BODY_FRD`` (turned by ATTITUDE) or
  ``MAV_FRAME_LOCAL_OFFSET_NED`` (NED as it is); the other frames need the vehicle's own
  local origin and are refused. One track per (camera component, ``target_num``).

Not supported, and why: LANDING_TARGET without a distance (a bearing alone does not fix a
position, and the paper's filter needs a range); DISTANCE_SENSOR on the body (a fixed
rangefinder's target is the ground); a gimbal's angles with no range at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal

from mavtrack.attitude import Quat, Vec3, from_euler, unit
from mavtrack.config import InputsConfig
from mavtrack.mavlink import Message, dialect

from .track_table import InputKey

__all__ = [
    "ATTITUDE",
    "DISTANCE_SENSOR",
    "GIMBAL",
    "LANDING_TARGET",
    "POINTING_INPUTS",
    "GimbalSample",
    "LandingTarget",
    "Range",
    "attitude_quat",
    "gimbal_sample",
    "landing_target",
    "rangefinder_range",
]

ATTITUDE: Final = "ATTITUDE"
GIMBAL: Final = "GIMBAL_DEVICE_ATTITUDE_STATUS"
DISTANCE_SENSOR: Final = "DISTANCE_SENSOR"
LANDING_TARGET: Final = "LANDING_TARGET"
POINTING_INPUTS: Final = (ATTITUDE, GIMBAL, DISTANCE_SENSOR, LANDING_TARGET)

_EARTH: Final = dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME
_VEHICLE: Final = dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
_YAW_LOCK: Final = dialect.GIMBAL_DEVICE_FLAGS_YAW_LOCK
_COVARIANCE_UNKNOWN: Final = 255  # DISTANCE_SENSOR.covariance's UINT8_MAX
# the failures that make the reported attitude wrong; at a limit, or without a manager, the
# gimbal still says where it points
_ATTITUDE_FAILURES: Final = (
    dialect.GIMBAL_DEVICE_ERROR_FLAGS_ENCODER_ERROR
    | dialect.GIMBAL_DEVICE_ERROR_FLAGS_POWER_ERROR
    | dialect.GIMBAL_DEVICE_ERROR_FLAGS_MOTOR_ERROR
    | dialect.GIMBAL_DEVICE_ERROR_FLAGS_SOFTWARE_ERROR
    | dialect.GIMBAL_DEVICE_ERROR_FLAGS_COMMS_ERROR
    | dialect.GIMBAL_DEVICE_ERROR_FLAGS_CALIBRATION_RUNNING
)
# a line of sight this close to the image plane (89.9 deg off the camera's axis) says nothing
_MAX_TAN: Final = math.tan(math.radians(89.9))


@dataclass(frozen=True)
class GimbalSample:
    """A gimbal's attitude as sent: in the earth frame, or in the vehicle frame with the
    vehicle's yaw (``delta_yaw_rad``; None: take ATTITUDE's)."""

    key: tuple[int, int]  # (component, gimbal_device_id)
    q: Quat
    vehicle_frame: bool
    delta_yaw_rad: float | None


@dataclass(frozen=True)
class Range:
    value_m: float
    sigma_m: float


@dataclass(frozen=True)
class LandingTarget:
    """A line of sight (unit) in ``frame`` and the range along it."""

    key: InputKey
    frame: Literal["body", "gimbal", "ned"]
    line_of_sight: Vec3
    range: Range
    angle_sigma_rad: float


def attitude_quat(m: Message) -> Quat | str:
    """ATTITUDE's roll, pitch, yaw as a quaternion, or why they are not an attitude."""
    roll, pitch, yaw = float(m.roll), float(m.pitch), float(m.yaw)
    if not all(math.isfinite(a) for a in (roll, pitch, yaw)):
        return "not_finite"
    if abs(roll) > math.pi or abs(pitch) > math.pi / 2 or abs(yaw) > 2.0 * math.pi:
        return "attitude_out_of_range"
    return from_euler(roll, pitch, yaw)


def gimbal_sample(m: Message, component_id: int) -> GimbalSample | str:
    """GIMBAL_DEVICE_ATTITUDE_STATUS as a sample, or why it is not one."""
    if int(m.failure_flags) & _ATTITUDE_FAILURES:
        return "gimbal_failure"
    flags = int(m.flags)
    if flags & _EARTH and flags & _VEHICLE:
        return "gimbal_frame_ambiguous"
    vehicle = bool(flags & _VEHICLE) if flags & (_EARTH | _VEHICLE) else not flags & _YAW_LOCK
    q = unit(tuple(float(c) for c in m.q))  # type: ignore[arg-type]
    if q is None:
        return "quaternion_invalid"
    delta: float | None = None
    if vehicle and flags & (_EARTH | _VEHICLE):  # delta_yaw counts only with a YAW_IN_* flag
        d = float(m.delta_yaw)
        if math.isinf(d) or abs(d) > 2.0 * math.pi:
            return "attitude_out_of_range"
        delta = None if math.isnan(d) else d
    return GimbalSample((component_id, int(m.gimbal_device_id)), q, vehicle, delta)


def rangefinder_range(m: Message, inputs: InputsConfig) -> Range | str | None:
    """DISTANCE_SENSOR as a range along the gimbal's boresight; None: not the gimbal's."""
    if inputs.gimbal_rangefinder_id is None or int(m.id) != inputs.gimbal_rangefinder_id:
        return None
    cm = int(m.current_distance)
    if not int(m.min_distance) <= cm <= int(m.max_distance) or cm == 0:
        return "range_out_of_sensor_limits"
    cov = int(m.covariance)
    # 0 is no sensor's variance, and what ArduPilot sends when it knows none: unknown too
    known = cov not in (0, _COVARIANCE_UNKNOWN)
    sigma_m = math.sqrt(cov) * 0.01 if known else inputs.rangefinder_sigma_m
    return Range(cm * 0.01, max(sigma_m, inputs.min_accuracy_m))


def landing_target(m: Message, component_id: int, inputs: InputsConfig) -> LandingTarget | str:
    """LANDING_TARGET as a line of sight with a range, or why it is not one."""
    key = InputKey("landing_target", (component_id << 8) | int(m.target_num))
    angle_sigma = inputs.landing_target_angle_sigma_rad
    distance = float(m.distance)
    if int(m.position_valid):
        x, y, z = float(m.x), float(m.y), float(m.z)
        if not all(math.isfinite(c) for c in (x, y, z)):
            return "not_finite"
        frame = int(m.frame)
        kind: Literal["body", "ned"]
        if frame == dialect.MAV_FRAME_BODY_FRD:
            kind = "body"
        elif frame == dialect.MAV_FRAME_LOCAL_OFFSET_NED:
            kind = "ned"
        else:
            return "landing_target_frame_unsupported"
        r = math.sqrt(x * x + y * y + z * z)
        if not r > 0.0:
            return "range_not_positive"
        if r < inputs.min_accuracy_m:
            return "range_below_limit"
        sigma = inputs.landing_target_distance_sigma_m
        return LandingTarget(key, kind, (x / r, y / r, z / r), Range(r, sigma), angle_sigma)
    ax, ay = float(m.angle_x), float(m.angle_y)
    if not all(math.isfinite(c) for c in (ax, ay, distance)):
        return "not_finite"
    if not distance > 0.0:
        return "landing_target_no_distance"
    if distance < inputs.min_accuracy_m:  # finer than any range resolution: not a range
        return "range_below_limit"
    tx, ty = math.tan(ax), math.tan(ay)
    if abs(ax) >= math.pi / 2 or abs(ay) >= math.pi / 2 or max(abs(tx), abs(ty)) > _MAX_TAN:
        return "angle_out_of_range"
    if inputs.landing_target_camera == "body":
        los: Vec3 = (-ty, tx, 1.0)
        camera: Literal["body", "gimbal"] = "body"
    else:
        los = (1.0, tx, ty)
        camera = "gimbal"
    n = math.sqrt(los[0] ** 2 + los[1] ** 2 + los[2] ** 2)
    sigma = inputs.landing_target_distance_sigma_m
    unit_los = (los[0] / n, los[1] / n, los[2] / n)
    return LandingTarget(key, camera, unit_los, Range(distance, sigma), angle_sigma)
