"""Standard MAVLink inputs (common.xml) read as geolocated target fixes.

Two messages beside the project's own MAVTRACK_TARGET_MEASUREMENT; each is parsed and checked
here, once, into a plain :class:`GeoFix` (or the name of what is wrong with it), which the
pipeline places in time on the vehicle's clock and fuses through the position measurement
model (:func:`mavtrack.filter.measurement.relative_position`). Velocities, headings and the
camera's distance are not fused: the position model measures the relative position only.

- **CAMERA_TRACKING_GEO_STATUS**, a gimbal camera's geolocated track: fused while its status
  is ACTIVE (and neither ERROR nor COASTING: a coasting camera reports its own prediction,
  which fused as a measurement would be counted twice). ``h_acc`` ("horizontal accuracy", m)
  is taken as the standard deviation of each horizontal axis, as PX4's EKF2 reads a GNSS
  receiver's horizontal accuracy (``R = eph^2`` for north and for east): the wider of its two
  readings (per axis, not radial), so never overconfident. ``v_acc`` is the vertical one. An
  accuracy of NaN ("unknown") is refused (``accuracy_unknown``): a guessed R would make the
  gate and the maneuver window's statistics meaningless. One track per (vehicle, camera
  component, ``camera_device_id``).
- **ADSB_VEHICLE**, traffic heard by the vehicle's ADS-B receiver: one track per (vehicle,
  ICAO address), fused only with VALID_COORDS and VALID_ALTITUDE. It carries no accuracy in
  common.xml: ``[inputs]`` gives it (the ADS-B Out minimum, NACp 8, by default). ``tslc``
  (whole seconds since the receiver last heard the aircraft, truncated) puts the position
  ``tslc + 0.5`` s back, the middle of the second it stands for; the uniform +-0.5 s left
  (sigma 1/sqrt(12) s) times the reported horizontal speed is added to the horizontal
  variance when the velocity is valid. The tracker's own ADSB_VEHICLE output is never read
  back: refused (``adsb_own_output``) when it comes from the tracker's own (system, component)
  or carries an ICAO address of the tracker's own block (``adsb_icao_base`` + 0 .. 65,535).

Track keys are :class:`~mavtrack.service.track_table.InputKey`, a key space apart from the
project message's target ids. On the wire (MAVTRACK_TRACK_ESTIMATE.target_id, a uint32) each
gets an id in a block the project message may not use (:data:`RESERVED_TARGET_ID_BASE` and
above, refused there as ``target_id_reserved``): ADS-B tracks ``0xFE000000 | ICAO``, camera
tracks ``0xFF000000 | component << 8 | camera_device_id``; the pointing inputs'
(:mod:`.pointing_inputs`) ``0xFF010000 | component << 8 | gimbal_device_id`` for a gimbal with
its rangefinder, ``0xFF020000 | component << 8 | target_num`` for LANDING_TARGET.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from mavtrack.config import MAX_TARGET_ALTITUDE_M, MIN_TARGET_ALTITUDE_M, TrackerConfig
from mavtrack.mavlink import Message, dialect

from .estimates import OWN_ICAO_SPAN
from .track_table import InputKey, TrackKey

__all__ = [
    "ADSB",
    "CAMERA",
    "RESERVED_TARGET_ID_BASE",
    "STANDARD_INPUTS",
    "GeoFix",
    "adsb_fix",
    "camera_fix",
    "wire_target_id",
]

CAMERA: Final = "CAMERA_TRACKING_GEO_STATUS"
ADSB: Final = "ADSB_VEHICLE"
STANDARD_INPUTS: Final = (CAMERA, ADSB)

RESERVED_TARGET_ID_BASE: Final = 0xFE000000  # MAVTRACK_TARGET_MEASUREMENT ids stay below
_ADSB_WIRE_BASE: Final = 0xFE000000  # | a 24-bit ICAO address
_CAMERA_WIRE_BASE: Final = 0xFF000000  # | component << 8 | camera_device_id
_WIRE_BASES: Final = {
    "adsb": _ADSB_WIRE_BASE,
    "camera": _CAMERA_WIRE_BASE,
    "gimbal": 0xFF010000,  # | component << 8 | gimbal_device_id (a range on its boresight)
    "landing_target": 0xFF020000,  # | component << 8 | target_num
}
_MAX_ICAO: Final = 0xFFFFFF  # ICAO addresses are 24 bits
# the middle of tslc's truncated second, and the spread of a uniform second about it
_TSLC_MIDDLE_S: Final = 0.5
_TSLC_SIGMA_S: Final = 1.0 / math.sqrt(12.0)

_CAMERA_ACTIVE: Final = dialect.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
_CAMERA_ERROR: Final = dialect.CAMERA_TRACKING_STATUS_FLAGS_ERROR
_CAMERA_COASTING: Final = dialect.CAMERA_TRACKING_STATUS_FLAGS_COASTING


@dataclass(frozen=True)
class GeoFix:
    """A target's geodetic position with its accuracy, as one standard message gave it."""

    key: InputKey
    lat_deg: float
    lon_deg: float
    alt_m: float  # as the message gives it (AMSL); the tracker takes heights as they come
    horizontal_sigma_m: float  # per axis (east, north), at the target
    vertical_sigma_m: float
    age_s: float = 0.0  # how long before its reception the position held (ADS-B's tslc)


def wire_target_id(key: TrackKey) -> int:
    """The MAVTRACK_TRACK_ESTIMATE target id of a track (and of its ADSB_VEHICLE twin)."""
    if isinstance(key, int):
        return key
    return _WIRE_BASES[key.kind] | key.ident


def camera_fix(m: Message, component_id: int, cfg: TrackerConfig) -> GeoFix | str:
    """CAMERA_TRACKING_GEO_STATUS as a fix, or why it is not one."""
    status = int(m.tracking_status)
    if not status & _CAMERA_ACTIVE:
        return "camera_tracking_not_active"
    if status & _CAMERA_ERROR:
        return "camera_tracking_error"
    if status & _CAMERA_COASTING:
        return "camera_tracking_coasting"
    reason = _position(m.lat, m.lon, float(m.alt))
    if reason is not None:
        return reason
    h_acc, v_acc = float(m.h_acc), float(m.v_acc)
    reason = _accuracy(h_acc, cfg) or _accuracy(v_acc, cfg)
    if reason is not None:
        return reason
    key = InputKey("camera", (component_id << 8) | int(m.camera_device_id))
    return GeoFix(key, m.lat * 1e-7, m.lon * 1e-7, float(m.alt), h_acc, v_acc)


def adsb_fix(m: Message, source: tuple[int, int], cfg: TrackerConfig) -> GeoFix | str:
    """ADSB_VEHICLE as a fix, or why it is not one (the tracker's own output among them)."""
    icao = int(m.ICAO_address)
    base = cfg.service.adsb_icao_base
    if source == (cfg.service.system_id, cfg.service.component_id):
        return "adsb_own_output"
    if base <= icao < base + OWN_ICAO_SPAN:
        return "adsb_own_output"
    if icao > _MAX_ICAO:
        return "adsb_icao_invalid"
    flags = int(m.flags)
    if not flags & dialect.ADSB_FLAGS_VALID_COORDS:
        return "adsb_coords_not_valid"
    if not flags & dialect.ADSB_FLAGS_VALID_ALTITUDE:
        return "adsb_altitude_not_valid"
    inputs = cfg.inputs
    if m.altitude_type == dialect.ADSB_ALTITUDE_TYPE_GEOMETRIC:
        vertical_sigma_m = inputs.adsb_geometric_altitude_sigma_m
    elif m.altitude_type == dialect.ADSB_ALTITUDE_TYPE_PRESSURE_QNH:
        vertical_sigma_m = inputs.adsb_pressure_altitude_sigma_m
    else:
        return "adsb_altitude_type_unknown"
    if m.tslc > inputs.adsb_max_tslc_s:
        return "adsb_report_stale"
    alt_m = m.altitude * 1e-3  # mm
    reason = _position(m.lat, m.lon, alt_m)
    if reason is not None:
        return reason
    horizontal_var_m2 = inputs.adsb_horizontal_sigma_m**2
    if flags & dialect.ADSB_FLAGS_VALID_VELOCITY:  # tslc's whole seconds: where in the second
        horizontal_var_m2 += (m.hor_velocity * 0.01 * _TSLC_SIGMA_S) ** 2  # cm/s
    return GeoFix(
        InputKey("adsb", icao),
        m.lat * 1e-7,
        m.lon * 1e-7,
        alt_m,
        math.sqrt(horizontal_var_m2),
        vertical_sigma_m,
        age_s=m.tslc + _TSLC_MIDDLE_S,
    )


def _position(lat_e7: int, lon_e7: int, alt_m: float) -> str | None:
    if not (-900_000_000 <= lat_e7 <= 900_000_000 and -1_800_000_000 <= lon_e7 <= 1_800_000_000):
        return "position_out_of_range"
    if not math.isfinite(alt_m):
        return "not_finite"
    if not MIN_TARGET_ALTITUDE_M <= alt_m <= MAX_TARGET_ALTITUDE_M:
        return "altitude_out_of_range"
    return None


def _accuracy(sigma_m: float, cfg: TrackerConfig) -> str | None:
    if math.isnan(sigma_m):
        return "accuracy_unknown"  # the message's own "NAN if unknown"
    if not math.isfinite(sigma_m):
        return "not_finite"
    if sigma_m <= 0.0:
        return "accuracy_not_positive"
    if sigma_m < cfg.inputs.min_accuracy_m:
        return "accuracy_below_limit"
    if sigma_m > cfg.inputs.max_accuracy_m:
        return "accuracy_beyond_limit"
    return None
