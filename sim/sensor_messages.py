"""The target sensor's readings as standard MAVLink messages instead of the project's own.

``mavtrack sim --sensor-messages camera_tracking_geo`` sends each reading as a gimbal camera
that geolocates its target would: CAMERA_TRACKING_GEO_STATUS (common.xml) with the target's
latitude, longitude and altitude and their accuracy. The position is the noisy range, bearing
and elevation turned into a point about the observer's geodetic position (what the camera's own
geolocation does with its rangefinder and gimbal angles); its accuracy is that of the reading:
``h_acc`` the larger horizontal axis of ``J R J^T`` (1 sigma, m), ``v_acc`` its vertical
(1 sigma, m), so a tracker that fuses it with that accuracy fuses the reading it came from. The
camera's velocity estimate is not made (NaN: unknown, as the message allows). The altitude is
the ellipsoid height, as the sim's GLOBAL_POSITION_INT (it has no geoid).

``--sensor-messages adsb`` sends the same point as an ADS-B receiver would pass a transponder's
report on: ADSB_VEHICLE with the point's latitude, longitude and geometric altitude (the
ellipsoid height, mm), the target's true velocity, ``tslc = 0``, each report half a second after
the time of its position (:func:`adsb_events`). The other forms, a pointing sensor's angles and
range (LANDING_TARGET, a gimbal's attitude, DISTANCE_SENSOR), are in :mod:`sim.pointing_messages`.
:data:`SENSOR_MESSAGES` lists every form.
"""

from __future__ import annotations

from typing import Final

import numpy as np

from mavtrack.config import ScenarioConfig
from mavtrack.filter.measurement import RangeBearingElevation
from mavtrack.geodesy import enu_to_geodetic
from mavtrack.mavlink import Message, dialect

from .pointing_messages import POINTING_MESSAGES
from .truth import Array

SENSOR_MESSAGES: Final = ("mavtrack", "camera_tracking_geo", "adsb", *POINTING_MESSAGES)

ADSB_ICAO_ADDRESS: Final = 0x3C4D5E  # outside the tracker's own block, 0xA7C000 + 0..65535
ADSB_CALLSIGN: Final = b"MAVTRK1"
ADSB_DELAY_S: Final = 0.5  # a report goes out this long after the position it carries
_UINT16_MAX: Final = 65535
_INT16_MAX: Final = 32767


def camera_tracking_geo_events(
    cfg: ScenarioConfig, times_s: Array, observer_enu_m: Array, z: Array, sigmas: Array
) -> list[tuple[float, Message]]:
    """CAMERA_TRACKING_GEO_STATUS at each measurement time, from the noisy readings ``z``
    (T, 3) in the observer's local frame, the observer at ``observer_enu_m`` (scenario ENU)."""
    r = np.diag(np.asarray(sigmas, dtype=np.float64) ** 2)
    local, cov = RangeBearingElevation().position(z, np.broadcast_to(r, (*z.shape[:-1], 3, 3)))
    lat, lon, alt = _about_observer(cfg, observer_enu_m, local)
    h_acc = np.sqrt(np.linalg.eigvalsh(cov[:, :2, :2])[:, -1])
    v_acc = np.sqrt(cov[:, 2, 2])
    nan = float("nan")
    return [
        (
            float(t),
            dialect.MAVLink_camera_tracking_geo_status_message(
                tracking_status=dialect.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
                lat=round(lat[k] * 1e7),
                lon=round(lon[k] * 1e7),
                alt=float(alt[k]),
                h_acc=float(h_acc[k]),
                v_acc=float(v_acc[k]),
                vel_n=nan,
                vel_e=nan,
                vel_d=nan,
                vel_acc=nan,
                dist=float(z[k, 0]),
                hdg=nan,
                hdg_acc=nan,
                camera_device_id=0,
            ),
        )
        for k, t in enumerate(times_s.tolist())
    ]


def adsb_events(
    cfg: ScenarioConfig, times_s: Array, observer_enu_m: Array, z: Array, target_vel_enu_mps: Array
) -> list[tuple[float, Message]]:
    """ADSB_VEHICLE for each reading, sent 0.5 s after the reading's time with its position.

    The position is the noisy reading's point, as :func:`camera_tracking_geo_events` places it;
    the velocity (hor_velocity, heading, ver_velocity) is the target's true one,
    ``target_vel_enu_mps`` (T, 3) in the ENU at the target. ``tslc`` is 0, and the tracker
    places an ADS-B position ``tslc + 0.5`` s before it hears it (a receiver passes reports on
    half a second after hearing them, on average): so each report goes out at ``t + 0.5`` for
    the position of ``t``. ICAO address 0x3C4D5E (outside the tracker's own block), callsign
    MAVTRK1, emitter type NO_INFO (the scenarios' targets are no particular aircraft).
    """
    local, _ = RangeBearingElevation().position(z, np.zeros((*z.shape[:-1], 3, 3)))
    lat, lon, alt = _about_observer(cfg, observer_enu_m, local)
    east, north, up = target_vel_enu_mps[:, 0], target_vel_enu_mps[:, 1], target_vel_enu_mps[:, 2]
    hor = np.round(np.hypot(east, north) * 100.0).astype(np.int64)
    ver = np.round(up * 100.0).astype(np.int64)
    if hor.size and (hor.max() > _UINT16_MAX or np.abs(ver).max() > _INT16_MAX):
        raise ValueError(
            "the target's velocity does not fit ADSB_VEHICLE (at most 655.35 m/s horizontal, "
            "327.67 m/s vertical)"
        )
    heading = np.round(np.degrees(np.arctan2(east, north)) % 360.0 * 100.0).astype(np.int64)
    flags = (
        dialect.ADSB_FLAGS_VALID_COORDS
        | dialect.ADSB_FLAGS_VALID_ALTITUDE
        | dialect.ADSB_FLAGS_VALID_HEADING
        | dialect.ADSB_FLAGS_VALID_VELOCITY
        | dialect.ADSB_FLAGS_VALID_CALLSIGN
    )
    return [
        (
            float(t) + ADSB_DELAY_S,
            dialect.MAVLink_adsb_vehicle_message(
                ICAO_address=ADSB_ICAO_ADDRESS,
                lat=round(lat[k] * 1e7),
                lon=round(lon[k] * 1e7),
                altitude_type=dialect.ADSB_ALTITUDE_TYPE_GEOMETRIC,
                altitude=round(alt[k] * 1e3),  # mm, the ellipsoid height
                heading=int(heading[k]) % 36000,
                hor_velocity=int(hor[k]),
                ver_velocity=int(ver[k]),
                callsign=ADSB_CALLSIGN,
                emitter_type=dialect.ADSB_EMITTER_TYPE_NO_INFO,
                tslc=0,
                flags=flags,
                squawk=0,
            ),
        )
        for k, t in enumerate(times_s.tolist())
    ]


def _about_observer(
    cfg: ScenarioConfig, observer_enu_m: Array, local: Array
) -> tuple[Array, Array, Array]:
    """Latitude, longitude (deg) and height (m) of the points ``local`` (T, 3), each in the ENU
    about the observer's geodetic position at its time (the observer at ``observer_enu_m``)."""
    o = cfg.origin
    obs = enu_to_geodetic(observer_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    lat = np.empty(len(local))
    lon = np.empty(len(local))
    alt = np.empty(len(local))
    for k in range(len(local)):  # each reading about the observer's own position
        g = enu_to_geodetic(local[k], obs.lat_deg[k], obs.lon_deg[k], obs.alt_m[k])
        lat[k], lon[k], alt[k] = float(g.lat_deg), float(g.lon_deg), float(g.alt_m)
    return lat, lon, alt
