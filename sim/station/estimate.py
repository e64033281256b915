"""One MAVTRACK_TRACK_ESTIMATE as the station keeps it, its validation edge and its live line."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Final

import numpy as np

from mavtrack.mavlink import Message, TrackStatus, covariance_from_upper_triangle

DEG_E7: Final = 1e-7
_LAT_E7_MAX: Final = 900_000_000
_LON_E7_MAX: Final = 1_800_000_000


def status_name(status: int) -> str:
    """The MAVTRACK_TRACK_STATUS name, or ``UNKNOWN_<n>`` for a value outside the enum."""
    try:
        return TrackStatus(status).name
    except ValueError:
        return f"UNKNOWN_{status}"


@dataclass(frozen=True, slots=True)
class StationEstimate:
    """One MAVTRACK_TRACK_ESTIMATE as received: its wire fields and when it arrived.

    Velocity, speed and course are in the target's local ENU (at its lat/lon); the covariance
    is the tracker's, of ``[vx, vy, vz, Rx, Ry, Rz]`` in the tracker's ENU frame.
    """

    wall_time_usec: int  # the station's clock when the datagram arrived
    system_id: int  # the sender's MAVLink ids
    component_id: int
    time_usec: int  # the measurement time on the UAV's boot clock
    target_id: int
    lat_deg_e7: int  # WGS-84, degE7
    lon_deg_e7: int
    alt_m: float  # height above the WGS-84 ellipsoid
    vel_east_mps: float
    vel_north_mps: float
    vel_up_mps: float
    speed_mps: float  # horizontal
    course_rad: float  # clockwise from true north
    covariance: tuple[float, ...]  # 21 values, row-major upper triangle
    maneuver: bool
    nis: float
    window_statistic: float
    status: int  # MAVTRACK_TRACK_STATUS (kept as an int: an unknown value is not an error)
    update_count: int
    mode_probability: tuple[float, ...]  # 4 values

    @classmethod
    def from_message(
        cls, m: Message, system_id: int, component_id: int, wall_time_usec: int
    ) -> StationEstimate:
        return cls(
            wall_time_usec=wall_time_usec,
            system_id=system_id,
            component_id=component_id,
            time_usec=int(m.time_usec),
            target_id=int(m.target_id),
            lat_deg_e7=int(m.lat),
            lon_deg_e7=int(m.lon),
            alt_m=float(m.alt_m),
            vel_east_mps=float(m.vel_east_mps),
            vel_north_mps=float(m.vel_north_mps),
            vel_up_mps=float(m.vel_up_mps),
            speed_mps=float(m.speed_mps),
            course_rad=float(m.course_rad),
            covariance=tuple(float(v) for v in m.covariance),
            maneuver=bool(m.maneuver),
            nis=float(m.nis),
            window_statistic=float(m.window_statistic),
            status=int(m.status),
            update_count=int(m.update_count),
            mode_probability=tuple(float(v) for v in m.mode_probability),
        )

    @classmethod
    def from_fields(
        cls, fields: Mapping[str, Any], system_id: int, component_id: int, wall_time_usec: int
    ) -> StationEstimate:
        """From the fields by wire name (as ``mavtrack replay`` gives them)."""
        return cls.from_message(SimpleNamespace(**fields), system_id, component_id, wall_time_usec)

    @property
    def lat_deg(self) -> float:
        return self.lat_deg_e7 * DEG_E7

    @property
    def lon_deg(self) -> float:
        return self.lon_deg_e7 * DEG_E7

    @property
    def time_s(self) -> float:
        return self.time_usec * 1e-6

    @property
    def course_deg(self) -> float:
        return math.degrees(self.course_rad)

    @property
    def vel_local_enu_mps(self) -> tuple[float, float, float]:
        return (self.vel_east_mps, self.vel_north_mps, self.vel_up_mps)

    @property
    def status_name(self) -> str:
        return status_name(self.status)

    @property
    def state_sd(self) -> tuple[float, ...]:
        """The six standard deviations sqrt(diag P) (NaN where the variance is not >= 0)."""
        diag = np.diag(covariance_from_upper_triangle(self.covariance))
        return tuple(math.sqrt(v) if v >= 0.0 else math.nan for v in diag.tolist())


def invalid_estimate(m: Message) -> str | None:
    """Why an estimate cannot be used (the station's one validation edge), or None."""
    if not (-_LAT_E7_MAX <= m.lat <= _LAT_E7_MAX and -_LON_E7_MAX <= m.lon <= _LON_E7_MAX):
        return "position_out_of_range"
    values = (m.alt_m, m.vel_east_mps, m.vel_north_mps, m.vel_up_mps)
    if not all(math.isfinite(v) for v in values):
        return "not_finite"
    return None


def format_estimate(est: StationEstimate) -> str:
    """One line of the live track."""
    return (
        f"target {est.target_id} {est.status_name} t={est.time_s:.1f}s "
        f"lat={est.lat_deg:.5f} lon={est.lon_deg:.5f} speed={est.speed_mps:.1f}m/s "
        f"course={est.course_deg:.1f}deg maneuver={int(est.maneuver)} nis={est.nis:.1f}"
    )
