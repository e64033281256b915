"""The simulated UAV's plan: what it sends, in which frame, in which order, with which noise."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig, TrackerConfig
from mavtrack.frames import LocalFrame
from mavtrack.geodesy import enu_to_geodetic, prime_vertical_radius_m
from mavtrack.mavlink import (
    MAVLINK2_MAGIC,
    TARGET_MEASUREMENT,
    Codec,
    MeasurementFlags,
    Message,
    dialect,
)
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.sim.scenario import monte_carlo
from mavtrack.sim.sensor import measure_truth
from mavtrack.sim.truth import Array
from mavtrack.sim.uav import heartbeat
from mavtrack.sim.uav_plan import GLOBAL_POSITION_INT, GPS_RAW_INT, UavPlan, plan
from tests.conftest import without_maneuver

ORDER = {GLOBAL_POSITION_INT: 0, GPS_RAW_INT: 1, TARGET_MEASUREMENT: 2}


def of_type(p: UavPlan, name: str) -> list[tuple[float, Message]]:
    return [(t, m) for t, m in p.events if m.get_type() == name]


def measured(p: UavPlan) -> Array:
    """[range_m, bearing_rad, elevation_rad] of every measurement, in time order."""
    return np.array(
        [[m.range_m, m.bearing_rad, m.elevation_rad] for _, m in of_type(p, TARGET_MEASUREMENT)]
    )


def noiseless(cfg: ScenarioConfig) -> ScenarioConfig:
    """The scenario with a sensor so good its noise is far below any tolerance used here."""
    tiny = {"range_sigma_m": 1e-12, "bearing_sigma_deg": 1e-12, "elevation_sigma_deg": 1e-12}
    return cfg.model_copy(update={"sensor": cfg.sensor.model_copy(update=tiny)})


def shortened(cfg: ScenarioConfig, duration_s: float, **run: float) -> ScenarioConfig:
    target = cfg.target.model_copy(update={"maneuver": None})
    return cfg.model_copy(
        update={
            "run": cfg.run.model_copy(update={"duration_s": duration_s, **run}),
            "target": target,
        }
    )


def observer_frame_geometry(cfg: ScenarioConfig, p: UavPlan) -> Array:
    """Noise-free measurements computed another way: the tracker's own LocalFrame rotation of
    the scenario-ENU difference vector into the observer's local ENU (no ECEF translation)."""
    o = cfg.origin
    frame = LocalFrame(o.latitude_deg, o.longitude_deg, o.altitude_m)
    rel = p.truth.target_enu_m - p.truth.observer_enu_m
    local = []
    for obs, r in zip(p.truth.observer_enu_m, rel, strict=True):
        lat, lon, _ = frame.to_geodetic(obs)
        local.append(frame.rotation_to_local(lat, lon) @ r)
    return measure_truth(np.array(local))


def wrap(angle_rad: Array) -> Array:
    wrapped: Array = np.pi - np.mod(np.pi - angle_rad, 2.0 * np.pi)
    return wrapped


# -- order and counts -----------------------------------------------------------------------


def test_counts_for_scenario2(scenario2: ScenarioConfig) -> None:
    p = plan(scenario2, seed=1)
    assert p.counts() == {GLOBAL_POSITION_INT: 3001, GPS_RAW_INT: 3001, TARGET_MEASUREMENT: 601}
    assert len(p.events) == 3001 * 2 + 601
    assert p.duration_s == 600.0
    assert p.truth.times_s.shape == (601,) and p.truth.target_enu_m.shape == (601, 3)


def test_events_sorted_ownship_first_at_equal_times(scenario2: ScenarioConfig) -> None:
    p = plan(scenario2, seed=1)
    keys = [(t, ORDER[m.get_type()]) for t, m in p.events]
    assert keys == sorted(keys)
    # every measurement has a fix at exactly its instant, sent just before it
    for i, (t, m) in enumerate(p.events):
        if m.get_type() == TARGET_MEASUREMENT:
            (t_gps, gps), (t_gpi, gpi) = p.events[i - 1], p.events[i - 2]
            assert (gpi.get_type(), gps.get_type()) == (GLOBAL_POSITION_INT, GPS_RAW_INT)
            assert t_gpi == t_gps == t
            assert gpi.time_boot_ms * 1000 == gps.time_usec == m.time_usec


def test_fix_grid_snaps_onto_measurement_times(scenario2: ScenarioConfig) -> None:
    # 3 * 0.3 = 0.8999999999999999 but 9 / 10 = 0.9: without snapping the fix misses by an ulp
    cfg = shortened(scenario2, 3.0, measurement_interval_s=0.3)
    p = plan(cfg, seed=1, ownship_rate_hz=10.0)
    fix_times = {t for t, _ in of_type(p, GLOBAL_POSITION_INT)}
    assert len(fix_times) == 31
    assert set(p.truth.times_s.tolist()) <= fix_times


def test_fixes_cover_the_last_measurement_when_rates_do_not_align(
    scenario2: ScenarioConfig,
) -> None:
    cfg = shortened(scenario2, 10.1)  # measurements 0..10 s; 5 Hz fixes 0..10.2 s
    p = plan(cfg, seed=1)
    fixes = [t for t, _ in of_type(p, GLOBAL_POSITION_INT)]
    assert fixes[0] == 0.0 and fixes[-1] == pytest.approx(10.2) and len(fixes) == 52
    assert fixes[-1] >= p.truth.times_s[-1]


def test_bad_arguments(scenario2: ScenarioConfig) -> None:
    with pytest.raises(ValueError, match="ownship_rate_hz"):
        plan(scenario2, 1, ownship_rate_hz=0.0)
    with pytest.raises(ValueError, match="target_id"):
        plan(scenario2, 1, target_id=-1)
    fast = scenario2.model_copy(
        update={"observer": scenario2.observer.model_copy(update={"speed_mps": 400.0})}
    )
    with pytest.raises(ValueError, match="int16"):
        plan(fast, 1)


# -- the wire ---------------------------------------------------------------------------------


def test_measurement_round_trips_the_codec(scenario2: ScenarioConfig) -> None:
    p = plan(scenario2, seed=3)
    t, m = of_type(p, TARGET_MEASUREMENT)[437]
    assert t == 437.0
    raw = Codec(1, 1).encode(m)
    assert raw[0] == MAVLINK2_MAGIC
    (back,) = Codec(0, 0).decode(raw).messages
    assert back.time_usec == 437_000_000
    assert back.target_id == 1 and back.flags == MeasurementFlags.SIMULATED
    np.testing.assert_allclose(
        [back.range_m, back.bearing_rad, back.elevation_rad],
        [m.range_m, m.bearing_rad, m.elevation_rad],
        rtol=1e-7,  # float32 on the wire
    )
    np.testing.assert_allclose(
        [back.range_sigma_m, back.bearing_sigma_rad, back.elevation_sigma_rad],
        [10.0, np.radians(0.33), np.radians(0.33)],
        rtol=1e-7,
    )


def test_every_planned_message_encodes(scenario2: ScenarioConfig) -> None:
    codec = Codec(1, 1)
    p = plan(shortened(scenario2, 30.0), seed=1)
    names = Counter(
        Codec(0, 0).decode(codec.encode(m)).frames[0].name
        for m in [heartbeat()] + [m for _, m in p.events]
    )
    assert names == Counter({"HEARTBEAT": 1, **p.counts()})


def test_observer_starts_at_the_origin(scenario2: ScenarioConfig) -> None:
    p = plan(scenario2, seed=1)
    (t, gpi), (_, gps) = p.events[0], p.events[1]
    o = scenario2.origin
    assert t == 0.0 and gpi.time_boot_ms == 0 and gps.time_usec == 0
    assert gpi.lat == gps.lat == round(o.latitude_deg * 1e7) == -353632610
    assert gpi.lon == gps.lon == round(o.longitude_deg * 1e7) == 1491652300
    assert gpi.alt == gps.alt == gps.alt_ellipsoid == 1_000_000  # mm, ellipsoid height
    assert gpi.relative_alt == 0
    assert gps.fix_type == dialect.GPS_FIX_TYPE_3D_FIX
    assert (gps.h_acc, gps.v_acc, gps.vel_acc) == (1, 1, 1)


def test_ownship_positions_follow_the_scenario_path(scenario2: ScenarioConfig) -> None:
    p = plan(scenario2, seed=1)
    o = scenario2.origin
    fixes = of_type(p, GLOBAL_POSITION_INT)
    times = np.array([t for t, _ in fixes])
    lat = np.array([m.lat for _, m in fixes]) * 1e-7
    lon = np.array([m.lon for _, m in fixes]) * 1e-7
    # 20 m/s east along the origin's tangent plane: 12 km east at 600 s
    east = 20.0 * times
    expected = enu_to_geodetic(
        np.stack([east, 0 * east, 0 * east], axis=-1), o.latitude_deg, o.longitude_deg, 1000.0
    )
    np.testing.assert_allclose(lat, expected.lat_deg, atol=0.6e-7)  # degE7 rounding
    np.testing.assert_allclose(lon, expected.lon_deg, atol=0.6e-7)
    # the tangent plane rises above the ellipsoid as d^2 / 2R: about 11.3 m at 12 km
    gpi = fixes[-1][1]
    rise_m = 12_000.0**2 / (2 * prime_vertical_radius_m(o.latitude_deg))
    assert gpi.relative_alt == pytest.approx(rise_m * 1e3, abs=50)
    assert gpi.alt == 1_000_000 + gpi.relative_alt


def test_ownship_velocity_is_north_east_down_in_the_local_frame(
    scenario2: ScenarioConfig,
) -> None:
    p = plan(scenario2, seed=1)
    fixes = [m for _, m in of_type(p, GLOBAL_POSITION_INT)]
    first, last = fixes[0], fixes[-1]
    # course 90: east. NED: vx north, vy east, vz down, cm/s
    assert (first.vx, first.vy, first.vz, first.hdg) == (0, 2000, 0, 9000)
    assert all(abs(m.vx) <= 5 and m.vy == 2000 and abs(m.vz) <= 5 for m in fixes)
    # 12 km east the local north has turned by the meridian convergence dlon sin(lat) (negative
    # here, south of the equator), and the local vertical by d / R, so the tangent-plane
    # velocity climbs at v d / R and its course is 90 deg + convergence.
    o = scenario2.origin
    convergence_deg = (last.lon * 1e-7 - o.longitude_deg) * np.sin(np.radians(o.latitude_deg))
    assert last.hdg == pytest.approx(9000 + 100 * convergence_deg, abs=1)
    assert last.hdg < 9000
    climb_cmps = 100 * 20.0 * 12_000.0 / prime_vertical_radius_m(o.latitude_deg)
    assert last.vz == -round(climb_cmps) == -4
    gps = [m for _, m in of_type(p, GPS_RAW_INT)][-1]
    assert gps.vel == 2000 and gps.cog == last.hdg


def test_stationary_observer_has_unknown_course(scenario2: ScenarioConfig) -> None:
    still = scenario2.model_copy(
        update={"observer": scenario2.observer.model_copy(update={"speed_mps": 0.0})}
    )
    p = plan(shortened(still, 2.0), seed=1)
    gpi, gps = p.events[0][1], p.events[1][1]
    assert gpi.hdg == gps.cog == 65535 and gps.vel == 0


# -- the measurements -------------------------------------------------------------------------


def test_noise_free_measurements_are_the_observer_frame_geometry(
    scenario2: ScenarioConfig,
) -> None:
    cfg = noiseless(scenario2)
    p = plan(cfg, seed=1)
    z = measured(p)
    expected = observer_frame_geometry(cfg, p)
    np.testing.assert_allclose(z[:, 0], expected[:, 0], rtol=1e-10)  # ECEF sums of 6e6 m
    np.testing.assert_allclose(z[:, 1:], expected[:, 1:], atol=1e-11)


def test_bearing_and_elevation_are_in_the_observer_frame_not_the_scenario_frame(
    scenario2: ScenarioConfig,
) -> None:
    cfg = noiseless(scenario2)
    p = plan(cfg, seed=1)
    z = measured(p)[-1]  # t = 600 s: observer 12 km east of the origin, target 124 km away
    naive = measure_truth(p.truth.target_enu_m[-1] - p.truth.observer_enu_m[-1])
    o = cfg.origin
    gpi = of_type(p, GLOBAL_POSITION_INT)[-1][1]
    # bearing: the observer's north is turned by the meridian convergence dlon sin(lat)
    convergence_deg = (gpi.lon * 1e-7 - o.longitude_deg) * np.sin(np.radians(o.latitude_deg))
    d_bearing_deg = float(np.degrees(wrap(z[1] - naive[1])))
    assert abs(d_bearing_deg) > 0.01
    assert d_bearing_deg == pytest.approx(convergence_deg, rel=0.02)
    # elevation: the observer's vertical leans east by d / R; the target is to the south-west,
    # so it sits lower by that tilt times the east component of the line of sight
    tilt_deg = np.degrees(12_000.0 / prime_vertical_radius_m(o.latitude_deg))
    d_elevation_deg = float(np.degrees(z[2] - naive[2]))
    assert d_elevation_deg == pytest.approx(tilt_deg * np.sin(naive[1]), rel=0.03)
    # the range does not depend on the frame
    assert z[0] == pytest.approx(naive[0], rel=1e-12)


def test_noise_has_the_sensor_sigmas(scenario2: ScenarioConfig) -> None:
    p = plan(scenario2, seed=5)
    err = measured(p) - observer_frame_geometry(scenario2, p)
    err[:, 1] = wrap(err[:, 1])
    sigmas = np.array([10.0, np.radians(0.33), np.radians(0.33)])
    np.testing.assert_allclose(err.std(axis=0), sigmas, rtol=0.15)  # 601 samples
    assert np.all(np.abs(measured(p)[:, 1]) <= np.pi)


def test_noise_is_the_first_monte_carlo_run(scenario2: ScenarioConfig) -> None:
    # with truth velocity noise, so the order of draws (truth first, then sensor) matters
    cfg = without_maneuver(scenario2, velocity_noise_mps2=0.5)
    seed = 11
    p = plan(cfg, seed)
    mc = monte_carlo(cfg, runs=3, seed=seed)
    np.testing.assert_array_equal(p.truth.target_enu_m, mc.target_enu_m[0])
    np.testing.assert_array_equal(p.truth.target_vel_enu_mps, mc.target_vel_enu_mps[0])
    np.testing.assert_array_equal(p.truth.observer_enu_m, mc.observer_enu_m[0])
    ours = measured(p) - observer_frame_geometry(cfg, p)
    theirs = mc.z[0] - measure_truth(mc.target_enu_m[0] - mc.observer_enu_m[0])
    ours[:, 1], theirs[:, 1] = wrap(ours[:, 1]), wrap(theirs[:, 1])
    np.testing.assert_allclose(ours, theirs, atol=1e-9)


def test_same_seed_same_events_other_seed_other_noise(scenario2: ScenarioConfig) -> None:
    cfg = shortened(scenario2, 60.0)

    def dicts(p: UavPlan) -> list[tuple[float, dict[str, object]]]:
        return [(t, m.to_dict()) for t, m in p.events]

    a, b, c = plan(cfg, 4), plan(cfg, 4), plan(cfg, 5)
    assert dicts(a) == dicts(b)
    assert dicts(a) != dicts(c)
    # only the measurements differ: the ownship is exact
    assert dicts(a)[:2] == dicts(c)[:2]
    assert not np.any(measured(a) == measured(c))
    assert c.truth.seed == 5


def test_the_tracker_follows_the_planned_flight(scenario2: ScenarioConfig) -> None:
    """End to end through the codec and the tracker pipeline: the wire conventions agree.

    With the sensor 100 times better than the paper's, the estimate at 600 s (range 235 km)
    is within metres; a frame mistake the size of the meridian convergence at 12 km east
    (0.076 deg) would put it 300 m off, a wrong sign of vz or of the heights further still.
    """
    s = scenario2.sensor
    sharp = s.model_copy(
        update={
            "range_sigma_m": s.range_sigma_m / 100,
            "bearing_sigma_deg": s.bearing_sigma_deg / 100,
            "elevation_sigma_deg": s.elevation_sigma_deg / 100,
        }
    )
    cfg = shortened(scenario2.model_copy(update={"sensor": sharp}), 600.0)
    p = plan(cfg, seed=2)
    pipeline = TrackerPipeline(TrackerConfig())
    sender, receiver = Codec(1, 1), Codec(0, 0)
    estimates = []
    for _, m in p.events:
        (frame,) = receiver.decode(sender.encode(m)).frames
        estimates.extend(pipeline.handle(frame).estimates)
    src = pipeline.counters()["sources"]["1/1"]
    assert src["rejected"] == {} and src["ignored"] == {GPS_RAW_INT: 3001}
    assert len(estimates) == 601
    last = estimates[-1]
    o = cfg.origin
    frame = LocalFrame(o.latitude_deg, o.longitude_deg, o.altitude_m)
    error_m = frame.to_enu(last.lat_deg, last.lon_deg, last.alt_m) - p.truth.target_enu_m[-1]
    assert np.linalg.norm(p.truth.target_enu_m[-1] - p.truth.observer_enu_m[-1]) > 230e3
    assert np.linalg.norm(error_m) < 25.0
