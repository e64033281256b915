"""Synthetic UAV traffic for the service and replay figures: real MAVLink 2 frames, made ahead.

One UAV (system 1, component 1) flies east at 20 m/s from ``ORIGIN``; ``targets`` targets fly
straight lines around it. Every round (``round_s`` of the UAV's clock) it sends one
GLOBAL_POSITION_INT and then one MAVTRACK_TARGET_MEASUREMENT per target at that same instant,
so no measurement needs its ownship extrapolated, and every track is measured every round (none
coasts). Measurements are exact (noise-free) in the UAV's own level frame, through WGS-84
ECEF, as ``sim.uav_plan`` makes them: the filter sees a consistent, well-behaved world and only the
cost of the work is measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtrack import geodesy
from mavtrack.mavlink import Codec, dialect, target_measurement
from mavtrack.sim.sensor import measure_truth

ORIGIN = (-35.363261, 149.165230, 1000.0)  # ArduPilot SITL's home, as config/ uses
OBSERVER_VEL_ENU_MPS = np.array([20.0, 0.0, 0.0])
SIGMAS = (10.0, float(np.radians(0.33)), float(np.radians(0.33)))
UAV = (1, 1)  # system, component
MEASUREMENT_ID = dialect.MAVLINK_MSG_ID_MAVTRACK_TARGET_MEASUREMENT
ESTIMATE_ID = dialect.MAVLINK_MSG_ID_MAVTRACK_TRACK_ESTIMATE


@dataclass(frozen=True)
class Traffic:
    """Encoded frames in send order; ``measurement[i]`` says whether frame i is a measurement,
    ``keys[i]`` its (target id, time_usec), which its estimate carries ((-1, -1) for a fix)."""

    frames: list[bytes]
    measurement: list[bool]
    keys: list[tuple[int, int]]

    @property
    def measurements(self) -> int:
        return sum(self.measurement)


def observer_enu_m(t_s: np.ndarray) -> np.ndarray:
    out: np.ndarray = t_s[..., None] * OBSERVER_VEL_ENU_MPS
    return out


def target_enu_m(t_s: np.ndarray, targets: int) -> np.ndarray:
    """(T, M, 3): target k starts 3-8 km out in its own direction and flies at 150-250 m/s."""
    k = np.arange(targets)
    angle = 2.0 * np.pi * k / max(targets, 1)
    start = np.stack(
        [
            (3000.0 + 40.0 * k) * np.sin(angle),
            (8000.0 - 30.0 * k) * np.cos(angle),
            200.0 + 5.0 * k,
        ],
        axis=-1,
    )
    course = angle + 2.0
    speed = 150.0 + (k % 11) * 10.0
    vel = np.stack([speed * np.sin(course), speed * np.cos(course), np.zeros(targets)], axis=-1)
    out: np.ndarray = start + t_s[:, None, None] * vel
    return out


def make_traffic(
    targets: int, rounds: int, round_s: float = 0.2, start_s: float = 1.0, target_base: int = 1
) -> Traffic:
    """``rounds`` rounds of one ownship fix and ``targets`` measurements."""
    if targets < 1 or rounds < 1:
        raise ValueError(f"need targets >= 1 and rounds >= 1, got {targets}, {rounds}")
    codec = Codec(*UAV)
    t = start_s + np.arange(rounds) * round_s
    obs = observer_enu_m(t)
    lat, lon, alt = geodesy.enu_to_geodetic(obs, *ORIGIN)
    tgt_ecef = geodesy.enu_to_ecef(target_enu_m(t, targets), *ORIGIN)
    rel = geodesy.ecef_to_enu(tgt_ecef, lat[:, None], lon[:, None], alt[:, None])  # (T, M, 3)
    rng, brg, elev = np.moveaxis(measure_truth(rel), -1, 0)
    # ownship velocity in its own NED: the scenario's east, turned into the observer's frame
    rot = geodesy.enu_rotation(lat, lon) @ geodesy.enu_rotation(*ORIGIN[:2]).T
    v_local = rot @ OBSERVER_VEL_ENU_MPS
    frames: list[bytes] = []
    is_meas: list[bool] = []
    keys: list[tuple[int, int]] = []
    lat_e7 = np.round(lat * 1e7).astype(np.int64).tolist()
    lon_e7 = np.round(lon * 1e7).astype(np.int64).tolist()
    alt_mm = np.round(alt * 1e3).astype(np.int64).tolist()
    ned_cm = np.round(np.stack([v_local[:, 1], v_local[:, 0], -v_local[:, 2]], -1) * 100)
    ned = ned_cm.astype(np.int64).tolist()
    rng_l, brg_l, elev_l = rng.tolist(), brg.tolist(), elev.tolist()
    for i, ti in enumerate(t.tolist()):
        fix = dialect.MAVLink_global_position_int_message(
            time_boot_ms=round(ti * 1000),
            lat=lat_e7[i],
            lon=lon_e7[i],
            alt=alt_mm[i],
            relative_alt=alt_mm[i] - round(ORIGIN[2] * 1000),
            vx=ned[i][0],
            vy=ned[i][1],
            vz=ned[i][2],
            hdg=9000,
        )
        frames.append(codec.encode(fix))
        is_meas.append(False)
        keys.append((-1, -1))
        usec = round(ti * 1e6)
        for k in range(targets):
            m = target_measurement(
                time_usec=usec,
                target_id=target_base + k,
                range_m=rng_l[i][k],
                bearing_rad=brg_l[i][k],
                elevation_rad=elev_l[i][k],
                range_sigma_m=SIGMAS[0],
                bearing_sigma_rad=SIGMAS[1],
                elevation_sigma_rad=SIGMAS[2],
            )
            frames.append(codec.encode(m))
            is_meas.append(True)
            keys.append((target_base + k, usec))
    return Traffic(frames, is_meas, keys)


def message_id(frame: bytes) -> int:
    """The message id of a raw MAVLink 2 frame (bytes 7-9, little-endian); -1 if not MAVLink 2."""
    if len(frame) < 10 or frame[0] != 0xFD:
        return -1
    return frame[7] | frame[8] << 8 | frame[9] << 16
