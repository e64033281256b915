"""The tracker's local frame: ENU tied to a geodetic origin, and the rotations out of it.

The filter works in one fixed east-north-up frame. Two other frames meet it: the observer's
own local level (where its sensor measures bearing from its north and elevation from its
horizontal, and where GLOBAL_POSITION_INT gives its velocity, north-east-down), and the
target's local level (where an estimate's velocity, course and speed are reported). Over tens
of kilometres these are turned from the tracker's frame by a tenth of a degree and more, so
the rotations are applied exactly through ECEF (no flat-earth shortcut).

Everything here converts one point at a time, on the service's hot path, so it uses the
plain-float forms of :mod:`mavtrack.geodesy` (equal to the vectorised ones, tested).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geodesy import (
    Array,
    Mat3,
    Vec3,
    ecef_to_geodetic_point,
    enu_rotation_point,
    geodetic_to_ecef_point,
)


@dataclass(frozen=True)
class LocalFrame:
    lat_deg: float
    lon_deg: float
    alt_m: float
    _origin_ecef: Vec3 = field(init=False, repr=False, compare=False)
    _rotation: Mat3 = field(init=False, repr=False, compare=False)  # enu = R (ecef - origin)
    _rotation_np: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "_origin_ecef", geodetic_to_ecef_point(self.lat_deg, self.lon_deg, self.alt_m))
        set_(self, "_rotation", enu_rotation_point(self.lat_deg, self.lon_deg))
        set_(self, "_rotation_np", np.array(self._rotation))

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> Array:
        """Position (3,) in this frame of a geodetic point: R (ecef - ecef_origin)."""
        x, y, z = geodetic_to_ecef_point(lat_deg, lon_deg, alt_m)
        ox, oy, oz = self._origin_ecef
        dx, dy, dz = x - ox, y - oy, z - oz
        return np.array([r[0] * dx + r[1] * dy + r[2] * dz for r in self._rotation])

    def to_geodetic(self, enu_m: Array) -> tuple[float, float, float]:
        """Geodetic position of a point of this frame: ecef = ecef_origin + R^T enu."""
        return self.to_geodetic_point(float(enu_m[0]), float(enu_m[1]), float(enu_m[2]))

    def to_geodetic_point(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        """:meth:`to_geodetic` of the point (e, n, u) given as plain floats."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._rotation
        ox, oy, oz = self._origin_ecef
        return ecef_to_geodetic_point(
            ox + r00 * e + r10 * n + r20 * u,
            oy + r01 * e + r11 * n + r21 * u,
            oz + r02 * e + r12 * n + r22 * u,
        )

    def rotation_to_local_point(self, lat_deg: float, lon_deg: float) -> Mat3:
        """C = E(lat, lon) R^T in plain floats (rows): a vector in this frame -> the same vector
        in the local ENU at (lat, lon)."""
        rows = enu_rotation_point(lat_deg, lon_deg)
        r0, r1, r2 = self._rotation
        return (
            _row(rows[0], r0, r1, r2),
            _row(rows[1], r0, r1, r2),
            _row(rows[2], r0, r1, r2),
        )

    def rotation_to_local(self, lat_deg: float, lon_deg: float) -> Array:
        """C (3, 3): a vector in this frame -> the same vector in the local ENU at (lat, lon).

        numpy's product, as it always was: C goes into the filter (the sensor's frame, the
        ownship's velocity), where a last-bit difference would show in a noise-free NIS."""
        local: Array = np.array(enu_rotation_point(lat_deg, lon_deg)) @ self._rotation_np.T
        return local

    def to_local_vector(self, lat_deg: float, lon_deg: float, v: Vec3) -> Vec3:
        """C v in plain floats (C from :meth:`rotation_to_local_point`): an estimate's velocity
        in the target's local ENU, which only goes out (to float32 fields), equal to
        ``rotation_to_local(lat, lon) @ v`` to rounding."""
        c0, c1, c2 = self.rotation_to_local_point(lat_deg, lon_deg)
        x, y, z = v
        return (
            c0[0] * x + c0[1] * y + c0[2] * z,
            c1[0] * x + c1[1] * y + c1[2] * z,
            c2[0] * x + c2[1] * y + c2[2] * z,
        )

    def velocity_from_local_ned(self, lat_deg: float, lon_deg: float, ned_mps: Array) -> Array:
        """A velocity given north-east-down at (lat, lon), in this frame's ENU."""
        local_enu = np.array([ned_mps[1], ned_mps[0], -ned_mps[2]], dtype=np.float64)
        out: Array = self.rotation_to_local(lat_deg, lon_deg).T @ local_enu
        return out


def _row(a: Vec3, r0: Vec3, r1: Vec3, r2: Vec3) -> Vec3:
    """The row ``a`` of E times R^T: its dot products with R's rows."""
    a0, a1, a2 = a
    return (
        a0 * r0[0] + a1 * r0[1] + a2 * r0[2],
        a0 * r1[0] + a1 * r1[1] + a2 * r1[2],
        a0 * r2[0] + a1 * r2[1] + a2 * r2[2],
    )
