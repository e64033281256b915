"""What a standard input measures, as a measurement the estimators take. Pure: frames and
values in, arrays out.

- A geolocated fix (:class:`~.standard_inputs.GeoFix`): the target's position minus the
  observer's; its accuracy is its own local level's (horizontal per axis, vertical).
- A line of sight with a range (:mod:`.pointing`): the paper's range/bearing/elevation in
  the observer's level frame (:func:`mavtrack.filter.measurement.range_bearing_elevation`),
  with the pointing error the same in every direction about the line of sight. Fused as the
  project's own message is: the same reading gives the same track whichever path it came by.
  (A relative position ``r u`` with ``R = sr^2 u u^T + r^2 sa^2 (I - u u^T)`` was tried first:
  its R, taken at the measured range, weights short readings more and biased the track 0.8 m
  short over 200 runs at 300 m, where range/bearing/elevation is unbiased. It is kept within
  5.7 deg of the vertical, where the bearing is no measurement.)
"""

from __future__ import annotations

import math

import numpy as np

from mavtrack.attitude import Vec3
from mavtrack.filter.measurement import Measurement, range_bearing_elevation, relative_position
from mavtrack.frames import LocalFrame

from .standard_inputs import GeoFix

Array = np.ndarray
NEAR_VERTICAL_COS = 0.1  # cos(84.3 deg): closer to the vertical, a position, not a bearing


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


def line_of_sight_measurement(
    frame: LocalFrame,
    observer_enu_m: Array,
    direction_ned: Vec3,
    range_m: float,
    range_sigma_m: float,
    angle_sigma_rad: float,
) -> Measurement:
    """``range_m`` along the unit ``direction_ned`` (the observer's own NED) as the paper's
    range/bearing/elevation in the observer's level frame, the pointing error the same in every
    direction about the line of sight: elevation sigma ``sa``, bearing sigma ``sa / cos(el)``
    (its cross-range ``r cos(el) sigma_b`` is ``r sa``). Within 5.7 deg of the vertical
    (:data:`NEAR_VERTICAL_COS`: the bearing's sigma would pass ten times the pointing's, and
    straight down the bearing is undefined and its linearization diverges the track) it is a
    relative position ``r u`` with ``R = sr^2 u u^T + r^2 sa^2 (I - u u^T)`` instead."""
    n, e, d = direction_ned
    horizontal = math.hypot(n, e)
    cos_el = horizontal / math.sqrt(horizontal * horizontal + d * d)
    lat, lon, _ = frame.to_geodetic(observer_enu_m)
    if cos_el < NEAR_VERTICAL_COS:  # the bearing is no measurement there: a position
        u = np.array([e, n, -d]) / math.sqrt(horizontal * horizontal + d * d)
        along = np.outer(u, u)
        r_local = range_sigma_m**2 * along + (range_m * angle_sigma_rad) ** 2 * (np.eye(3) - along)
        z, r = _to_tracker(frame, lat, lon, range_m * u, r_local)
        return relative_position(z, r)
    bearing_sigma = angle_sigma_rad / cos_el
    z = np.array([range_m, math.atan2(e, n), math.atan2(-d, horizontal)])
    r = np.diag([range_sigma_m**2, bearing_sigma**2, angle_sigma_rad**2])
    return range_bearing_elevation(z, r, frame.rotation_to_local(lat, lon))
