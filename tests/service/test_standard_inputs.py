"""The standard inputs (CAMERA_TRACKING_GEO_STATUS, ADSB_VEHICLE) through the pipeline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtrack import geodesy
from mavtrack.config import InputsConfig, TrackerConfig
from mavtrack.mavlink import Codec, Message, dialect
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.service.standard_inputs import wire_target_id
from mavtrack.service.track_table import InputKey
from tests.service.conftest import ORIGIN, frames, measurement_frame, ownship_frame, target_enu

UAV = Codec(1, 1)  # the autopilot: ownship, and the ADS-B receiver's traffic
CAMERA = Codec(1, 100)  # MAV_COMP_ID_CAMERA
ACTIVE = dialect.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
VALID = dialect.ADSB_FLAGS_VALID_COORDS | dialect.ADSB_FLAGS_VALID_ALTITUDE
H_ACC_M, V_ACC_M = 10.0, 15.0


def truth_geodetic(t: float, offset_enu_m: np.ndarray | None = None) -> tuple[float, ...]:
    enu = target_enu(t) if offset_enu_m is None else target_enu(t) + offset_enu_m
    lat, lon, alt = geodesy.enu_to_geodetic(enu, *ORIGIN)
    return float(lat), float(lon), float(alt)


def noisy_geodetic(t: float, rng: np.random.Generator | None) -> tuple[float, ...]:
    """The truth displaced by the stated accuracy, in the target's local level."""
    lat, lon, alt = truth_geodetic(t)
    if rng is None:
        return lat, lon, alt
    noise_local = rng.standard_normal(3) * [H_ACC_M, H_ACC_M, V_ACC_M]
    ecef = geodesy.enu_to_ecef(noise_local, lat, lon, alt)
    out = geodesy.ecef_to_geodetic(ecef)
    return float(out[0]), float(out[1]), float(out[2])


def camera_msg(t: float, rng: np.random.Generator | None = None, **override: object) -> Message:
    lat, lon, alt = noisy_geodetic(t, rng)
    fields: dict[str, object] = dict(
        tracking_status=ACTIVE,
        lat=round(lat * 1e7),
        lon=round(lon * 1e7),
        alt=alt,
        h_acc=H_ACC_M,
        v_acc=V_ACC_M,
        vel_n=math.nan,
        vel_e=math.nan,
        vel_d=math.nan,
        vel_acc=math.nan,
        dist=math.nan,
        hdg=math.nan,
        hdg_acc=math.nan,
        camera_device_id=0,
    )
    fields.update(override)
    return dialect.MAVLink_camera_tracking_geo_status_message(**fields)  # type: ignore[arg-type]


def adsb_msg(t: float, icao: int, offset_enu_m: np.ndarray | None = None, **override: object):
    """The aircraft's report arriving at ``t``: where it was in the middle of the truncated
    second ``tslc`` says it was last heard in."""
    age_s = 0.5 + float(override.get("tslc", 0))  # type: ignore[arg-type]
    lat, lon, alt = truth_geodetic(t - age_s, offset_enu_m)
    fields: dict[str, object] = dict(
        ICAO_address=icao,
        lat=round(lat * 1e7),
        lon=round(lon * 1e7),
        altitude_type=dialect.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        altitude=round(alt * 1000),
        heading=0,
        hor_velocity=0,
        ver_velocity=0,
        callsign=b"TRAFFIC",
        emitter_type=dialect.ADSB_EMITTER_TYPE_LIGHT,
        tslc=0,
        flags=VALID,
        squawk=1200,
    )
    fields.update(override)
    return dialect.MAVLink_adsb_vehicle_message(**fields)  # type: ignore[arg-type]


def send(p: TrackerPipeline, codec: Codec, msg: Message, now_s: float | None) -> list:
    decisions = [p.handle(f, None, now_s) for f in frames(codec.encode(msg))]
    assert len(decisions) == 1
    return decisions


def fly(p: TrackerPipeline, seconds: int, each_second, late_s: float = 0.0) -> list:
    """Ownship at 5 Hz (receiver clock = vehicle clock); ``each_second(t)`` -> (codec, msg)s
    sent ``late_s`` after the fix at every whole second. Returns their decisions."""
    out = []
    for k in range(seconds * 5 + 1):
        t = k / 5
        for f in frames(ownship_frame(UAV, t)):
            p.handle(f, None, t)
        if k % 5 == 0:
            for codec, msg in each_second(t):
                out += send(p, codec, msg, t + late_s)
    return out


def position_error_m(estimate: Message, t: float) -> np.ndarray:
    lat, lon, alt = truth_geodetic(t)
    return np.asarray(
        geodesy.geodetic_to_enu(
            estimate.lat * 1e-7, estimate.lon * 1e-7, estimate.alt_m, lat, lon, alt
        )
    )


# -- CAMERA_TRACKING_GEO_STATUS --------------------------------------------------------------


def test_a_camera_track_of_a_straight_target_converges_well_below_its_accuracy() -> None:
    p = TrackerPipeline(TrackerConfig())
    rng = np.random.default_rng(7)
    decisions = fly(p, 120, lambda t: [(CAMERA, camera_msg(t, rng))])
    assert all(d.fused for d in decisions), [d.rejection for d in decisions if not d.fused]
    estimates = [
        m for d in decisions for m in d.messages if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"
    ]
    assert len(estimates) == 121
    last = estimates[-1]
    assert last.target_id == 0xFF000000 | 100 << 8  # the camera component's track, on the wire
    assert last.time_usec == 120_000_000  # the newest ownship fix's time: sent as it arrived
    # once converged (the second minute), fixes of 10 m per axis (15 m vertical) average down
    # to about 3 m per axis
    errs = np.array([position_error_m(e, e.time_usec * 1e-6) for e in estimates[60:]])
    rms = np.sqrt((errs**2).mean(axis=0))
    assert np.hypot(rms[0], rms[1]) < 0.5 * H_ACC_M, rms
    assert rms[2] < 0.5 * V_ACC_M, rms
    # h_acc and v_acc read as per-axis sigmas: the NIS (3 degrees of freedom) averages 3
    nis = np.array([e.nis for e in estimates[2:]])
    assert 2.4 < nis.mean() < 3.6, nis.mean()
    assert math.isclose(last.speed_mps, math.hypot(100.0, 250.0), abs_tol=3.0)
    assert sorted(p.vehicles[1].tracks) == [InputKey("camera", 100 << 8)]
    src = p.sources[(1, 100)]
    assert src.received == src.fused == 121 and src.reconciles()


def test_noiseless_camera_fixes_give_the_target_to_the_centimetre() -> None:
    """The geometry: the fix minus the observer interpolated at the fix's time, back to
    geodetic; any error of frame, time or sign shows here."""
    p = TrackerPipeline(TrackerConfig())
    decisions = fly(p, 30, lambda t: [(CAMERA, camera_msg(t))])
    last = decisions[-1].messages[0]
    assert np.linalg.norm(position_error_m(last, 30.0)) < 0.05
    assert math.isclose(last.speed_mps, math.hypot(100.0, 250.0), abs_tol=0.01)


def test_the_camera_fix_is_placed_by_the_receiver_time_since_the_newest_ownship_fix() -> None:
    p = TrackerPipeline(TrackerConfig())
    decisions = fly(p, 3, lambda t: [(CAMERA, camera_msg(t + 0.1))], late_s=0.1)
    assert all(d.fused for d in decisions)
    times = [d.estimates[0].time_usec for d in decisions]
    assert times == [100_000, 1_100_000, 2_100_000, 3_100_000]
    # the truth at 0.1 s after each fix: the fix sits where the target was then
    assert np.linalg.norm(position_error_m(decisions[-1].messages[0], 3.1)[:2]) < 1.0


def test_a_camera_fix_long_after_the_newest_ownship_fix_is_refused_as_stale() -> None:
    p = TrackerPipeline(TrackerConfig())
    decisions = fly(p, 2, lambda t: [(CAMERA, camera_msg(t))], late_s=0.6)  # beyond 0.5 s
    assert [d.rejection for d in decisions] == ["ownship_fix_stale"] * 3
    assert p.track_count == 0
    assert p.sources[(1, 100)].rejected == {"ownship_fix_stale": 3}


@pytest.mark.parametrize(
    ("status", "reason"),
    [
        (dialect.CAMERA_TRACKING_STATUS_FLAGS_IDLE, "camera_tracking_not_active"),
        (dialect.CAMERA_TRACKING_STATUS_FLAGS_ERROR, "camera_tracking_not_active"),
        (ACTIVE | dialect.CAMERA_TRACKING_STATUS_FLAGS_ERROR, "camera_tracking_error"),
        (ACTIVE | dialect.CAMERA_TRACKING_STATUS_FLAGS_COASTING, "camera_tracking_coasting"),
    ],
)
def test_a_camera_not_actively_tracking_is_not_fused_and_is_counted(
    status: int, reason: str
) -> None:
    p = TrackerPipeline(TrackerConfig())
    decisions = fly(p, 4, lambda t: [(CAMERA, camera_msg(t, tracking_status=status))])
    assert [d.rejection for d in decisions] == [reason] * 5
    assert p.track_count == 0 and not any(d.messages for d in decisions)
    src = p.sources[(1, 100)]
    assert src.rejected == {reason: 5} and src.fused == 0 and src.reconciles()


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("h_acc", math.nan, "accuracy_unknown"),
        ("v_acc", math.nan, "accuracy_unknown"),
        ("h_acc", math.inf, "not_finite"),
        ("v_acc", 0.0, "accuracy_not_positive"),
        ("h_acc", -3.0, "accuracy_not_positive"),
        ("h_acc", 1e-4, "accuracy_below_limit"),
        ("v_acc", 1e6, "accuracy_beyond_limit"),
        ("alt", math.nan, "not_finite"),
        ("alt", 3.0e5, "altitude_out_of_range"),
        ("lat", 900_000_001, "position_out_of_range"),
        ("lon", -1_800_000_001, "position_out_of_range"),
    ],
)
def test_camera_values_out_of_bounds_are_refused_by_name(
    field: str, value: float, reason: str
) -> None:
    p = TrackerPipeline(TrackerConfig())
    decisions = fly(p, 2, lambda t: [(CAMERA, camera_msg(t, **{field: value}))])
    assert [d.rejection for d in decisions] == [reason] * 3
    assert p.track_count == 0
    assert p.sources[(1, 100)].reconciles()


def test_a_camera_fix_before_any_ownship_fix_is_refused() -> None:
    p = TrackerPipeline(TrackerConfig())
    (d,) = send(p, CAMERA, camera_msg(0.0), 0.0)
    assert d.rejection == "no_ownship_fix"


def test_two_cameras_and_the_project_message_keep_tracks_apart() -> None:
    """A camera's track key is its own namespace: target id 25600 (= 100 << 8) of the
    project's message is another track."""
    p = TrackerPipeline(TrackerConfig())
    cam2 = Codec(1, 101)

    def each(t: float) -> list:
        return [(CAMERA, camera_msg(t)), (cam2, camera_msg(t))]

    out = []
    for k in range(3 * 5 + 1):
        t = k / 5
        for f in frames(ownship_frame(UAV, t)):
            p.handle(f, None, t)
        if k % 5 == 0:
            for codec, msg in each(t):
                out += send(p, codec, msg, t)
            for f in frames(measurement_frame(UAV, t, None, target_id=100 << 8)):
                out.append(p.handle(f, None, t))
    assert all(d.fused for d in out)
    assert list(p.vehicles[1].tracks) == [
        100 << 8,
        InputKey("camera", 100 << 8),
        InputKey("camera", 101 << 8),
    ]
    ids = {d.estimates[0].target_id for d in out}
    assert ids == {100 << 8, 0xFF006400, 0xFF006500}


def test_a_flood_of_spoofed_icao_addresses_evicts_only_adsb_tracks() -> None:
    """Spoofed ADS-B (a software radio suffices) sending 200 new addresses a second, each
    twice so each becomes a track: the ADS-B key space churns at its bound, the vehicle's
    own sensor's tracks (and the camera's) are never evicted and keep their estimates."""
    from mavtrack.config import TrackLifeConfig

    p = TrackerPipeline(TrackerConfig(track=TrackLifeConfig(max_tracks_per_vehicle=16)))
    own_estimates = 0
    evicted: list[int] = []
    for k in range(10 * 5 + 1):
        t = k / 5
        for f in frames(ownship_frame(UAV, t)):
            p.handle(f, None, t)
        if k % 5:
            continue
        for icao in range(200 * k, 200 * k + 200):
            for _ in range(2):
                msg = adsb_msg(t, 0x100000 + icao, np.array([icao % 97, 0.0, 0.0]))
                (f,) = frames(UAV.encode(msg))
                events = p.handle(f, None, t).events
                evicted += [e.target_id for e in events if e.kind == "track_evicted"]
        for target_id in (1, 2):
            for f in frames(measurement_frame(UAV, t, None, target_id=target_id)):
                d = p.handle(f, None, t)
                assert d.fused, d.rejection
                own_estimates += len(d.estimates)
        assert send(p, CAMERA, camera_msg(t), t)[0].fused
    tracks = p.vehicles[1].tracks
    assert 1 in tracks and 2 in tracks and InputKey("camera", 100 << 8) in tracks
    assert sum(isinstance(k, InputKey) and k.kind == "adsb" for k in tracks) == 16
    assert len(tracks) == 16 + 3
    assert own_estimates == 2 * 11
    # thousands evicted (and a second's worth lost by age), every one of them ADS-B
    assert p.lifecycle["tracks_evicted"] > 10 * 190
    assert evicted and all(0xFE000000 <= i < 0xFF000000 for i in evicted)


def test_the_project_message_may_not_use_the_standard_inputs_wire_ids() -> None:
    p = TrackerPipeline(TrackerConfig())
    for f in frames(ownship_frame(UAV, 0.0)):
        p.handle(f, None, 0.0)
    (f,) = frames(measurement_frame(UAV, 0.0, None, target_id=0xFE000001))
    assert p.handle(f, None, 0.0).rejection == "target_id_reserved"


# -- ADSB_VEHICLE ----------------------------------------------------------------------------


def test_two_icao_addresses_make_two_tracks() -> None:
    p = TrackerPipeline(TrackerConfig())
    other = np.array([-2000.0, 500.0, 300.0])

    def each(t: float) -> list:
        return [(UAV, adsb_msg(t, 0x40621D)), (UAV, adsb_msg(t, 0xC0FFEE, other))]

    decisions = fly(p, 30, each)
    # a tslc of 0 stands for 0.5 s before it arrived: at t = 0, before the first ownship fix
    assert [d.rejection for d in decisions[:2]] == ["ownship_before_history"] * 2
    decisions = decisions[2:]
    assert all(d.fused for d in decisions), {d.rejection for d in decisions}
    assert list(p.vehicles[1].tracks) == [InputKey("adsb", 0x40621D), InputKey("adsb", 0xC0FFEE)]
    ests = [d.estimates[0] for d in decisions]
    assert {e.target_id for e in ests} == {0xFE40621D, 0xFEC0FFEE}
    # each track follows its own aircraft (noiseless reports: to well under a metre)
    last_a = next(
        d.messages[0] for d in reversed(decisions) if d.estimates[0].target_id == 0xFE40621D
    )
    assert last_a.time_usec == 29_500_000
    assert np.linalg.norm(position_error_m(last_a, 29.5)) < 0.5
    last_b = next(
        d.messages[0] for d in reversed(decisions) if d.estimates[0].target_id == 0xFEC0FFEE
    )
    lat, lon, alt = truth_geodetic(29.5, other)
    err_b = geodesy.geodetic_to_enu(
        last_b.lat * 1e-7, last_b.lon * 1e-7, last_b.alt_m, lat, lon, alt
    )
    assert np.linalg.norm(np.asarray(err_b)) < 0.5
    src = p.sources[(1, 1)]
    assert src.received == 151 + 62 and src.fused == 151 + 60
    assert src.rejected == {"ownship_before_history": 2} and src.reconciles()


@pytest.mark.parametrize(
    ("override", "reason"),
    [
        ({"flags": dialect.ADSB_FLAGS_VALID_ALTITUDE}, "adsb_coords_not_valid"),
        ({"flags": dialect.ADSB_FLAGS_VALID_COORDS}, "adsb_altitude_not_valid"),
        ({"flags": 0}, "adsb_coords_not_valid"),
        ({"altitude_type": 7}, "adsb_altitude_type_unknown"),
        ({"tslc": 4}, "adsb_report_stale"),
        ({"lat": 2_000_000_000}, "position_out_of_range"),
        ({"altitude": -5_000_000}, "altitude_out_of_range"),
        ({"ICAO_address": 0x1000000}, "adsb_icao_invalid"),
    ],
)
def test_adsb_without_valid_fields_is_refused_by_name(override: dict, reason: str) -> None:
    p = TrackerPipeline(TrackerConfig())
    decisions = fly(p, 2, lambda t: [(UAV, adsb_msg(t, 0x40621D, **override))])
    assert [d.rejection for d in decisions] == [reason] * 3
    assert p.track_count == 0
    src = p.sources[(1, 1)]
    assert src.rejected == {reason: 3} and src.reconciles()


def test_adsb_accuracy_follows_the_altitude_type_and_the_tslc_rounding() -> None:
    """R: NACp 8 per axis, plus the reported speed over tslc's unknown part of a second;
    vertical GVA 2 (geometric) or the altimetry bound (pressure)."""
    from mavtrack.service.standard_inputs import adsb_fix

    cfg = TrackerConfig()
    geo = adsb_fix(adsb_msg(0.0, 0x40621D), (1, 1), cfg)
    baro = adsb_fix(
        adsb_msg(
            0.0,
            0x40621D,
            altitude_type=dialect.ADSB_ALTITUDE_TYPE_PRESSURE_QNH,
            hor_velocity=20000,
            tslc=2,
            flags=VALID | dialect.ADSB_FLAGS_VALID_VELOCITY,
        ),
        (1, 1),
        cfg,
    )
    assert not isinstance(geo, str) and not isinstance(baro, str)
    assert (geo.horizontal_sigma_m, geo.vertical_sigma_m, geo.age_s) == (37.8, 23.0, 0.5)
    # 200 m/s over 1/sqrt(12) s is 57.7 m, added in quadrature
    assert math.isclose(baro.horizontal_sigma_m, math.hypot(37.8, 200.0 / math.sqrt(12.0)))
    assert (baro.vertical_sigma_m, baro.age_s) == (61.0, 2.5)


def test_the_trackers_own_adsb_output_fed_back_makes_no_track() -> None:
    """A loop: everything the tracker sends comes back to its input, as its own (system,
    component) and re-sent by another component (the ICAO block gives it away)."""
    cfg = TrackerConfig()
    p = TrackerPipeline(cfg)
    tracker = Codec(cfg.service.system_id, cfg.service.component_id)
    rng = np.random.default_rng(3)
    sent: list[Message] = []
    decisions = []
    for k in range(20 * 5 + 1):
        t = k / 5
        for f in frames(ownship_frame(UAV, t)):
            p.handle(f, None, t)
        if k % 5 == 0:
            d1 = send(p, CAMERA, camera_msg(t, rng), t)
            d2 = send(p, UAV, adsb_msg(t, 0x40621D, np.array([500.0, 0.0, 0.0])), t)
            decisions += d1 + d2
            for back in sent:  # the previous second's output, back in
                decisions += send(p, tracker, back, t)
                if back.get_type() == "ADSB_VEHICLE":
                    decisions += send(p, UAV, back, t)  # relayed as if it were traffic
            sent = [m for d in d1 + d2 for m in d.messages]
    assert sorted(p.vehicles[1].tracks, key=str) == [
        InputKey("adsb", 0x40621D),
        InputKey("camera", 100 << 8),
    ]
    # fed back: the camera track's twins of t = 0..19 s and the ADS-B track's of 1..19 s (its
    # first report, 0.5 s before the first ownship fix, was refused)
    own = p.sources[(cfg.service.system_id, cfg.service.component_id)]
    assert own.rejected == {"adsb_own_output": 20 + 19}
    assert own.ignored == {"MAVTRACK_TRACK_ESTIMATE": 20 + 19} and own.fused == 0
    uav = p.sources[(1, 1)]
    assert uav.rejected == {"adsb_own_output": 20 + 19, "ownship_before_history": 1}
    icao_base = cfg.service.adsb_icao_base
    adsb_out = [m for d in decisions for m in d.messages if m.get_type() == "ADSB_VEHICLE"]
    assert {m.ICAO_address for m in adsb_out} == {icao_base + 0x6400, icao_base + 0x621D}
    for s in p.sources.values():
        assert s.reconciles()
    totals = p.totals()
    assert totals["received"] == totals["fused"] + totals["rejected"] + totals["ignored"]


def test_the_own_icao_block_is_what_the_tracker_sends() -> None:
    """Whatever the target id, the ADSB_VEHICLE twin's address is in the block refused as
    input: base + id modulo 65,536."""
    from mavtrack.service.estimates import OWN_ICAO_SPAN

    cfg = TrackerConfig()
    p = TrackerPipeline(cfg)
    for f in frames(ownship_frame(UAV, 0.0)):
        p.handle(f, None, 0.0)
    for target_id in (0, 1, 0xFFFF, 0x10000, 0xFDFFFFFF):
        (f,) = frames(measurement_frame(UAV, 0.0, None, target_id=target_id))
        (_est, twin) = p.handle(f, None, 0.0).messages
        assert (
            cfg.service.adsb_icao_base
            <= twin.ICAO_address
            < cfg.service.adsb_icao_base + OWN_ICAO_SPAN
        )
        (back,) = frames(Codec(1, 1).encode(twin))
        assert p.handle(back, None, 0.0).rejection == "adsb_own_output"
    assert wire_target_id(InputKey("adsb", 0xABCDEF)) == 0xFEABCDEF


def test_inputs_config_bounds() -> None:
    with pytest.raises(ValueError, match="min_accuracy_m"):
        InputsConfig(min_accuracy_m=5.0, max_accuracy_m=1.0)
    with pytest.raises(ValueError, match="adsb_horizontal_sigma_m"):
        InputsConfig(adsb_horizontal_sigma_m=1e5)
    with pytest.raises(ValueError):
        InputsConfig(unknown=1)  # type: ignore[call-arg]


def test_a_flood_of_fusing_components_does_not_fold_the_autopilots_counters() -> None:
    """Cameras from 40 components of the vehicle, all fused, in a table of 8 sources: the
    autopilot (the vehicle's ownship source) keeps its own entry throughout."""
    from mavtrack.config import ServiceConfig

    p = TrackerPipeline(TrackerConfig(service=ServiceConfig(max_sources=8)))
    for k in range(5 * 5 + 1):
        t = k / 5
        for f in frames(ownship_frame(UAV, t)):
            assert p.handle(f, None, t).fused
        if k % 5 == 0:
            for comp in range(100, 140):
                assert send(p, Codec(1, comp), camera_msg(t), t)[0].fused
    table = p.counters()["sources"]
    assert table["1/1"]["received"] == table["1/1"]["fused"] == 26  # every fix, its own
    assert table["1/1"]["fused_by"] == {"GLOBAL_POSITION_INT": 26}
    for entry in table.values():  # each input its own count, and they add up
        assert sum(entry["fused_by"].values()) == entry["fused"]
    assert table["other"]["fused_by"] == {"CAMERA_TRACKING_GEO_STATUS": table["other"]["fused"]}
    assert len(table) == 8 + 1 and table["other"]["fused"] > 0  # the rest folded, counted
    assert sum(s["received"] for s in table.values()) == 26 + 6 * 40
