"""What the simulated UAV will send: a scenario and a seed turned into timed MAVLink messages.

:func:`plan` is pure (no I/O, no clock): it gives the truth record and the time-ordered
messages; :mod:`sim.uav` sends them (the process behind ``mavtrack sim``).

Clock. Every message carries sim time ``t`` (s since the sim's boot; ``t = 0`` is the start of
the scenario): GLOBAL_POSITION_INT ``time_boot_ms = round(t * 1e3)``, GPS_RAW_INT and
MAVTRACK_TARGET_MEASUREMENT ``time_usec = round(t * 1e6)``, all on that one boot clock. The
standard forms of the readings (``sensor_messages``) keep it: ATTITUDE,
GIMBAL_DEVICE_ATTITUDE_STATUS and DISTANCE_SENSOR ``time_boot_ms``, LANDING_TARGET ``time_usec``
(:mod:`sim.pointing_messages`); ADSB_VEHICLE has no time field and goes out 0.5 s after the time
of the position it carries (:mod:`sim.sensor_messages`).

Frames. The scenario lives in its ENU frame, the tangent plane at ``cfg.origin`` (the observer's
geodetic position at ``t = 0``). What goes on the wire is in the observer's own local level
frame at each instant, as a real UAV would report it:

- ownship position: the observer's scenario-ENU position -> WGS-84 geodetic about the origin;
  lat/lon in degE7 (1e-7 deg is about 1.1 cm north-south, less east-west), heights in mm;
- ownship velocity: the scenario-ENU velocity rotated through ECEF into the ENU at the
  observer's lat/lon, sent north-east-down in cm/s;
- measurement: the target's scenario-ENU position -> ECEF -> ENU about the observer's geodetic
  position, then range, bearing (clockwise from the observer's true north, in (-pi, pi]) and
  elevation (above the observer's local horizontal) with the sensor's Gaussian noise added;
- attitude (the pointing forms): level, yaw the course over ground of the observer's
  velocity in its local ENU (the sim flies no wind).

Twelve kilometres east of the origin these differ from the naive scenario-ENU numbers by
about a tenth of a degree (meridian convergence and the tilt of the vertical), more than the
sensor's noise over a few samples, which is why the conversion is exact (see ``mavtrack.geodesy``).

The scenario's straight lines are straight in the origin's tangent plane, as in the paper,
so a "level" observer is level only at the origin: 12 km east its ellipsoid height has risen
by d^2 / 2R (11 m), it climbs at v d / R (4 cm/s) and its course over ground has turned by
the meridian convergence (89.92 deg for course 90). The wire reports exactly that.

A recorded observer. With ``plan(..., ownship=read_ownship_tlog(path))`` (``mavtrack sim
--ownship-tlog FILE``) the observer flies a real flight's GLOBAL_POSITION_INT track instead of
``[observer]``: the scenario's origin becomes the recording's first fix, the path between fixes
is their cubic Hermite interpolant, resampled to the ownship rate (so the tracker sees a
steady 5 Hz even where the recording has gaps; a gap longer than ``max_ownship_gap_s`` within
the scenario is refused), and everything else is as above (see :mod:`sim.ownship_tlog`).

Heights. The sim has no geoid: the "AMSL" ``alt`` of GLOBAL_POSITION_INT and GPS_RAW_INT is
the WGS-84 ellipsoid height (the same as ``alt_ellipsoid``), which is also what the tracker
assumes when it reads ``alt``. ``relative_alt`` is the height above the origin's height.

GPS. The sim's GPS is exact: it reports the true position and velocity, with no GPS noise.
GPS_RAW_INT says so with the smallest accuracies its fields can carry (``h_acc = v_acc = 1 mm``,
``vel_acc = 1 mm/s``, ``hdg_acc = 1e-5 deg``), a 3D fix, HDOP = VDOP = 1.0 and 12 satellites.
The only errors on the wire are the integer rounding of the fields: 1e-7 deg (~1 cm), 1 mm,
1 cm/s, 0.01 deg of course.

Noise. Run 0 of ``sim.scenario.monte_carlo(cfg, runs, seed)``: the generator
``run_rngs(seed, 1)[0]``, the target's truth velocity noise drawn first (``truth(cfg, rng)``),
then the measurement noise, so the same seed gives the same noise numbers as the Monte Carlo's
first run (the noise-free geometry differs: that one is measured in the scenario's ENU frame).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Final

import numpy as np

from mavtrack.config import ScenarioConfig
from mavtrack.geodesy import ecef_to_enu, enu_rotation, enu_to_ecef, enu_to_geodetic
from mavtrack.mavlink import (
    TARGET_MEASUREMENT,
    MeasurementFlags,
    Message,
    dialect,
    target_measurement,
)

from .ownship_tlog import DEFAULT_MAX_GAP_S, OwnshipRecording
from .pointing_messages import pointing_events
from .scenario import (
    maneuver_intervals_s,
    measurement_times_s,
    observer_mover,
    run_rngs,
    sensor_noise,
    truth,
)
from .sensor import noisy_measurements
from .sensor_messages import SENSOR_MESSAGES, adsb_events, camera_tracking_geo_events
from .truth import Array, Trajectory, fly
from .truth_csv import TruthRecord

__all__ = ["GLOBAL_POSITION_INT", "GPS_RAW_INT", "HEARTBEAT", "UavPlan", "plan"]

GLOBAL_POSITION_INT: Final = "GLOBAL_POSITION_INT"
GPS_RAW_INT: Final = "GPS_RAW_INT"
HEARTBEAT: Final = "HEARTBEAT"

# Order of messages that share one sim time: the ownship fix is known before the measurement
# taken at its instant, so a receiver never has to extrapolate to it; the vehicle's and the
# gimbal's attitude before the angles or range measured in their frames.
_ORDER: Final = {
    GLOBAL_POSITION_INT: 0,
    GPS_RAW_INT: 1,
    "ATTITUDE": 2,  # sim.pointing_messages
    "GIMBAL_DEVICE_ATTITUDE_STATUS": 3,
    TARGET_MEASUREMENT: 4,
    # a reading as a standard message (sim.sensor_messages, sim.pointing_messages)
    "CAMERA_TRACKING_GEO_STATUS": 4,
    "ADSB_VEHICLE": 4,
    "LANDING_TARGET": 4,
    "DISTANCE_SENSOR": 4,
}

_UNKNOWN_UINT16: Final = 65535  # MAVLink's "unknown" for hdg, cog and vel
_INT16_MAX: Final = 32767  # vx, vy, vz are int16 cm/s
_SNAP_TOLERANCE: Final = 1e-9  # a fix this close (relative) to a measurement time is put on it
# The exact GPS's self-reported quality (see the module docstring).
_GPS_H_ACC_MM: Final = 1
_GPS_V_ACC_MM: Final = 1
_GPS_VEL_ACC_MMPS: Final = 1
_GPS_HDG_ACC_DEGE5: Final = 1
_GPS_DOP_X100: Final = 100  # HDOP = VDOP = 1.0
_GPS_SATELLITES: Final = 12


@dataclass(frozen=True)
class UavPlan:
    """What the simulated UAV will send, and the truth it is made from.

    ``events`` are (sim time s, message), sorted by time; at one time GLOBAL_POSITION_INT,
    then GPS_RAW_INT, then ATTITUDE, then GIMBAL_DEVICE_ATTITUDE_STATUS, then the reading
    (MAVTRACK_TARGET_MEASUREMENT or its standard form). ``truth`` holds the scenario-ENU truth
    at the measurement times (what ``write_truth_csv`` writes). ``readings`` are the noisy
    readings (T, 3) at those times, [range m, bearing rad, elevation rad] in the observer's
    local ENU: what every ``sensor_messages`` form carries. HEARTBEATs are not planned: they
    are sent at 1 Hz of wall time by :func:`run_uav`.
    """

    truth: TruthRecord
    events: list[tuple[float, Message]]
    readings: Array

    @property
    def duration_s(self) -> float:
        """Sim time of the last event (0 for an empty plan)."""
        return self.events[-1][0] if self.events else 0.0

    def counts(self) -> dict[str, int]:
        """Planned messages by type."""
        return dict(sorted(Counter(str(m.get_type()) for _, m in self.events).items()))


# -- planning (pure) ----------------------------------------------------------------------


def plan(
    cfg: ScenarioConfig,
    seed: int,
    ownship_rate_hz: float = 5.0,
    target_id: int = 1,
    ownship: OwnshipRecording | None = None,
    max_ownship_gap_s: float = DEFAULT_MAX_GAP_S,
    sensor_messages: str = "mavtrack",
) -> UavPlan:
    """The messages of one simulated flight of ``cfg`` with noise from ``seed``; no I/O.

    With ``ownship`` (a recorded flight, :mod:`sim.ownship_tlog`) the observer flies the
    recording instead of ``cfg.observer``: the scenario's origin becomes the recording's first
    fix (the truth record carries the scenario with that origin), the target starts where the
    scenario puts it relative to the observer at t = 0, and the fixes sent are the recording
    interpolated to the ownship rate. The scenario must fit in the recording, and no gap in it
    longer than ``max_ownship_gap_s`` may fall within the scenario's duration.
    ``sensor_messages`` is how the readings are sent, one of ``SENSOR_MESSAGES``: the
    project's MAVTRACK_TARGET_MEASUREMENT (``mavtrack``), ``camera_tracking_geo`` or ``adsb``
    (:mod:`sim.sensor_messages`), ``landing_target``, ``gimbal_landing_target`` or
    ``gimbal_distance_sensor`` (:mod:`sim.pointing_messages`; the last refuses a reading
    DISTANCE_SENSOR cannot carry).
    """
    if sensor_messages not in SENSOR_MESSAGES:
        raise ValueError(
            f"sensor_messages must be one of {list(SENSOR_MESSAGES)}, got {sensor_messages!r}"
        )
    if not (math.isfinite(ownship_rate_hz) and ownship_rate_hz > 0):
        raise ValueError(f"ownship_rate_hz must be a finite number > 0, got {ownship_rate_hz}")
    if not 0 <= target_id <= 2**32 - 1:
        raise ValueError(f"target_id must fit in uint32, got {target_id}")
    horizontal_limit_mps = _INT16_MAX / 100.0
    if ownship is None and cfg.observer.speed_mps > horizontal_limit_mps:
        raise ValueError(
            f"observer.speed_mps ({cfg.observer.speed_mps}) does not fit GLOBAL_POSITION_INT's "
            f"int16 cm/s velocity (at most {horizontal_limit_mps} m/s)"
        )

    def observer_path(times_s: Array) -> Trajectory:
        if ownship is None:
            return fly(observer_mover(cfg), times_s)
        return ownship.trajectory(times_s, max_ownship_gap_s)

    if ownship is not None:
        cfg = cfg.model_copy(update={"origin": ownship.origin})
    meas_times = measurement_times_s(cfg)
    rng = run_rngs(seed, 1)[0]
    tr = truth(cfg, rng)  # draws the target's velocity noise first, as monte_carlo does
    observer = tr.observer if ownship is None else observer_path(meas_times)
    rel_local = _relative_in_observer_frame(cfg, observer.position_enu_m, tr.target.position_enu_m)
    z = noisy_measurements(rel_local, sensor_noise(cfg), rng)  # then the measurement noise
    record = TruthRecord(
        cfg,
        seed,
        meas_times,
        observer.position_enu_m,
        tr.target.position_enu_m,
        tr.target.velocity_enu_mps,
        maneuver_intervals_s(cfg),  # carried in the truth file: scored without the tlog
    )
    fix_times = _ownship_times_s(cfg.run.duration_s, ownship_rate_hz, meas_times)
    if ownship is not None:
        # the grid's last time may pass the recording's end; the fix before covers the end
        fix_times = fix_times[fix_times <= ownship.span_s]
    if sensor_messages == "mavtrack":
        readings = _measurement_events(cfg, meas_times, z, target_id)
    elif sensor_messages == "camera_tracking_geo":
        sigmas = sensor_noise(cfg).sigmas()
        readings = camera_tracking_geo_events(cfg, meas_times, observer.position_enu_m, z, sigmas)
    elif sensor_messages == "adsb":
        target_vel = _local_velocity(cfg, tr.target.position_enu_m, tr.target.velocity_enu_mps)
        readings = adsb_events(cfg, meas_times, observer.position_enu_m, z, target_vel)
    else:
        own_vel = _local_velocity(cfg, observer.position_enu_m, observer.velocity_enu_mps)
        yaw = np.arctan2(own_vel[:, 0], own_vel[:, 1])  # course over ground: no wind, no slip
        readings = pointing_events(sensor_messages, meas_times, z, yaw)
    events = [*_ownship_events(cfg, observer_path(fix_times)), *readings]
    events.sort(key=lambda e: (e[0], _ORDER[str(e[1].get_type())]))  # stable
    return UavPlan(record, events, z)


def _ownship_times_s(duration_s: float, rate_hz: float, meas_times_s: Array) -> Array:
    """k / rate for k = 0, 1, ... up to the first grid time at or after ``duration_s``.

    A grid time within rounding of a measurement time is replaced by that time exactly, so
    when the rates allow (1 Hz measurements, 5 Hz fixes) each measurement has a fix at its
    own instant rather than one a few ulps away.
    """
    steps = duration_s * rate_hz
    n = math.ceil(steps - _SNAP_TOLERANCE * max(1.0, steps)) + 1
    times: Array = np.arange(n, dtype=np.float64) / rate_hz
    i = np.searchsorted(meas_times_s, times)
    lo = np.clip(i - 1, 0, meas_times_s.size - 1)
    hi = np.clip(i, 0, meas_times_s.size - 1)
    nearest = np.where(
        np.abs(meas_times_s[lo] - times) <= np.abs(meas_times_s[hi] - times),
        meas_times_s[lo],
        meas_times_s[hi],
    )
    close = np.abs(nearest - times) <= _SNAP_TOLERANCE * np.maximum(1.0, np.abs(times))
    snapped: Array = np.where(close, nearest, times)
    return snapped


def _relative_in_observer_frame(
    cfg: ScenarioConfig, observer_enu_m: Array, target_enu_m: Array
) -> Array:
    """Target minus observer (T, 3) in the observer's local ENU at each time.

    scenario ENU -> ECEF (about the origin) -> ENU about the observer's geodetic position.
    """
    o = cfg.origin
    obs = enu_to_geodetic(observer_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    target_ecef = enu_to_ecef(target_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    return ecef_to_enu(target_ecef, obs.lat_deg, obs.lon_deg, obs.alt_m)


def _local_velocity(cfg: ScenarioConfig, position_enu_m: Array, velocity_enu_mps: Array) -> Array:
    """Scenario-ENU velocities (T, 3) in the local ENU at each position (T, 3).

    v_local = R(p) R(origin)^T v: scenario ENU -> ECEF -> the ENU at p's lat/lon. Row vectors:
    (R0^T v)^T = v^T R0.
    """
    o = cfg.origin
    geo = enu_to_geodetic(position_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    vel_ecef = velocity_enu_mps @ enu_rotation(o.latitude_deg, o.longitude_deg)
    local: Array = np.einsum("tij,tj->ti", enu_rotation(geo.lat_deg, geo.lon_deg), vel_ecef)
    return local


def _course_cdeg(east: Array, north: Array) -> Array:
    """Course over ground in cdeg, 0..35999; UINT16_MAX where the ground speed is zero."""
    course = np.round(np.degrees(np.arctan2(east, north)) % 360.0 * 100.0).astype(np.int64)
    return np.where(np.hypot(east, north) > 0.0, course % 36000, _UNKNOWN_UINT16)


def _ownship_events(cfg: ScenarioConfig, own: Trajectory) -> list[tuple[float, Message]]:
    """GLOBAL_POSITION_INT and GPS_RAW_INT at each fix time, from the exact observer path."""
    o = cfg.origin
    times_s = own.times_s
    geo = enu_to_geodetic(own.position_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    vel_local = _local_velocity(cfg, own.position_enu_m, own.velocity_enu_mps)
    east, north, up = vel_local[:, 0], vel_local[:, 1], vel_local[:, 2]
    if vel_local.size and np.abs(vel_local).max() * 100.0 > _INT16_MAX:
        raise ValueError(
            f"the observer's velocity reaches {np.abs(vel_local).max():.1f} m/s on an axis: more "
            f"than GLOBAL_POSITION_INT's int16 cm/s carries ({_INT16_MAX / 100.0} m/s)"
        )
    lat = np.round(geo.lat_deg * 1e7).astype(np.int64).tolist()
    lon = np.round(geo.lon_deg * 1e7).astype(np.int64).tolist()
    alt_mm = np.round(geo.alt_m * 1e3).astype(np.int64).tolist()
    rel_alt_mm = np.round((geo.alt_m - o.altitude_m) * 1e3).astype(np.int64).tolist()
    # NED, cm/s
    vx = np.round(north * 100.0).astype(np.int64).tolist()
    vy = np.round(east * 100.0).astype(np.int64).tolist()
    vz = np.round(-up * 100.0).astype(np.int64).tolist()
    cog = _course_cdeg(east, north).tolist()
    ground_cmps = np.round(np.hypot(east, north) * 100.0).astype(np.int64).tolist()
    boot_ms = np.round(times_s * 1e3).astype(np.int64).tolist()
    usec = np.round(times_s * 1e6).astype(np.int64).tolist()
    events: list[tuple[float, Message]] = []
    for k, t in enumerate(times_s.tolist()):
        events.append(
            (
                t,
                dialect.MAVLink_global_position_int_message(
                    time_boot_ms=boot_ms[k],
                    lat=lat[k],
                    lon=lon[k],
                    alt=alt_mm[k],
                    relative_alt=rel_alt_mm[k],
                    vx=vx[k],
                    vy=vy[k],
                    vz=vz[k],
                    hdg=cog[k],
                ),
            )
        )
        events.append(
            (
                t,
                dialect.MAVLink_gps_raw_int_message(
                    time_usec=usec[k],
                    fix_type=dialect.GPS_FIX_TYPE_3D_FIX,
                    lat=lat[k],
                    lon=lon[k],
                    alt=alt_mm[k],  # "MSL": the ellipsoid height, the sim has no geoid
                    eph=_GPS_DOP_X100,
                    epv=_GPS_DOP_X100,
                    vel=ground_cmps[k],
                    cog=cog[k],
                    satellites_visible=_GPS_SATELLITES,
                    alt_ellipsoid=alt_mm[k],
                    h_acc=_GPS_H_ACC_MM,
                    v_acc=_GPS_V_ACC_MM,
                    vel_acc=_GPS_VEL_ACC_MMPS,
                    hdg_acc=_GPS_HDG_ACC_DEGE5,
                    yaw=0,  # 0: this GPS gives no yaw
                ),
            )
        )
    return events


def _measurement_events(
    cfg: ScenarioConfig, times_s: Array, z: Array, target_id: int
) -> list[tuple[float, Message]]:
    noise = sensor_noise(cfg)
    usec = np.round(times_s * 1e6).astype(np.int64).tolist()
    return [
        (
            t,
            target_measurement(
                time_usec=usec[k],
                target_id=target_id,
                range_m=r,
                bearing_rad=b,
                elevation_rad=e,
                range_sigma_m=noise.range_sigma_m,
                bearing_sigma_rad=noise.bearing_sigma_rad,
                elevation_sigma_rad=noise.elevation_sigma_rad,
                flags=MeasurementFlags.SIMULATED,
            ),
        )
        for k, (t, (r, b, e)) in enumerate(zip(times_s.tolist(), z.tolist(), strict=True))
    ]
