"""Typed handles on mavtrack's two dialect messages (defined in mavtrack.xml).

The generated module is not type-checked, so these keyword-only builders are where a typo in
a field name or a missing field is caught by mypy. The ids and enums mirror the XML; a test
checks them against the generated module.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from typing import Final

from mavtrack.mavlink.codec import Message
from mavtrack.mavlink.generated import mavtrack as dialect
from mavtrack.track_status import TrackStatus

TARGET_MEASUREMENT_ID: Final = 52100
TRACK_ESTIMATE_ID: Final = 52101
TARGET_MEASUREMENT: Final = "MAVTRACK_TARGET_MEASUREMENT"
TRACK_ESTIMATE: Final = "MAVTRACK_TRACK_ESTIMATE"

COVARIANCE_LEN: Final = 21  # upper triangle of 6x6
MODE_PROBABILITY_LEN: Final = 4


class MeasurementFlags(enum.IntFlag):
    """MAVTRACK_MEASUREMENT_FLAGS (bitmask)."""

    SIMULATED = 1


def target_measurement(
    *,
    time_usec: int,
    target_id: int,
    range_m: float,
    bearing_rad: float,
    elevation_rad: float,
    range_sigma_m: float,
    bearing_sigma_rad: float,
    elevation_sigma_rad: float,
    flags: MeasurementFlags | int = 0,
) -> Message:
    """A MAVTRACK_TARGET_MEASUREMENT message (bearing clockwise from true north)."""
    return dialect.MAVLink_mavtrack_target_measurement_message(
        time_usec=time_usec,
        target_id=target_id,
        range_m=range_m,
        bearing_rad=bearing_rad,
        elevation_rad=elevation_rad,
        range_sigma_m=range_sigma_m,
        bearing_sigma_rad=bearing_sigma_rad,
        elevation_sigma_rad=elevation_sigma_rad,
        flags=int(flags),
    )


def track_estimate(
    *,
    time_usec: int,
    target_id: int,
    lat: int,
    lon: int,
    alt_m: float,
    vel_east_mps: float,
    vel_north_mps: float,
    vel_up_mps: float,
    speed_mps: float,
    course_rad: float,
    covariance: Sequence[float],
    maneuver: bool | int,
    nis: float,
    window_statistic: float,
    status: TrackStatus | int,
    update_count: int,
    mode_probability: Sequence[float] = (math.nan,) * MODE_PROBABILITY_LEN,
) -> Message:
    """A MAVTRACK_TRACK_ESTIMATE message.

    ``lat``/``lon`` are degE7 (WGS-84), ``alt_m`` is height above the WGS-84 ellipsoid and
    ``covariance`` the 21-element upper triangle (see ``covariance_to_upper_triangle``).
    Keyword names are the wire names.
    """
    if len(covariance) != COVARIANCE_LEN:
        raise ValueError(f"covariance needs {COVARIANCE_LEN} values, got {len(covariance)}")
    if len(mode_probability) != MODE_PROBABILITY_LEN:
        raise ValueError(
            f"mode_probability needs {MODE_PROBABILITY_LEN} values, got {len(mode_probability)}"
        )
    return dialect.MAVLink_mavtrack_track_estimate_message(
        time_usec=time_usec,
        target_id=target_id,
        lat=lat,
        lon=lon,
        alt_m=alt_m,
        vel_east_mps=vel_east_mps,
        vel_north_mps=vel_north_mps,
        vel_up_mps=vel_up_mps,
        speed_mps=speed_mps,
        course_rad=course_rad,
        covariance=[float(v) for v in covariance],
        maneuver=int(maneuver),
        nis=nis,
        window_statistic=window_statistic,
        status=int(status),
        update_count=update_count,
        mode_probability=[float(v) for v in mode_probability],
    )
