"""The target sensor's readings as a pointing sensor's standard MAVLink messages.

``mavtrack sim --sensor-messages FORM`` for the forms below sends each noisy reading
``z = (range, bearing, elevation)`` (the observer's local ENU, bearing clockwise from north,
elevation above the horizontal) as the vehicle's attitude and what a camera, a gimbal or a
rangefinder on it reports, in the conventions of the tracker's pointing inputs (frames NED and
body FRD; quaternions (w, x, y, z), Hamilton, rotating the named frame into NED; Euler ZYX).
The line of sight of a reading is ``u = (cos e cos b, cos e sin b, -sin e)`` (NED). At each
reading time, after that time's GLOBAL_POSITION_INT and GPS_RAW_INT:

- ``landing_target``: ATTITUDE, then LANDING_TARGET with ``position_valid = 1``: the relative
  position ``r u`` in MAV_FRAME_BODY_FRD, ``distance = r``.
- ``gimbal_landing_target``: ATTITUDE, GIMBAL_DEVICE_ATTITUDE_STATUS, then LANDING_TARGET with
  ``position_valid = 0``: a camera on a tracking gimbal that follows its target a step behind
  (the gimbal points along the previous reading's line of sight; at the first reading, along
  its own), the target's angles off the boresight ``angle_x = atan(g_y / g_x)``, ``angle_y =
  atan(g_z / g_x)`` with ``g`` the line of sight in the gimbal frame, ``distance = r``.
- ``gimbal_distance_sensor``: ATTITUDE, GIMBAL_DEVICE_ATTITUDE_STATUS pointed along the
  reading's line of sight, then DISTANCE_SENSOR (a laser rangefinder on the gimbal, id 0) with
  the range in cm. It carries 0.2 m to 650 m here; a reading outside is refused (ValueError).

ATTITUDE is the observer's: level (roll = pitch = 0), yaw its course over ground from its true
velocity (the sim flies no wind, no sideslip), rates 0. The gimbal reports in the vehicle frame
(GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME: yaw relative to the vehicle's heading, pitch and roll
to the horizon) with ``delta_yaw`` NaN, so the receiver takes the vehicle's yaw from ATTITUDE.
Times: ATTITUDE, the gimbal and DISTANCE_SENSOR ``time_boot_ms = round(t * 1e3)``,
LANDING_TARGET ``time_usec = round(t * 1e6)``, the sim's one boot clock.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from mavtrack.attitude import Quat, Vec3, conjugate, from_euler, multiply, rotate
from mavtrack.mavlink import Message, dialect

from .truth import Array

POINTING_MESSAGES: Final = ("landing_target", "gimbal_landing_target", "gimbal_distance_sensor")

_RANGEFINDER_MIN_CM: Final = 20
_RANGEFINDER_MAX_CM: Final = 65000
_UINT8_UNKNOWN: Final = 255  # DISTANCE_SENSOR covariance: unknown


def pointing_events(
    form: str, times_s: Array, z: Array, yaw_rad: Array
) -> list[tuple[float, Message]]:
    """The messages of ``form`` (one of :data:`POINTING_MESSAGES`) at each reading time, from
    the noisy readings ``z`` (T, 3) and the observer's yaw (T,) (rad, from north, clockwise)."""
    if form not in POINTING_MESSAGES:
        raise ValueError(f"form must be one of {list(POINTING_MESSAGES)}, got {form!r}")
    r, b, e = z[:, 0], z[:, 1], z[:, 2]
    if form == "gimbal_distance_sensor":
        cm = np.round(r * 100.0)
        bad = np.flatnonzero((cm < _RANGEFINDER_MIN_CM) | (cm > _RANGEFINDER_MAX_CM))
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"the reading at {float(times_s[k])} s has range {float(r[k]):.2f} m: "
                f"DISTANCE_SENSOR carries {_RANGEFINDER_MIN_CM / 100} m to "
                f"{_RANGEFINDER_MAX_CM / 100:.0f} m here; use camera_tracking_geo or "
                "gimbal_landing_target for longer ranges"
            )
    if np.any(r <= 0.0):
        raise ValueError("a pointing sensor's reading needs a range > 0")
    events: list[tuple[float, Message]] = []
    for k, t in enumerate(times_s.tolist()):
        events.append((t, _attitude(t, float(yaw_rad[k]))))
        u = _line_of_sight_ned(float(b[k]), float(e[k]))
        if form == "landing_target":
            events.append((t, _landing_target_body(t, float(r[k]), u, float(yaw_rad[k]))))
            continue
        j = k if form == "gimbal_distance_sensor" else max(k - 1, 0)  # where the gimbal points
        q_vehicle = from_euler(0.0, float(e[j]), _wrap(float(b[j]) - float(yaw_rad[k])))
        events.append((t, _gimbal_status(t, q_vehicle)))
        if form == "gimbal_distance_sensor":
            events.append((t, _distance_sensor(t, float(r[k]))))
            continue
        q_earth = multiply(from_euler(0.0, 0.0, float(yaw_rad[k])), q_vehicle)
        g = np.array(rotate(conjugate(q_earth), _vec(u)))  # the line of sight, gimbal frame
        if g[0] <= 0.0:
            raise ValueError(f"the reading at {t} s is behind the gimbal's camera")
        events.append((t, _landing_target_angles(t, float(r[k]), g)))
    return events


# -- the messages -------------------------------------------------------------------------


def _attitude(t: float, yaw: float) -> Message:
    return dialect.MAVLink_attitude_message(
        time_boot_ms=round(t * 1e3),
        roll=0.0,
        pitch=0.0,
        yaw=yaw,
        rollspeed=0.0,
        pitchspeed=0.0,
        yawspeed=0.0,
    )


def _gimbal_status(t: float, q_vehicle: Quat) -> Message:
    nan = float("nan")
    return dialect.MAVLink_gimbal_device_attitude_status_message(
        target_system=0,
        target_component=0,
        time_boot_ms=round(t * 1e3),
        flags=dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME,
        q=[float(c) for c in q_vehicle],
        angular_velocity_x=nan,
        angular_velocity_y=nan,
        angular_velocity_z=nan,
        failure_flags=0,
        delta_yaw=nan,  # the receiver takes the vehicle's yaw from ATTITUDE
        delta_yaw_velocity=nan,
        gimbal_device_id=0,
    )


def _landing_target_body(t: float, r: float, u: Array, yaw: float) -> Message:
    p = r * np.array(rotate(conjugate(from_euler(0.0, 0.0, yaw)), _vec(u)))  # NED -> body FRD
    return dialect.MAVLink_landing_target_message(
        time_usec=round(t * 1e6),
        target_num=0,
        frame=dialect.MAV_FRAME_BODY_FRD,
        angle_x=0.0,
        angle_y=0.0,
        distance=r,
        size_x=0.0,
        size_y=0.0,
        x=float(p[0]),
        y=float(p[1]),
        z=float(p[2]),
        q=[1.0, 0.0, 0.0, 0.0],
        type=dialect.LANDING_TARGET_TYPE_VISION_OTHER,
        position_valid=1,
    )


def _landing_target_angles(t: float, r: float, g: Array) -> Message:
    return dialect.MAVLink_landing_target_message(
        time_usec=round(t * 1e6),
        target_num=0,
        frame=dialect.MAV_FRAME_BODY_FRD,
        angle_x=math.atan(float(g[1] / g[0])),
        angle_y=math.atan(float(g[2] / g[0])),
        distance=r,
        size_x=0.0,
        size_y=0.0,
        q=[1.0, 0.0, 0.0, 0.0],
        type=dialect.LANDING_TARGET_TYPE_VISION_OTHER,
        position_valid=0,
    )


def _distance_sensor(t: float, r: float) -> Message:
    return dialect.MAVLink_distance_sensor_message(
        time_boot_ms=round(t * 1e3),
        min_distance=_RANGEFINDER_MIN_CM,
        max_distance=_RANGEFINDER_MAX_CM,
        current_distance=round(r * 100.0),
        type=dialect.MAV_DISTANCE_SENSOR_LASER,
        id=0,
        orientation=dialect.MAV_SENSOR_ROTATION_CUSTOM,
        covariance=_UINT8_UNKNOWN,
        horizontal_fov=0.0,
        vertical_fov=0.0,
        quaternion=[0.0, 0.0, 0.0, 0.0],  # "0 if invalid": the gimbal gives the direction
        signal_quality=0,  # unknown
    )


# -- rotations (mavtrack.attitude holds the quaternions) ----------------------------------


def _line_of_sight_ned(bearing: float, elevation: float) -> Array:
    ce = math.cos(elevation)
    return np.array([ce * math.cos(bearing), ce * math.sin(bearing), -math.sin(elevation)])


def _wrap(angle: float) -> float:
    """``angle`` in (-pi, pi]."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


def _vec(u: Array) -> Vec3:
    return (float(u[0]), float(u[1]), float(u[2]))
