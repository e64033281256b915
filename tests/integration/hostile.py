"""Hostile MAVLink 2 traffic for issue #11 ("no input may crash, blind or bloat the tracker or
its station"): what a real link can carry besides the UAV's own clean stream.

Everything here but :class:`Stranger` and :func:`send_datagrams` is pure: no sockets, no clock
(and no randomness but the generators passed in). The builders take a
:class:`~mavtrack.mavlink.Codec` (whose ids and sequence numbers the frames carry) or recorded
raw frames, and return datagrams (``bytes``), one frame each unless :func:`pack` puts many in
one. :class:`Stranger` sends them from its own UDP socket (its own port), in bounded numbers.

The geometry of the small synthetic UAV (:func:`fix`, :func:`measurement`) is the one of
``tests/service/conftest.py``: an observer flying east at 20 m/s from ``ORIGIN``, a target some
8 km away; times are seconds on the UAV's boot clock. Recorded frames (the simulated UAV's, read
back from its tlog or taken off the wire) are re-stamped, moved or copied by
:func:`restamp`, :func:`stale_copies`, :func:`hours_ahead`, :func:`gps_jump` and
:func:`other_component_fix`. The standard inputs' builders (:func:`adsb_vehicle`,
:func:`camera_geo_status`, :func:`gimbal_status`, :func:`ground_rangefinder`,
:func:`landing_target`, :func:`attitude`) make valid frames of each, placed about a target
(:func:`target_geodetic` of a recorded fix and measurement, :func:`about`).
"""

from __future__ import annotations

import math
import random
import socket
import time
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, Final

import numpy as np

from mavtrack import geodesy
from mavtrack.mavlink import Codec, Message, dialect, target_measurement, track_estimate
from mavtrack.mavlink.covariance import covariance_to_upper_triangle

OWNSHIP: Final = "GLOBAL_POSITION_INT"
MEASUREMENT: Final = "MAVTRACK_TARGET_MEASUREMENT"
ESTIMATE: Final = "MAVTRACK_TRACK_ESTIMATE"
ORIGIN: Final = (-35.363261, 149.165230, 1000.0)  # ArduPilot SITL's home, as the scenarios
FLT_MAX: Final = 3.4028234663852886e38  # the largest float32, "3.4028235e38"
UINT32_WRAP_MS: Final = 2**32  # GLOBAL_POSITION_INT.time_boot_ms wraps here (49.7 days)
MAX_DATAGRAM: Final = 65_507  # the largest UDP payload over IPv4
HOUR_MS: Final = 3_600_000
EARTH_RADIUS_M: Final = 6_371_000.0
SEND_LIMIT: Final = 250_000  # datagrams one Stranger may send in all (a bounded flood)

# Item 1: finite but huge measurement values; each overrides the fields of a clean measurement.
EXTREMES: Final[dict[str, dict[str, Any]]] = {  # field name -> value (floats)
    "range_1e22": {"range_m": 1e22},
    "range_flt_max": {"range_m": FLT_MAX},
    "sigma_1e30": {"range_sigma_m": 1e30, "bearing_sigma_rad": 1e30, "elevation_sigma_rad": 1e30},
}
SIGMAS: Final = (10.0, math.radians(0.33), math.radians(0.33))  # range m, bearing and elevation rad


# -- reading frames back -------------------------------------------------------------------------


def decode_one(raw: bytes) -> Message | None:
    """The message of a datagram holding one good frame (signed or not), else None."""
    frames = Codec(0, 0).decode(raw).frames
    return frames[0].message if len(frames) == 1 else None


def time_s_of(raw: bytes) -> float | None:
    """A frame's time on its sender's boot clock: GLOBAL_POSITION_INT's ``time_boot_ms``,
    ``time_usec`` of the others that carry one; None for a frame without a time."""
    m = decode_one(raw)
    if m is None:
        return None
    if m.get_type() == OWNSHIP:
        return float(m.time_boot_ms) * 1e-3
    usec = getattr(m, "time_usec", None)
    return None if usec is None else float(usec) * 1e-6


def name_of(raw: bytes) -> str | None:
    m = decode_one(raw)
    return None if m is None else str(m.get_type())


def ids_of(raw: bytes) -> tuple[int, int] | None:
    m = decode_one(raw)
    return None if m is None else (int(m.get_srcSystem()), int(m.get_srcComponent()))


# -- the synthetic UAV ---------------------------------------------------------------------------


def observer_enu(t: float) -> np.ndarray:
    return np.array([20.0 * t, 0.0, 0.0])


def target_enu(t: float) -> np.ndarray:
    return np.array([3000.0 + 100.0 * t, 8000.0 - 250.0 * t, 200.0])


def fix_message(t: float, *, time_boot_ms: int | None = None, north_m: float = 0.0) -> Message:
    """The synthetic UAV's GLOBAL_POSITION_INT at ``t`` (moved ``north_m`` if asked); its
    ``time_boot_ms`` is ``round(t * 1000)`` unless given (mod 2^32, as the field wraps)."""
    lat, lon, alt = geodesy.enu_to_geodetic(observer_enu(t), *ORIGIN)
    rot = geodesy.enu_rotation(lat, lon) @ geodesy.enu_rotation(*ORIGIN[:2]).T
    v_local = rot @ np.array([20.0, 0.0, 0.0])  # east 20 m/s in the origin's frame, at the UAV
    ms = round(t * 1000) if time_boot_ms is None else time_boot_ms
    return dialect.MAVLink_global_position_int_message(
        time_boot_ms=ms % UINT32_WRAP_MS,
        lat=round((float(lat) + math.degrees(north_m / EARTH_RADIUS_M)) * 1e7),
        lon=round(float(lon) * 1e7),
        alt=round(float(alt) * 1000),
        relative_alt=0,
        vx=round(float(v_local[1]) * 100),
        vy=round(float(v_local[0]) * 100),
        vz=round(-float(v_local[2]) * 100),
        hdg=9000,
    )


def fix(codec: Codec, t: float, **kw: Any) -> bytes:
    """One datagram: :func:`fix_message` encoded by ``codec``."""
    return codec.encode(fix_message(t, **kw))


def measurement_message(
    t: float,
    target_id: int = 1,
    rng: np.random.Generator | None = None,
    *,
    time_usec: int | None = None,
    **override: float,
) -> Message:
    """The synthetic sensor's measurement of the target at ``t`` (noise from ``rng``, if any),
    in the observer's own level frame; ``override`` replaces any field (item 1's extremes)."""
    lat, lon, alt = geodesy.enu_to_geodetic(observer_enu(t), *ORIGIN)
    ecef = geodesy.enu_to_ecef(target_enu(t), *ORIGIN)
    rel = geodesy.ecef_to_enu(ecef, lat, lon, alt)
    z = np.array(
        [
            np.linalg.norm(rel),
            np.arctan2(rel[0], rel[1]),
            np.arctan2(rel[2], np.hypot(rel[0], rel[1])),
        ]
    )
    if rng is not None:
        z = z + rng.standard_normal(3) * np.array(SIGMAS)
    fields: dict[str, float] = {
        "range_m": float(z[0]),
        "bearing_rad": float(z[1]),
        "elevation_rad": float(z[2]),
        "range_sigma_m": SIGMAS[0],
        "bearing_sigma_rad": SIGMAS[1],
        "elevation_sigma_rad": SIGMAS[2],
    }
    fields.update(override)
    return target_measurement(
        time_usec=round(t * 1e6) if time_usec is None else time_usec,
        target_id=target_id,
        **fields,  # type: ignore[arg-type]
    )


def measurement(codec: Codec, t: float, target_id: int = 1, **kw: Any) -> bytes:
    return codec.encode(measurement_message(t, target_id, **kw))


def uav_stream(
    codec: Codec,
    duration_s: float,
    *,
    start_s: float = 0.0,
    boot_s: float = 0.0,
    target_id: int = 1,
    fix_hz: int = 5,
    rng: np.random.Generator | None = None,
) -> list[tuple[float, bytes]]:
    """The synthetic UAV for ``duration_s`` from ``start_s``: (t, datagram), in order, fixes at
    ``fix_hz`` and a measurement each whole second (after its fix). ``boot_s`` is added to every
    time on the wire: ``time_boot_ms`` wraps at 2^32 ms, ``time_usec`` does not (item 5 puts
    ``boot_s`` just before the wrap)."""
    out: list[tuple[float, bytes]] = []
    steps = round(duration_s * fix_hz)
    first = round(start_s * fix_hz)
    for k in range(first, first + steps + 1):
        t = k / fix_hz
        wire_ms = round((boot_s + t) * 1000)
        out.append((t, codec.encode(fix_message(t, time_boot_ms=wire_ms))))
        if k % fix_hz == 0:
            usec = round((boot_s + t) * 1e6)
            out.append((t, measurement(codec, t, target_id, rng=rng, time_usec=usec)))
    return out


# -- item 1: extreme values --------------------------------------------------------------------


def extreme_measurements(
    codec: Codec, t: float, target_ids: Sequence[int], kinds: Iterable[str] = tuple(EXTREMES)
) -> list[bytes]:
    """For each kind of :data:`EXTREMES` and each target id, a measurement at ``t`` whose other
    fields are clean (the synthetic geometry)."""
    return [
        codec.encode(measurement_message(t, tid, **EXTREMES[kind]))
        for kind in kinds
        for tid in target_ids
    ]


def extreme_copy(raw_measurement: bytes, kind: str, *, dt_s: float = 0.0) -> bytes:
    """A recorded measurement (of the real target) with one of :data:`EXTREMES` put in, moved
    by ``dt_s`` in time (so that it is not a duplicate of the real one)."""
    return restamp(raw_measurement, dt_ms=round(dt_s * 1000), **EXTREMES[kind])


# -- re-stamping recorded frames: items 2, 3, 4 ------------------------------------------------


def _fields(m: Message) -> dict[str, Any]:
    return {name: getattr(m, name) for name in m.get_fieldnames()}


def restamp(
    raw: bytes,
    *,
    dt_ms: int = 0,
    north_m: float = 0.0,
    codec: Codec | None = None,
    **override: Any,
) -> bytes:
    """A recorded GLOBAL_POSITION_INT or measurement re-encoded: its time moved by ``dt_ms``
    (``time_boot_ms`` mod 2^32), a fix moved ``north_m``, any field overridden. Encoded by
    ``codec`` if given, else by a new codec with the frame's own ids (sequence 0)."""
    m = decode_one(raw)
    if m is None:
        raise ValueError("not one good frame")
    fields = _fields(m)
    name = m.get_type()
    if name == OWNSHIP:
        fields["time_boot_ms"] = (int(fields["time_boot_ms"]) + dt_ms) % UINT32_WRAP_MS
        lat = fields["lat"] * 1e-7 + math.degrees(north_m / EARTH_RADIUS_M)
        fields["lat"] = round(max(-90.0, min(90.0, lat)) * 1e7)
    elif "time_usec" in fields:
        fields["time_usec"] = int(fields["time_usec"]) + dt_ms * 1000
    fields.update(override)
    cls = type(m)
    codec = codec or Codec(int(m.get_srcSystem()), int(m.get_srcComponent()))
    return codec.encode(cls(**fields))


def stale_copies(
    recorded: Sequence[bytes], now_s: float, *, min_age_s: float, count: int, every: int = 1
) -> list[bytes]:
    """Byte-for-byte copies of recorded GLOBAL_POSITION_INT frames at least ``min_age_s``
    older than ``now_s`` (item 2), at most ``count``, every ``every``-th of them, oldest first.
    """
    old = [
        r for r in recorded if name_of(r) == OWNSHIP and (time_s_of(r) or 0.0) <= now_s - min_age_s
    ]
    return old[::every][:count]


def hours_ahead(raw_fix: bytes, hours: float = 3.0, **kw: Any) -> bytes:
    """A recorded fix stamped ``hours`` ahead (one glitched GLOBAL_POSITION_INT, item 3)."""
    return restamp(raw_fix, dt_ms=round(hours * HOUR_MS), **kw)


def gps_jump(raw_fix: bytes, north_m: float, **kw: Any) -> bytes:
    """A recorded fix moved ``north_m`` with its own time: what a GPS jump sends (item 3)."""
    return restamp(raw_fix, north_m=north_m, **kw)


def other_component_fix(
    raw_fix: bytes, codec: Codec, boot_offset_ms: int, *, north_m: float = 0.0
) -> bytes:
    """The same position reported by another component of the same system (``codec``'s ids,
    e.g. 1/2 or 1/154) on its own boot clock, ``boot_offset_ms`` apart from the UAV's (item 4).
    """
    return restamp(raw_fix, dt_ms=boot_offset_ms, north_m=north_m, codec=codec)


def wrap_boot_s(before_wrap_s: float) -> float:
    """The boot time (s) at which ``time_boot_ms`` wraps ``before_wrap_s`` into a stream."""
    return UINT32_WRAP_MS / 1000 - before_wrap_s


# -- item 6: fresh target ids, many frames per datagram ---------------------------------------


def fresh_target_measurements(
    codec: Codec, t: float, first_id: int, count: int, *, time_usec: int | None = None
) -> list[bytes]:
    """``count`` measurements at ``t``, each of a target id never seen (``first_id`` on), with
    the synthetic geometry (valid values: each starts a track)."""
    template = measurement_message(t, first_id, time_usec=time_usec)
    fields = _fields(template)
    out = []
    for tid in range(first_id, first_id + count):
        fields["target_id"] = tid % 2**32
        out.append(codec.encode(type(template)(**fields)))
    return out


def fresh_copies(raw_measurement: bytes, first_id: int, count: int, codec: Codec) -> list[bytes]:
    """A recorded measurement copied under ``count`` fresh target ids (its time, its values)."""
    m = decode_one(raw_measurement)
    if m is None or m.get_type() != MEASUREMENT:
        raise ValueError("not a measurement")
    fields = _fields(m)
    out = []
    for tid in range(first_id, first_id + count):
        fields["target_id"] = tid % 2**32
        out.append(codec.encode(type(m)(**fields)))
    return out


def pack(frames: Iterable[bytes], max_bytes: int = MAX_DATAGRAM) -> list[bytes]:
    """Frames concatenated into as few datagrams as fit ``max_bytes`` each, in order."""
    out: list[bytes] = []
    cur = bytearray()
    for f in frames:
        if len(f) > max_bytes:
            raise ValueError(f"a frame of {len(f)} bytes does not fit {max_bytes}")
        if len(cur) + len(f) > max_bytes:
            out.append(bytes(cur))
            cur = bytearray()
        cur += f
    if cur:
        out.append(bytes(cur))
    return out


# -- the standard inputs (common.xml): fresh track keys in every key space ---------------------

ADSB_VALID: Final = dialect.ADSB_FLAGS_VALID_COORDS | dialect.ADSB_FLAGS_VALID_ALTITUDE
GRID_M: Final = 20.0  # the floods' positions about the target: a grid this far apart,
GRID_N: Final = 21  # this many a side (within +-200 m)
NAN: Final = math.nan

Geodetic = tuple[float, float, float]  # lat deg, lon deg, alt m


def target_geodetic(raw_fix: bytes, raw_measurement: bytes) -> Geodetic:
    """Where a recorded measurement puts its target: from the fix's position (the observer),
    the range along the bearing (clockwise from north) and elevation in its own level frame."""
    f, m = decode_one(raw_fix), decode_one(raw_measurement)
    if f is None or m is None or f.get_type() != OWNSHIP or m.get_type() != MEASUREMENT:
        raise ValueError("not a fix and a measurement")
    ce = math.cos(m.elevation_rad)
    rel = m.range_m * np.array(
        [ce * math.sin(m.bearing_rad), ce * math.cos(m.bearing_rad), math.sin(m.elevation_rad)]
    )
    lat, lon, alt = geodesy.enu_to_geodetic(rel, f.lat * 1e-7, f.lon * 1e-7, f.alt * 1e-3)
    return float(lat), float(lon), float(alt)


def about(where: Geodetic, k: int) -> Geodetic:
    """The ``k``-th point (mod GRID_N^2) of a level grid about ``where`` (a small offset: flat)."""
    east = (k % GRID_N - GRID_N // 2) * GRID_M
    north = (k // GRID_N % GRID_N - GRID_N // 2) * GRID_M
    lat, lon, alt = where
    dlat = math.degrees(north / EARTH_RADIUS_M)
    dlon = math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat))))
    return lat + dlat, lon + dlon, alt


def adsb_vehicle(codec: Codec, icao: int, where: Geodetic, **override: Any) -> bytes:
    """An ADSB_VEHICLE of aircraft ``icao`` at ``where``, heard just now (tslc 0), with valid
    coordinates and geometric altitude: a fix the tracker fuses (one track per address)."""
    lat, lon, alt = where
    fields: dict[str, Any] = dict(
        ICAO_address=icao,
        lat=round(lat * 1e7),
        lon=round(lon * 1e7),
        altitude_type=dialect.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        altitude=round(alt * 1000),
        heading=0,
        hor_velocity=0,
        ver_velocity=0,
        callsign=b"FLOOD",
        emitter_type=dialect.ADSB_EMITTER_TYPE_LIGHT,
        tslc=0,
        flags=ADSB_VALID,
        squawk=1200,
    )
    fields.update(override)
    return codec.encode(dialect.MAVLink_adsb_vehicle_message(**fields))


def camera_geo_status(codec: Codec, device_id: int, where: Geodetic, **override: Any) -> bytes:
    """A CAMERA_TRACKING_GEO_STATUS of camera ``device_id`` of ``codec``'s component, ACTIVE,
    tracking ``where`` to 10 m (15 m vertically): one track per (component, device id)."""
    lat, lon, alt = where
    fields: dict[str, Any] = dict(
        tracking_status=dialect.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
        lat=round(lat * 1e7),
        lon=round(lon * 1e7),
        alt=alt,
        h_acc=10.0,
        v_acc=15.0,
        vel_n=NAN,
        vel_e=NAN,
        vel_d=NAN,
        vel_acc=NAN,
        dist=NAN,
        hdg=NAN,
        hdg_acc=NAN,
        camera_device_id=device_id,
    )
    fields.update(override)
    return codec.encode(dialect.MAVLink_camera_tracking_geo_status_message(**fields))


def gimbal_status(codec: Codec, device_id: int, time_boot_ms: int, **override: Any) -> bytes:
    """A GIMBAL_DEVICE_ATTITUDE_STATUS of gimbal ``device_id``: level, yaw north in the earth
    frame (a valid attitude the tracker keeps, needing no ATTITUDE)."""
    fields: dict[str, Any] = dict(
        target_system=0,
        target_component=0,
        time_boot_ms=time_boot_ms % UINT32_WRAP_MS,
        flags=dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME,
        q=[1.0, 0.0, 0.0, 0.0],
        angular_velocity_x=NAN,
        angular_velocity_y=NAN,
        angular_velocity_z=NAN,
        failure_flags=0,
        delta_yaw=NAN,
        delta_yaw_velocity=NAN,
        gimbal_device_id=device_id,
    )
    fields.update(override)
    return codec.encode(dialect.MAVLink_gimbal_device_attitude_status_message(**fields))


def ground_rangefinder(codec: Codec, time_boot_ms: int, sensor_id: int = 0) -> bytes:
    """A DISTANCE_SENSOR looking down (ArduPilot's first rangefinder): not the gimbal's."""
    return codec.encode(
        dialect.MAVLink_distance_sensor_message(
            time_boot_ms=time_boot_ms % UINT32_WRAP_MS,
            min_distance=20,
            max_distance=60_000,
            current_distance=30_000,
            type=dialect.MAV_DISTANCE_SENSOR_LASER,
            id=sensor_id,
            orientation=dialect.MAV_SENSOR_ROTATION_PITCH_270,
            covariance=255,
            horizontal_fov=0.0,
            vertical_fov=0.0,
            quaternion=[0.0, 0.0, 0.0, 0.0],
            signal_quality=0,
        )
    )


def landing_target(codec: Codec, target_num: int, distance_m: float = 300.0) -> bytes:
    """A LANDING_TARGET of ``target_num``: angles 0 (the image centre) and a distance, from a
    companion's clock (``time_usec`` unused): one track per (component, target_num) once the
    vehicle's ATTITUDE turns the body camera's line of sight; without one, refused."""
    return codec.encode(
        dialect.MAVLink_landing_target_message(
            time_usec=123,
            target_num=target_num,
            frame=dialect.MAV_FRAME_BODY_FRD,
            angle_x=0.0,
            angle_y=0.0,
            distance=distance_m,
            size_x=0.0,
            size_y=0.0,
            x=0.0,
            y=0.0,
            z=0.0,
            q=[1.0, 0.0, 0.0, 0.0],
            type=dialect.LANDING_TARGET_TYPE_VISION_OTHER,
            position_valid=0,
        )
    )


def attitude(codec: Codec, time_boot_ms: int, yaw_rad: float = math.pi / 2) -> bytes:
    """The autopilot's ATTITUDE at ``time_boot_ms`` (its boot clock): level, heading ``yaw_rad``."""
    return codec.encode(
        dialect.MAVLink_attitude_message(
            time_boot_ms=time_boot_ms % UINT32_WRAP_MS,
            roll=0.0,
            pitch=0.0,
            yaw=yaw_rad,
            rollspeed=0.0,
            pitchspeed=0.0,
            yawspeed=0.0,
        )
    )


# -- item 7: forged ids -------------------------------------------------------------------------


def all_ids() -> Iterator[tuple[int, int]]:
    """Every (system id, component id): 65,536 of them."""
    for s in range(256):
        for c in range(256):
            yield s, c


def heartbeat_message(mav_type: int = dialect.MAV_TYPE_GCS) -> Message:
    return dialect.MAVLink_heartbeat_message(
        type=mav_type,
        autopilot=dialect.MAV_AUTOPILOT_INVALID,
        base_mode=0,
        custom_mode=0,
        system_status=dialect.MAV_STATE_ACTIVE,
        mavlink_version=3,
    )


def forged_heartbeats(ids: Iterable[tuple[int, int]]) -> list[bytes]:
    """One valid HEARTBEAT from each (system, component) of ``ids``."""
    msg = heartbeat_message()
    return [Codec(s, c).encode(msg) for s, c in ids]


# -- item 8: forged estimates for the station --------------------------------------------------

_FORGED_COVARIANCE: Final = covariance_to_upper_triangle(np.eye(6))


def forged_estimate(
    codec: Codec,
    time_usec: int,
    target_id: int,
    lat_deg: float = ORIGIN[0],
    lon_deg: float = ORIGIN[1],
    *,
    alt_m: float = 1000.0,
    speed_mps: float = 999.0,
    update_count: int = 999_999,
) -> bytes:
    """A MAVTRACK_TRACK_ESTIMATE nobody's tracker made (``update_count`` 999,999 says so), with
    ``codec``'s ids (the tracker's own 1/191, to forge it)."""
    return codec.encode(
        track_estimate(
            time_usec=time_usec,
            target_id=target_id,
            lat=round(lat_deg * 1e7),
            lon=round(lon_deg * 1e7),
            alt_m=alt_m,
            vel_east_mps=speed_mps,
            vel_north_mps=0.0,
            vel_up_mps=0.0,
            speed_mps=speed_mps,
            course_rad=math.pi / 2,
            covariance=_FORGED_COVARIANCE,
            maneuver=False,
            nis=1.0,
            window_statistic=1.0,
            status=1,
            update_count=update_count,
        )
    )


def forged_estimates_ahead(
    codec: Codec, times_usec: Iterable[int], target_id: int = 1, **kw: Any
) -> list[bytes]:
    """A forged estimate of ``target_id`` at each of ``times_usec`` (the grid of the real
    measurement times), to arrive before the real ones."""
    return [forged_estimate(codec, t, target_id, **kw) for t in times_usec]


def forged_target_ids(
    codec: Codec, time_usec: int, first_id: int, count: int, **kw: Any
) -> list[bytes]:
    """One forged estimate for each of ``count`` target ids from ``first_id``."""
    return [
        forged_estimate(codec, time_usec, tid, **kw) for tid in range(first_id, first_id + count)
    ]


# -- item 9: junk ---------------------------------------------------------------------------------


def junk(rng: random.Random, count: int, size: int = 64) -> list[bytes]:
    """``count`` datagrams of random bytes (``size`` each) that hold no MAVLink frame: the
    magic bytes 0xFD and 0xFE are left out, so every byte is junk to a decoder."""
    allowed = [b for b in range(256) if b not in (0xFD, 0xFE)]
    return [bytes(rng.choice(allowed) for _ in range(size)) for _ in range(count)]


# -- sending ------------------------------------------------------------------------------------


class Stranger:
    """A sender on its own UDP socket (its own port on 127.0.0.1), bounded in what it sends.

    ``send`` paces at ``rate_per_s`` when given; every datagram sent is counted per destination
    port (``sent``), and :meth:`replies` drains what others sent back to this socket (the
    HEARTBEATs of a ``udpin`` that answers its last sender).
    """

    def __init__(self, limit: int = SEND_LIMIT, host: str = "127.0.0.1") -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 1024 * 1024)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
        self.host = host
        self.port: int = self.sock.getsockname()[1]
        self.limit = limit
        self.sent: dict[int, int] = {}

    @property
    def total_sent(self) -> int:
        return sum(self.sent.values())

    def send(self, datagrams: Sequence[bytes], port: int, rate_per_s: float | None = None) -> int:
        """Send each datagram to ``port``, in order; the number sent. Refuses to pass ``limit``
        in all (ValueError) rather than flood without bound."""
        if self.total_sent + len(datagrams) > self.limit:
            raise ValueError(f"{len(datagrams)} more datagrams would pass the limit {self.limit}")
        start = time.monotonic()
        for i, data in enumerate(datagrams):
            if rate_per_s is not None:
                ahead = start + i / rate_per_s - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
            self.sock.sendto(data, (self.host, port))
            self.sent[port] = self.sent.get(port, 0) + 1
        return len(datagrams)

    def replies(self, max_count: int = 100_000) -> list[bytes]:
        """What arrived on this socket so far (non-blocking, at most ``max_count``)."""
        out: list[bytes] = []
        self.sock.setblocking(False)
        try:
            while len(out) < max_count:
                try:
                    out.append(self.sock.recv(65_536))
                except BlockingIOError:
                    break
        finally:
            self.sock.setblocking(True)
        return out

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> Stranger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def send_datagrams(datagrams: Sequence[bytes], port: int, rate_per_s: float | None = None) -> int:
    """Send ``datagrams`` to 127.0.0.1:``port`` from a socket of their own; the number sent."""
    with Stranger(limit=len(datagrams)) as s:
        return s.send(datagrams, port, rate_per_s)
