"""Attitudes as unit quaternions: pure math, in plain floats.

A quaternion is ``(w, x, y, z)`` (Hamilton, MAVLink's order), rotating a vector from a body's
frame into the earth's NED: ``v_ned = q * v_body * q^-1``. Euler angles are MAVLink's
ATTITUDE ones, ZYX: yaw (from north, clockwise seen from above), then pitch (nose up), then
roll (right wing down). The frames: NED (north, east, down), a body's FRD (forward, right,
down), a gimbal's (x the boresight, y right, z down).
"""

from __future__ import annotations

import math
from typing import Final

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

IDENTITY: Final[Quat] = (1.0, 0.0, 0.0, 0.0)
# how far from 1 a sent quaternion's norm may be: float32 rounding and a sender's own
# renormalization leave 1e-6; a wider miss is not an attitude (all zeros, "invalid", among them)
NORM_TOLERANCE: Final = 1e-3


def from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """The attitude of ZYX Euler angles (yaw, then pitch, then roll)."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def yaw_rad(q: Quat) -> float:
    """The ZYX yaw of an attitude, in (-pi, pi]."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def multiply(a: Quat, b: Quat) -> Quat:
    """``a * b``: first ``b``, then ``a`` (a frame's attitude in a frame that has ``a``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def conjugate(q: Quat) -> Quat:
    """The inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def rotate(q: Quat, v: Vec3) -> Vec3:
    """``v`` given in the rotated frame, expressed in the outer one (``q v q^-1``)."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 (q_vec x v); v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def unit(q: Quat) -> Quat | None:
    """``q`` normalized, or None when it is not an attitude: not finite, or a norm further
    than :data:`NORM_TOLERANCE` from 1 (a sender's "invalid" zeros among them)."""
    if not all(math.isfinite(c) for c in q):
        return None
    n = math.sqrt(sum(c * c for c in q))
    if abs(n - 1.0) > NORM_TOLERANCE:
        return None
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def slerp(a: Quat, b: Quat, fraction: float) -> Quat:
    """The attitude ``fraction`` of the way from ``a`` to ``b`` along the shorter arc."""
    dot = sum(p * q for p, q in zip(a, b, strict=True))
    if dot < 0.0:  # q and -q are one attitude: take the near one
        b = (-b[0], -b[1], -b[2], -b[3])
        dot = -dot
    if dot > 0.9995:  # nearly equal: the straight line, renormalized, is as good
        mixed = tuple(p + fraction * (q - p) for p, q in zip(a, b, strict=True))
        n = math.sqrt(sum(c * c for c in mixed))
        return (mixed[0] / n, mixed[1] / n, mixed[2] / n, mixed[3] / n)
    theta = math.acos(dot)
    s = math.sin(theta)
    wa, wb = math.sin((1.0 - fraction) * theta) / s, math.sin(fraction * theta) / s
    return (
        wa * a[0] + wb * b[0],
        wa * a[1] + wb * b[1],
        wa * a[2] + wb * b[2],
        wa * a[3] + wb * b[3],
    )
