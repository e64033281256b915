"""What a standard input measures, as a relative position in the tracker's ENU with its
covariance: the value the position measurement model
(:func:`mavtrack.filter.measurement.relative_position`) takes. Pure: frames and values in,
arrays out.

- A geolocated fix (:class:`~.standard_inputs.GeoFix`): the target's position minus the
  observer's; its accuracy is its own local level's (horizontal per axis, vertical).
- A line of sight with a range (:mod:`.pointing`): ``r u`` about the observer, the range's
  error along ``u`` and the pointing's across it, the same in every direction about the line
  of sight (``R = sr^2 u u^T + r^2 sa^2 (I - u u^T)``). Unlike range/bearing/elevation this
  has no singularity looking straight down, where a downward camera and a gimbal over its
  target look; about the horizon, where the paper's sensor looks, it is the paper's
  covariance with equal bearing and elevation sigmas (to first order).
"""

from __future__ import annotations

import numpy as np

from mavtrack.attitude import Vec3
from mavtrack.frames import LocalFrame

from .standard_inputs import GeoFix

Array = np.ndarray

_EYE3 = np.eye(3)


def _to_tracker(
    frame: LocalFrame, lat_deg: float, lon_deg: float, p: Array, r: Array
) -> tuple[Array, Array]:
    """A vector and covariance in the local level at (lat, lon), in the tracker's ENU:
    ``C^T p``, ``C^T R C`` (C turns the tracker's ENU into that local level)."""
    c = frame.rotation_to_local(lat_deg, lon_deg)
    cov = c.T @ r @ c
    return c.T @ p, 0.5 * (cov + cov.T)


def geo_fix_position(frame: LocalFrame, fix: GeoFix, observer_enu_m: Array) -> tuple[Array, Array]:
    """The fix minus the observer, and its covariance (tracker ENU)."""
    target_enu_m = frame.to_enu(fix.lat_deg, fix.lon_deg, fix.alt_m)
    sh2, sv2 = fix.horizontal_sigma_m**2, fix.vertical_sigma_m**2
    _, r = _to_tracker(frame, fix.lat_deg, fix.lon_deg, np.zeros(3), np.diag([sh2, sh2, sv2]))
    return target_enu_m - observer_enu_m, r


def line_of_sight_position(
    frame: LocalFrame,
    observer_enu_m: Array,
    direction_ned: Vec3,
    range_m: float,
    range_sigma_m: float,
    angle_sigma_rad: float,
) -> tuple[Array, Array]:
    """``range_m`` along the unit ``direction_ned`` (in the observer's own NED), as a
    relative position and its covariance (tracker ENU)."""
    n, e, d = direction_ned
    u = np.array([e, n, -d])  # the observer's local ENU
    u /= np.linalg.norm(u)
    along = np.outer(u, u)
    r_local = range_sigma_m**2 * along + (range_m * angle_sigma_rad) ** 2 * (_EYE3 - along)
    lat, lon, _ = frame.to_geodetic(observer_enu_m)
    return _to_tracker(frame, lat, lon, range_m * u, r_local)
