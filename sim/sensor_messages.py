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
"""

from __future__ import annotations

from typing import Final

import numpy as np

from mavtrack.config import ScenarioConfig
from mavtrack.filter.measurement import RangeBearingElevation
from mavtrack.geodesy import enu_to_geodetic
from mavtrack.mavlink import Message, dialect

from .truth import Array

SENSOR_MESSAGES: Final = ("mavtrack", "camera_tracking_geo")


def camera_tracking_geo_events(
    cfg: ScenarioConfig, times_s: Array, observer_enu_m: Array, z: Array, sigmas: Array
) -> list[tuple[float, Message]]:
    """CAMERA_TRACKING_GEO_STATUS at each measurement time, from the noisy readings ``z``
    (T, 3) in the observer's local frame, the observer at ``observer_enu_m`` (scenario ENU)."""
    o = cfg.origin
    obs = enu_to_geodetic(observer_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    r = np.diag(np.asarray(sigmas, dtype=np.float64) ** 2)
    local, cov = RangeBearingElevation().position(z, np.broadcast_to(r, (*z.shape[:-1], 3, 3)))
    lat = np.empty(len(times_s))
    lon = np.empty(len(times_s))
    alt = np.empty(len(times_s))
    for k in range(len(times_s)):  # each reading about the observer's own position
        g = enu_to_geodetic(local[k], obs.lat_deg[k], obs.lon_deg[k], obs.alt_m[k])
        lat[k], lon[k], alt[k] = float(g.lat_deg), float(g.lon_deg), float(g.alt_m)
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
