"""The vehicle's pointing sensors through the pipeline: ATTITUDE, GIMBAL_DEVICE_ATTITUDE_STATUS
with DISTANCE_SENSOR, LANDING_TARGET in its forms; each refusal named and counted.

Lines of sight are made here with rotation matrices written out (tests/test_attitude.py's
``dcm``), not with the tracker's quaternion code, from a target 300-400 m from the observer:
within DISTANCE_SENSOR's uint16 cm and below the vehicle, where a downward camera sees it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np
import pytest

from mavtrack import geodesy
from mavtrack.config import InputsConfig, TrackerConfig
from mavtrack.mavlink import Codec, Message, dialect
from mavtrack.service.pipeline import TrackerPipeline
from tests.service.conftest import ORIGIN, frames, observer_enu, ownship_frame
from tests.test_attitude import dcm

UAV = Codec(1, 1)  # the autopilot: ownship, ATTITUDE, its mount's gimbal status, rangefinder
GIMBAL_DEV = Codec(1, 154)  # MAV_COMP_ID_GIMBAL: a gimbal device with its own clock
COMPANION = Codec(1, 191)  # a companion computer's LANDING_TARGET
ROLL, PITCH, YAW = 0.05, -0.03, 1.2  # the vehicle's attitude throughout
RANGEFINDER = 3
NAN = math.nan


def target_enu(t: float) -> np.ndarray:
    return observer_enu(t) + np.array([150.0 + 2.0 * t, 200.0 - 1.0 * t, -300.0])


def line_of_sight(t: float) -> tuple[np.ndarray, float]:
    """The unit line of sight (the observer's own NED) and the range, at ``t``."""
    lat, lon, alt = geodesy.enu_to_geodetic(observer_enu(t), *ORIGIN)
    rel = geodesy.ecef_to_enu(geodesy.enu_to_ecef(target_enu(t), *ORIGIN), lat, lon, alt)
    ned = np.array([rel[1], rel[0], -rel[2]])
    r = float(np.linalg.norm(ned))
    return ned / r, r


def pointing_euler(u_ned: np.ndarray) -> tuple[float, float]:
    """(pitch, yaw) that put a gimbal's x axis along ``u_ned``."""
    return math.atan2(-u_ned[2], math.hypot(u_ned[0], u_ned[1])), math.atan2(u_ned[1], u_ned[0])


def quat_of(m: np.ndarray) -> list[float]:
    """A rotation matrix as (w, x, y, z) (Shepperd's method, the w branch suffices here)."""
    w = 0.5 * math.sqrt(1.0 + m[0, 0] + m[1, 1] + m[2, 2])
    return [
        w,
        (m[2, 1] - m[1, 2]) / (4 * w),
        (m[0, 2] - m[2, 0]) / (4 * w),
        (m[1, 0] - m[0, 1]) / (4 * w),
    ]


def attitude(t: float, **override: float) -> Message:
    f = dict(time_boot_ms=round(t * 1000), roll=ROLL, pitch=PITCH, yaw=YAW)
    f |= dict(rollspeed=0.0, pitchspeed=0.0, yawspeed=0.0) | override
    return dialect.MAVLink_attitude_message(**f)  # type: ignore[arg-type]


def gimbal(t: float, frame: str = "earth", delta_yaw: float = NAN, **override: object) -> Message:
    u, _ = line_of_sight(t)
    pitch, yaw = pointing_euler(u)
    flags = dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME
    if frame == "vehicle":  # the gimbal's yaw relative to the vehicle's heading
        yaw -= YAW
        flags = dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
    f: dict[str, object] = dict(
        target_system=0,
        target_component=0,
        time_boot_ms=round(t * 1000),
        flags=flags,
        q=quat_of(dcm(0.0, pitch, yaw)),
        angular_velocity_x=NAN,
        angular_velocity_y=NAN,
        angular_velocity_z=NAN,
        failure_flags=0,
        delta_yaw=delta_yaw,
        delta_yaw_velocity=NAN,
        gimbal_device_id=1,
    )
    f.update(override)
    return dialect.MAVLink_gimbal_device_attitude_status_message(**f)  # type: ignore[arg-type]


def distance(t: float, **override: object) -> Message:
    _, r = line_of_sight(t)
    f: dict[str, object] = dict(
        time_boot_ms=round(t * 1000),
        min_distance=20,
        max_distance=60000,
        current_distance=round(r * 100),
        type=dialect.MAV_DISTANCE_SENSOR_LASER,
        id=RANGEFINDER,
        orientation=dialect.MAV_SENSOR_ROTATION_CUSTOM,
        covariance=255,
        horizontal_fov=0.0,
        vertical_fov=0.0,
        quaternion=[0.0, 0.0, 0.0, 0.0],
        signal_quality=0,
    )
    f.update(override)
    return dialect.MAVLink_distance_sensor_message(**f)  # type: ignore[arg-type]


def landing(t: float, form: str = "body_angles", **override: object) -> Message:
    u, r = line_of_sight(t)
    f: dict[str, object] = dict(
        time_usec=123,  # a companion's clock: not the vehicle's, and not used
        target_num=2,
        frame=dialect.MAV_FRAME_BODY_FRD,
        angle_x=0.0,
        angle_y=0.0,
        distance=r,
        size_x=0.0,
        size_y=0.0,
        x=0.0,
        y=0.0,
        z=0.0,
        q=[1.0, 0.0, 0.0, 0.0],
        type=dialect.LANDING_TARGET_TYPE_VISION_OTHER,
        position_valid=0,
    )
    if form == "body_angles":  # ArduPilot's: a camera looking down, (-tan ay, tan ax, 1)
        b = dcm(ROLL, PITCH, YAW).T @ u
        f |= dict(angle_x=math.atan(b[1] / b[2]), angle_y=math.atan(-b[0] / b[2]))
    elif form == "gimbal_angles":  # about a gimbal pointed 2 deg off in yaw, 1 deg in pitch
        pitch, yaw = pointing_euler(u)
        g = dcm(0.0, pitch + 0.0175, yaw - 0.035).T @ u
        f |= dict(angle_x=math.atan(g[1] / g[0]), angle_y=math.atan(g[2] / g[0]))
    elif form == "body_position":
        x, y, z = dcm(ROLL, PITCH, YAW).T @ u * r
        f |= dict(position_valid=1, x=x, y=y, z=z)
    elif form == "ned_position":
        x, y, z = u * r
        f |= dict(position_valid=1, frame=dialect.MAV_FRAME_LOCAL_OFFSET_NED, x=x, y=y, z=z)
    f.update(override)
    return dialect.MAVLink_landing_target_message(**f)  # type: ignore[arg-type]


def pipeline(**inputs: object) -> TrackerPipeline:
    cfg = TrackerConfig(inputs=InputsConfig(gimbal_rangefinder_id=RANGEFINDER, **inputs))  # type: ignore[arg-type]
    return TrackerPipeline(cfg)


Each = Callable[[float], Iterable[tuple[Codec, Message]]]


def fly(p: TrackerPipeline, seconds: int, each_second: Each) -> list:
    """Ownship and ATTITUDE at 5 Hz (receiver clock = vehicle clock); ``each_second(t)``'s
    messages after the fix at every whole second. Returns their decisions, in order."""
    out = []
    for k in range(seconds * 5 + 1):
        t = k / 5
        for f in frames(ownship_frame(UAV, t)) + frames(UAV.encode(attitude(t))):
            d = p.handle(f, None, t)
            assert d.fused, d.rejection
        if k % 5 == 0:
            for codec, msg in each_second(t):
                (f,) = frames(codec.encode(msg))
                out.append(p.handle(f, None, t))
    return out


def final_error_m(decisions: list, t: float) -> float:
    est = [m for d in decisions for m in d.messages if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"]
    e = est[-1]
    assert e.time_usec == round(t * 1e6)
    truth = geodesy.enu_to_geodetic(target_enu(t), *ORIGIN)
    return float(
        np.linalg.norm(geodesy.geodetic_to_enu(e.lat * 1e-7, e.lon * 1e-7, e.alt_m, *truth))
    )


def last_id(decisions: list) -> int:
    est = [m for d in decisions for m in d.messages if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"]
    return int(est[-1].target_id)


# -- a gimbal with its rangefinder -----------------------------------------------------------


@pytest.mark.parametrize(
    "codec, comp, frame, delta_yaw",
    [
        (UAV, 1, "earth", NAN),
        (UAV, 1, "vehicle", YAW),  # delta_yaw: the vehicle's heading, sent with it
        (UAV, 1, "vehicle", NAN),  # no delta_yaw: ATTITUDE's yaw at its time
        (GIMBAL_DEV, 154, "earth", NAN),  # its own clock: placed by the receiver's
    ],
)
def test_a_gimbal_with_its_rangefinder_tracks_the_target(codec, comp, frame, delta_yaw) -> None:
    p = pipeline()
    ds = fly(p, 20, lambda t: [(codec, gimbal(t, frame, delta_yaw)), (UAV, distance(t))])
    assert all(d.fused for d in ds), {d.rejection for d in ds}
    # noise-free readings, 1 cm ranges and float32 attitudes: the track is the target
    assert final_error_m(ds, 20.0) < 0.05
    assert last_id(ds) == 0xFF010000 | comp << 8 | 1


def test_a_range_between_two_gimbal_samples_takes_the_attitude_between() -> None:
    """The gimbal at 5 Hz, slewing 0.1 rad a step; the range half-way between two samples."""
    p = pipeline()
    for k in range(6):
        for f in frames(ownship_frame(UAV, k / 5)) + frames(UAV.encode(attitude(k / 5))):
            p.handle(f, None, k / 5)
    pitch, yaw = pointing_euler(line_of_sight(0.5)[0])
    for t, dyaw in ((0.4, -0.05), (0.6, 0.05)):
        q = quat_of(dcm(0.0, pitch, yaw + dyaw))
        (f,) = frames(UAV.encode(gimbal(t, q=q)))
        assert p.handle(f, None, 1.0).fused
    (f,) = frames(UAV.encode(distance(0.5)))
    d = p.handle(f, None, 1.0)
    assert d.fused, d.rejection
    # a first measurement's estimate is where it puts the target: the range along the
    # boresight interpolated half-way, which is the line of sight at 0.5 s
    assert final_error_m([d], 0.5) < 0.05


# -- LANDING_TARGET --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "form, camera",
    [
        ("body_angles", "body"),
        ("body_position", "body"),
        ("ned_position", "body"),
        ("gimbal_angles", "gimbal"),
    ],
)
def test_landing_target_in_each_form_tracks_the_target(form, camera) -> None:
    p = pipeline(landing_target_camera=camera)

    def each(t: float) -> list[tuple[Codec, Message]]:
        out = [(COMPANION, landing(t, form))]
        if camera == "gimbal":  # the gimbal that LANDING_TARGET's angles are about
            pitch, yaw = pointing_euler(line_of_sight(t)[0])
            q = quat_of(dcm(0.0, pitch + 0.0175, yaw - 0.035))
            out.insert(0, (UAV, gimbal(t, q=q)))
        return out

    ds = fly(p, 20, each)
    assert all(d.fused for d in ds), {d.rejection for d in ds}
    assert final_error_m(ds, 20.0) < 0.05
    assert last_id(ds) == 0xFF020000 | 191 << 8 | 2


# -- refusals, each named ----------------------------------------------------------------------


def refusal(p: TrackerPipeline, codec: Codec, msg: Message, t: float = 2.0) -> str | None:
    (f,) = frames(codec.encode(msg))
    d = p.handle(f, None, t)
    return d.rejection or d.ignored


def flown(seconds: int = 2, **inputs: object) -> TrackerPipeline:
    p = pipeline(**inputs)
    fly(p, seconds, lambda t: [])
    return p


@pytest.mark.parametrize(
    "codec, msg, reason",
    [
        (
            UAV,
            gimbal(2.0, failure_flags=dialect.GIMBAL_DEVICE_ERROR_FLAGS_MOTOR_ERROR),
            "gimbal_failure",
        ),
        (
            UAV,
            gimbal(
                2.0,
                flags=dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME
                | dialect.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME,
            ),
            "gimbal_frame_ambiguous",
        ),
        (UAV, gimbal(2.0, q=[0.0, 0.0, 0.0, 0.0]), "quaternion_invalid"),
        (UAV, gimbal(2.0, q=[NAN, 0.0, 0.0, 1.0]), "quaternion_invalid"),
        (UAV, gimbal(2.0, "vehicle", math.inf), "attitude_out_of_range"),
        (UAV, gimbal(2.0, time_boot_ms=9_000), "time_in_future"),
        (UAV, distance(2.0), "no_gimbal_attitude"),
        (UAV, distance(2.0, current_distance=0), "range_out_of_sensor_limits"),
        (UAV, distance(2.0, current_distance=65535), "range_out_of_sensor_limits"),
        (UAV, distance(2.0, current_distance=10), "range_out_of_sensor_limits"),
        (UAV, distance(2.0, id=0), "distance_sensor_not_on_gimbal"),
        (UAV, attitude(2.0, roll=NAN), "not_finite"),
        (UAV, attitude(2.0, pitch=2.0), "attitude_out_of_range"),
        (GIMBAL_DEV, attitude(2.0), "attitude_other_component"),
        (COMPANION, landing(2.0, distance=0.0), "landing_target_no_distance"),
        (COMPANION, landing(2.0, distance=NAN), "not_finite"),
        (COMPANION, landing(2.0, angle_x=1.5708), "angle_out_of_range"),
        (
            COMPANION,
            landing(2.0, "ned_position", frame=dialect.MAV_FRAME_LOCAL_NED),
            "landing_target_frame_unsupported",
        ),
        (COMPANION, landing(2.0, "ned_position", x=0.0, y=0.0, z=0.0), "range_not_positive"),
        (COMPANION, landing(2.0, "ned_position", x=NAN), "not_finite"),
        (COMPANION, landing(2.0, "ned_position", x=2e7), "range_beyond_limit"),
    ],
)
def test_each_refusal_is_named(codec: Codec, msg: Message, reason: str) -> None:
    p = flown()
    assert refusal(p, codec, msg) == reason
    for src in p.sources.values():
        assert src.reconciles()


def test_without_an_ownship_fix_nothing_is_placed_in_time() -> None:
    p = pipeline()
    assert refusal(p, UAV, attitude(0.0)) == "no_ownship_fix"
    assert refusal(p, COMPANION, landing(0.0)) == "no_ownship_fix"


def test_a_body_camera_without_attitude_and_a_stale_gimbal_are_refused() -> None:
    p = pipeline()
    for k in range(11):  # ownship only: no ATTITUDE
        (f,) = frames(ownship_frame(UAV, k / 5))
        p.handle(f, None, k / 5)
    assert refusal(p, COMPANION, landing(2.0)) == "vehicle_no_attitude"
    assert refusal(p, COMPANION, landing(2.0, "ned_position")) is None  # needs no attitude
    assert refusal(p, UAV, gimbal(2.0, "vehicle")) == "vehicle_no_attitude"
    assert refusal(p, UAV, gimbal(1.0)) is None
    assert refusal(p, UAV, distance(1.5)) == "gimbal_attitude_stale"  # 0.5 s after it


def test_two_gimbals_at_once_are_ambiguous_until_one_is_named() -> None:
    two = Codec(1, 155)  # two gimbal devices, neither the autopilot's report of its mount
    for named, expect in ((None, "gimbal_ambiguous"), (154, None)):
        p = flown(gimbal_component_id=named)
        assert refusal(p, two, gimbal(2.0)) == (None if named is None else "gimbal_not_configured")
        assert refusal(p, GIMBAL_DEV, gimbal(2.0)) is None
        assert refusal(p, UAV, distance(2.0)) == expect


def test_a_flood_of_gimbal_ids_is_bounded_and_the_vehicle_still_tracks() -> None:
    """A stranger inside the vehicle's system id cycling every gimbal_device_id and
    component: the gimbals kept stay at the bound, the newest one heard still serves."""
    p = flown(max_gimbals_per_vehicle=8)
    for comp in range(100, 140):
        codec = Codec(1, comp)
        for dev in range(0, 256, 16):
            refusal(p, codec, gimbal(2.0, gimbal_device_id=dev))
    pointing = p.vehicles[1].pointing
    assert len(pointing.gimbals) == 8 and pointing.gimbals_dropped == 40 * 16 - 8
    assert p.counters()["gimbals_dropped"] == 40 * 16 - 8
    # with the gimbal named, the others are not kept: the flood between its samples is
    # ignored (counted) and cannot push it out
    p2 = flown(max_gimbals_per_vehicle=8, gimbal_component_id=1, gimbal_device_id=1)
    assert refusal(p2, UAV, gimbal(2.0)) is None
    for comp in range(100, 140):
        assert refusal(p2, Codec(1, comp), gimbal(2.0)) == "gimbal_not_configured"
    assert len(p2.vehicles[1].pointing.gimbals) == 1
    assert refusal(p2, UAV, distance(2.0)) is None


def test_a_rangefinder_sigma_is_its_covariance_when_it_states_one() -> None:
    from mavtrack.service.pointing_inputs import rangefinder_range

    inputs = InputsConfig(gimbal_rangefinder_id=RANGEFINDER, rangefinder_sigma_m=2.5)
    for cov, sigma in ((16, 0.04), (255, 2.5), (0, 2.5), (1, 0.01)):
        got = rangefinder_range(distance(1.0, covariance=cov), inputs)
        assert not isinstance(got, str) and got is not None
        assert math.isclose(got.sigma_m, sigma) and math.isclose(
            got.value_m, round(line_of_sight(1.0)[1], 2)
        )
    assert rangefinder_range(distance(1.0, id=0), inputs) is None


def test_a_target_straight_below_a_level_vehicle_tracks() -> None:
    """Precision landing's commonest case: angles 0 under a level vehicle, and a gimbal
    pitched straight down: the bearing is undefined there (found diverging every second)."""
    level = dict(roll=0.0, pitch=0.0)
    for which in ("landing", "gimbal"):
        p = pipeline()
        out = []
        for k in range(10 * 5 + 1):
            t = k / 5
            fix = frames(ownship_frame(UAV, t)) + frames(UAV.encode(attitude(t, **level)))
            for f in fix:
                assert p.handle(f, None, t).fused
            if k % 5:
                continue
            if which == "landing":
                msgs = [(COMPANION, landing(t, angle_x=0.0, angle_y=0.0, distance=50.0))]
            else:
                down = quat_of(dcm(0.0, -math.pi / 2, 0.0))
                msgs = [(UAV, gimbal(t, q=down)), (UAV, distance(t, current_distance=5000))]
            for codec, msg in msgs:
                (f,) = frames(codec.encode(msg))
                out.append(p.handle(f, None, t))
        assert all(d.fused for d in out), {d.rejection for d in out}
        below = observer_enu(10.0) + np.array([0.0, 0.0, -50.0])
        est = [m for d in out for m in d.messages if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"]
        got = geodesy.geodetic_to_enu(
            est[-1].lat * 1e-7, est[-1].lon * 1e-7, est[-1].alt_m, *ORIGIN
        )
        assert np.linalg.norm(np.asarray(got) - below) < 0.5  # the observer moves 20 m/s


def test_gimbal_limits_are_not_failures_and_the_autopilots_mount_is_preferred() -> None:
    p = flown()
    at_limit = (
        dialect.GIMBAL_DEVICE_ERROR_FLAGS_AT_YAW_LIMIT
        | dialect.GIMBAL_DEVICE_ERROR_FLAGS_NO_MANAGER
    )
    assert refusal(p, UAV, gimbal(2.0, failure_flags=at_limit)) is None
    # the gimbal device itself and the autopilot's report of it: the autopilot's is taken
    assert refusal(p, GIMBAL_DEV, gimbal(2.0, gimbal_device_id=0)) is None
    assert refusal(p, UAV, distance(2.0)) is None


def test_tiny_ranges_are_refused_and_a_restart_forgets_the_attitudes() -> None:
    p = flown()
    tiny = landing(2.0, "ned_position", x=1e-20, y=0.0, z=1e-20)
    assert refusal(p, COMPANION, tiny) == "range_below_limit"
    assert refusal(p, COMPANION, landing(2.0, distance=1e-38)) == "range_below_limit"


def test_a_sender_restart_forgets_its_attitudes() -> None:
    p = flown(70)  # up 70 s, then it reboots: its boot clock from 0 again
    assert len(p.vehicles[1].pointing.body) > 0
    kinds = []
    for k in range(12 * 5):  # the new timeline holds for confirm_s (10 s) before it counts
        for f in frames(ownship_frame(UAV, k / 5)):
            kinds += [e.kind for e in p.handle(f, None, 70.2 + k / 5).events]
    assert "sender_restart" in kinds
    assert len(p.vehicles[1].pointing.body) == 0  # its old attitudes went with its tracks
