"""Estimates as they go on the wire: MAVTRACK_TRACK_ESTIMATE, and ADSB_VEHICLE for stock GCSs."""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Final

import numpy as np

from mavtrack.config import TrackerConfig
from mavtrack.frames import LocalFrame
from mavtrack.mavlink import Message, dialect
from mavtrack.mavlink.messages import MODE_PROBABILITY_LEN
from mavtrack.track_status import TrackStatus
from mavtrack.tracker import TrackOutput

# The tracker's own block of ICAO addresses: adsb_icao_base + target id modulo this (the
# configuration keeps the block inside the 24 bits). Every ADSB_VEHICLE the tracker sends has an
# address in it, so its own output can be told from traffic when it comes back as input.
OWN_ICAO_SPAN = 0x10000

# Every report: where the target is, and its callsign (TGTnnnnn, from the target id).
ADSB_POSITION_FLAGS = (
    dialect.ADSB_FLAGS_VALID_COORDS
    | dialect.ADSB_FLAGS_VALID_ALTITUDE
    | dialect.ADSB_FLAGS_VALID_CALLSIGN
)
# Only once the track has a velocity of its own (see velocity_estimated): heading (course over
# ground), horizontal and vertical speed.
ADSB_VELOCITY_FLAGS = (
    dialect.ADSB_FLAGS_VALID_HEADING
    | dialect.ADSB_FLAGS_VALID_VELOCITY
    | dialect.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
)


@dataclass(frozen=True)
class Estimate:
    """One estimate as sent: the track's output and where it puts the target."""

    target_id: int
    time_usec: int  # the measurement's (or the coasting prediction's) time, sender's clock
    output: TrackOutput
    lat_deg: float
    lon_deg: float
    alt_m: float
    vel_local_enu_mps: np.ndarray  # in the target's local ENU
    age_s: float = 0.0  # since the last fused measurement (0 unless coasting or lost)
    simulated: bool = False  # a measurement flagged SIMULATED went into the track


def locate(
    frame: LocalFrame,
    target_id: int,
    time_usec: int,
    out: TrackOutput,
    observer_enu_m: np.ndarray,
    age_s: float = 0.0,
    simulated: bool = False,
) -> Estimate:
    """Place a track output on the Earth: observer + R, velocity in the target's own frame."""
    vx, vy, vz, rx, ry, rz = out.x.tolist()
    oe, on, ou = observer_enu_m.tolist()
    lat, lon, alt = frame.to_geodetic_point(oe + rx, on + ry, ou + rz)
    vel_local = np.array(frame.to_local_vector(lat, lon, (vx, vy, vz)))
    return Estimate(target_id, time_usec, out, lat, lon, alt, vel_local, age_s, simulated)


def _course_rad(east: float, north: float) -> float:
    return math.atan2(east, north) % (2.0 * math.pi)


# the 21 wire values of a 6x6 covariance from its 36 row-major values (upper triangle, by rows)
_UPPER: Final = operator.itemgetter(*(6 * i + j for i in range(6) for j in range(i, 6)))
_NAN_MODES: Final = (math.nan,) * MODE_PROBABILITY_LEN


def estimate_message(e: Estimate) -> Message:
    """MAVTRACK_TRACK_ESTIMATE of an estimate (the fields of :func:`track_estimate`, built from
    plain floats; ``tests/service/test_hot_path_equal.py`` holds it equal to that builder)."""
    o = e.output
    ve, vn, vu = e.vel_local_enu_mps.tolist()
    p = np.asarray(o.p, dtype=np.float64)
    if p.shape != (6, 6):
        raise ValueError(f"covariance must be 6x6, got shape {p.shape}")
    modes = o.mode_probabilities
    if len(modes) > MODE_PROBABILITY_LEN:
        raise ValueError(f"mode_probability needs {MODE_PROBABILITY_LEN} values, got {len(modes)}")
    return _TRACK_ESTIMATE(
        e.time_usec,
        e.target_id,
        round(e.lat_deg * 1e7),
        round(e.lon_deg * 1e7),
        e.alt_m,
        ve,
        vn,
        vu,
        math.hypot(ve, vn),
        _course_rad(ve, vn),
        list(_UPPER(p.ravel().tolist())),
        int(o.maneuver),
        o.nis,
        o.statistic,
        int(o.status),
        o.update_count,
        [*map(float, modes), *_NAN_MODES[len(modes) :]],
    )


def velocity_estimated(out: TrackOutput) -> bool:
    """The track's velocity is an estimate, not its initiation's prior: past INITIATING (the
    first of a two-point start is at rest with a wide velocity) and two measurements fused
    (a single-point start is TRACKING at once, at rest). COASTING and LOST keep it: their
    velocity is the last estimate, carried forward."""
    return out.status is not TrackStatus.INITIATING and out.update_count >= 2


def adsb_flags(e: Estimate) -> int:
    """ADSB_VEHICLE's flags for an estimate: position, altitude and callsign always; heading,
    horizontal and vertical velocity once :func:`velocity_estimated`; SIMULATED when a
    simulated measurement went into the track."""
    flags = ADSB_POSITION_FLAGS
    if velocity_estimated(e.output):
        flags |= ADSB_VELOCITY_FLAGS
    if e.simulated:
        flags |= dialect.ADSB_FLAGS_SIMULATED
    return int(flags)


_TRACK_ESTIMATE: Final = dialect.MAVLink_mavtrack_track_estimate_message
_ADSB_VEHICLE: Final = dialect.MAVLink_adsb_vehicle_message
_GEOMETRIC: Final = dialect.ADSB_ALTITUDE_TYPE_GEOMETRIC
_EMITTER_UAV: Final = dialect.ADSB_EMITTER_TYPE_UAV
_SIMULATED: Final = int(dialect.ADSB_FLAGS_SIMULATED)
_INITIATING: Final = TrackStatus.INITIATING
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_TWO_PI: Final = 2.0 * math.pi


def adsb_message(e: Estimate, cfg: TrackerConfig) -> Message:
    """The estimate as ADS-B traffic, which QGroundControl and Mission Planner draw on a map.

    Its first form (keyword arguments, :func:`_clamp`, :func:`adsb_flags`) is kept as the
    reference in ``tests/service/test_hot_path_equal.py``, which holds the two equal, clamps and
    refusals included; here the same fields in the same order, the clamps written out."""
    ve, vn, vu = e.vel_local_enu_mps.tolist()
    target_id = e.target_id
    o = e.output
    lat = round(e.lat_deg * 1e7)
    lon = round(e.lon_deg * 1e7)
    altitude = round(e.alt_m * 1000.0)
    heading = round(math.degrees(math.atan2(ve, vn) % _TWO_PI) * 100.0) % 36000
    hor = round(math.hypot(ve, vn) * 100.0)
    ver = round(vu * 100.0)
    tslc = math.ceil(e.age_s)  # a GCS drops traffic older than ~15 s
    flags = ADSB_POSITION_FLAGS
    if o.status is not _INITIATING and o.update_count >= 2:  # velocity_estimated
        flags |= ADSB_VELOCITY_FLAGS
    if e.simulated:
        flags |= _SIMULATED
    return _ADSB_VEHICLE(
        cfg.service.adsb_icao_base + target_id % OWN_ICAO_SPAN,
        lat,
        lon,
        _GEOMETRIC,
        _INT32_MIN if altitude < _INT32_MIN else _INT32_MAX if altitude > _INT32_MAX else altitude,
        heading,
        0 if hor < 0 else 65535 if hor > 65535 else hor,
        -32768 if ver < -32768 else 32767 if ver > 32767 else ver,
        f"TGT{target_id % 100000:05d}".encode(),
        _EMITTER_UAV,
        0 if tslc < 0 else 255 if tslc > 255 else tslc,
        int(flags),
        0,
    )


def _clamp(value: int, lo: int, hi: int) -> int:
    return max(lo, min(hi, value))
