"""The service's fast paths equal the reference paths they replace.

- frames: the plain-float rotations equal the numpy products they replace;
- ownship: the per-axis Hermite and extrapolation equal the 3-vector numpy expressions, bit
  for bit;
- estimates: the plain-float builders equal the reference builders (kept below as they were:
  numpy's matrix product for the velocity, ``track_estimate`` and the covariance helper), field
  for field on the same estimate, and to rounding on the located position and velocity;
- end to end: a scenario's traffic and the bench's through the service with every fast path
  and through the reference paths (the reference builders, pymavlink's pack, no observer memo,
  the numpy Hermite) give the same decisions, the same counters and the same bytes out.
"""

from __future__ import annotations

import math
import random
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtrack import geodesy
from mavtrack import ownship as ownship_mod
from mavtrack.bench.traffic import make_traffic
from mavtrack.config import TrackerConfig, ValidationConfig
from mavtrack.filter.models import measurement_noise
from mavtrack.frames import LocalFrame
from mavtrack.mavlink import Codec, dialect, track_estimate
from mavtrack.mavlink import codec as codec_mod
from mavtrack.mavlink.covariance import covariance_to_upper_triangle
from mavtrack.mavlink.messages import MODE_PROBABILITY_LEN
from mavtrack.ownship import OwnshipFix, OwnshipHistory, hermite, hermite_reference
from mavtrack.service import estimates
from mavtrack.service import pipeline as pipeline_mod
from mavtrack.service.estimates import Estimate
from mavtrack.service.serve import TrackerService
from mavtrack.service.standard_inputs import RESERVED_TARGET_ID_BASE
from mavtrack.track_status import TrackStatus
from mavtrack.tracker import TrackOutput

lat = st.floats(-89.9, 89.9)
lon = st.floats(-180.0, 180.0)
alt = st.floats(-500.0, 20_000.0)


# -- the references, as they were ---------------------------------------------------------------


def rotation_to_local_reference(frame: LocalFrame, lat_deg: float, lon_deg: float) -> np.ndarray:
    out: np.ndarray = (
        np.array(geodesy.enu_rotation_point(lat_deg, lon_deg)) @ np.array(frame._rotation).T
    )
    return out  # the numpy product (rotation_to_local is it still: C goes into the filter)


def locate_reference(frame, target_id, time_usec, out, observer_enu_m, age_s=0.0, simulated=False):
    lat_deg, lon_deg, alt_m = frame.to_geodetic(observer_enu_m + out.x[3:])
    vel_local = rotation_to_local_reference(frame, lat_deg, lon_deg) @ out.x[:3]
    return Estimate(target_id, time_usec, out, lat_deg, lon_deg, alt_m, vel_local, age_s, simulated)


def _course_reference(v: np.ndarray) -> float:
    return float(math.atan2(v[0], v[1]) % (2.0 * math.pi))


def estimate_message_reference(e: Estimate):
    o, v = e.output, e.vel_local_enu_mps
    return track_estimate(
        time_usec=e.time_usec,
        target_id=e.target_id,
        lat=round(e.lat_deg * 1e7),
        lon=round(e.lon_deg * 1e7),
        alt_m=e.alt_m,
        vel_east_mps=float(v[0]),
        vel_north_mps=float(v[1]),
        vel_up_mps=float(v[2]),
        speed_mps=float(math.hypot(v[0], v[1])),
        course_rad=_course_reference(v),
        covariance=covariance_to_upper_triangle(o.p),
        maneuver=o.maneuver,
        nis=o.nis,
        window_statistic=o.statistic,
        status=int(o.status),
        update_count=o.update_count,
        mode_probability=[
            *o.mode_probabilities,
            *[math.nan] * (MODE_PROBABILITY_LEN - len(o.mode_probabilities)),
        ],
    )


def adsb_message_reference(e: Estimate, cfg: TrackerConfig):
    v = e.vel_local_enu_mps
    clamp = estimates._clamp
    return dialect.MAVLink_adsb_vehicle_message(
        ICAO_address=cfg.service.adsb_icao_base + e.target_id % estimates.OWN_ICAO_SPAN,
        lat=round(e.lat_deg * 1e7),
        lon=round(e.lon_deg * 1e7),
        altitude_type=dialect.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        altitude=clamp(round(e.alt_m * 1000.0), -(2**31), 2**31 - 1),
        heading=round(math.degrees(_course_reference(v)) * 100.0) % 36000,
        hor_velocity=clamp(round(math.hypot(v[0], v[1]) * 100.0), 0, 65535),
        ver_velocity=clamp(round(v[2] * 100.0), -32768, 32767),
        callsign=f"TGT{e.target_id % 100000:05d}".encode(),
        emitter_type=dialect.ADSB_EMITTER_TYPE_UAV,
        tslc=clamp(math.ceil(e.age_s), 0, 255),
        flags=estimates.adsb_flags(e),
        squawk=0,
    )


def invalid_measurement_reference(m, lim: ValidationConfig) -> str | None:
    values = (m.range_m, m.bearing_rad, m.elevation_rad)
    sigmas = (m.range_sigma_m, m.bearing_sigma_rad, m.elevation_sigma_rad)
    if m.target_id >= RESERVED_TARGET_ID_BASE:
        return "target_id_reserved"
    if not all(math.isfinite(v) for v in (*values, *sigmas)):
        return "not_finite"
    if m.range_m <= 0.0:
        return "range_not_positive"
    if m.range_m > lim.max_range_m:
        return "range_beyond_limit"
    if abs(m.bearing_rad) > 2.0 * math.pi:
        return "bearing_out_of_range"
    if abs(m.elevation_rad) > math.pi / 2:
        return "elevation_out_of_range"
    if min(sigmas) <= 0.0:
        return "sigma_not_positive"
    if m.range_sigma_m < lim.min_range_sigma_m or min(sigmas[1:]) < lim.min_angle_sigma_rad:
        return "sigma_below_sensor_limit"
    if (
        m.range_sigma_m > lim.max_range_m
        or m.bearing_sigma_rad > math.pi
        or m.elevation_sigma_rad > math.pi / 2
    ):
        return "sigma_beyond_limit"
    return None


def observer_rotation_reference(
    self, v, frame: LocalFrame, observer_enu_m: np.ndarray
) -> np.ndarray:
    obs_lat, obs_lon, _ = frame.to_geodetic(observer_enu_m)
    return frame.rotation_to_local(obs_lat, obs_lon)


# -- validation and the measurement noise --------------------------------------------------------

edge = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-9, 1e-4, 1e-3, 0.1, 1.0, math.pi, 2 * math.pi, 7.0, 1e6]),
)


@settings(max_examples=1000)
@given(
    st.integers(0, 2**32 - 1), edge, edge, edge, edge, edge, edge,
    st.sampled_from([None, ValidationConfig(), ValidationConfig(max_range_m=50.0)]),
)  # fmt: skip
def test_validation_equals_the_reference(tid, rng, brg, elev, rs, bs, es, lim) -> None:
    m = SimpleNamespace(
        target_id=tid, range_m=rng, bearing_rad=brg, elevation_rad=elev,
        range_sigma_m=rs, bearing_sigma_rad=bs, elevation_sigma_rad=es,
    )  # fmt: skip
    want = invalid_measurement_reference(m, lim if lim is not None else ValidationConfig())
    assert pipeline_mod.invalid_measurement(m, lim) == want


@given(st.floats(0.0, 1e30), st.floats(0.0, 10.0), st.floats(0.0, 10.0))
def test_measurement_noise_equals_the_reference_bit_for_bit(a, b, c) -> None:
    fast, ref = pipeline_mod.measurement_noise_fast(a, b, c), measurement_noise(a, b, c)
    assert fast.dtype == ref.dtype and fast.shape == ref.shape
    assert fast.tobytes() == ref.tobytes()


# -- frames ---------------------------------------------------------------------------------------


@settings(max_examples=200)
@given(lat, lon, lat, lon, alt, st.floats(-300.0, 300.0), st.floats(-300.0, 300.0))
def test_frame_rotations_equal_numpy(la, lo, la0, lo0, al0, a, b) -> None:
    frame = LocalFrame(la0, lo0, al0)
    ref = rotation_to_local_reference(frame, la, lo)
    np.testing.assert_array_equal(frame.rotation_to_local(la, lo), ref)
    np.testing.assert_allclose(frame.rotation_to_local_point(la, lo), ref, rtol=0, atol=1e-15)
    v = np.array([a, b, a - b])
    np.testing.assert_allclose(frame.to_local_vector(la, lo, (a, b, a - b)), ref @ v, atol=1e-12)
    ned = np.array([a, b, b - a])
    want = ref.T @ np.array([ned[1], ned[0], -ned[2]])
    np.testing.assert_array_equal(frame.velocity_from_local_ned(la, lo, ned), want)
    enu = np.array([a * 100.0, b * 100.0, a])
    assert frame.to_geodetic(enu) == frame.to_geodetic_point(*enu.tolist())


# -- ownship ---------------------------------------------------------------------------------------


def test_hermite_equals_the_numpy_expressions_bit_for_bit() -> None:
    rng = np.random.default_rng(15)
    for _ in range(2000):
        t0 = float(rng.uniform(0.0, 1e5))
        h = float(rng.uniform(1e-3, 2.0))
        f0 = OwnshipFix(t0, rng.normal(0, 5e3, 3), rng.normal(0, 50, 3))
        f1 = OwnshipFix(t0 + h, rng.normal(0, 5e3, 3), rng.normal(0, 50, 3))
        t = t0 + float(rng.uniform(0.0, h))
        got, want = hermite(f0, f1, t), hermite_reference(f0, f1, t)
        assert got.position_enu_m.tobytes() == want.position_enu_m.tobytes()
        assert got.velocity_enu_mps.tobytes() == want.velocity_enu_mps.tobytes()


def test_extrapolation_equals_the_numpy_expression_bit_for_bit() -> None:
    rng = np.random.default_rng(16)
    history = OwnshipHistory(8, 2.0, 1.0)
    for i in range(200):
        fix = OwnshipFix(float(i), rng.normal(0, 5e3, 3), rng.normal(0, 50, 3))
        history.add(fix)
        ahead = float(rng.uniform(0.0, 1.0)) if i % 3 else 0.0
        time_s = fix.time_s + ahead
        state = history.at(time_s)
        assert not isinstance(state, ownship_mod.OwnshipRefusal)
        want = fix.position_enu_m + (time_s - fix.time_s) * fix.velocity_enu_mps
        assert state.position_enu_m.tobytes() == want.tobytes()
        assert state.velocity_enu_mps is fix.velocity_enu_mps


# -- estimates ---------------------------------------------------------------------------------


def _output(rng: np.random.Generator, modes: int) -> TrackOutput:
    a = rng.normal(0, 30, (6, 6))
    p = a @ a.T + np.eye(6)
    x = np.concatenate([rng.normal(0, 100, 3), rng.normal(0, 8e3, 3)])
    probs = tuple(rng.dirichlet(np.ones(modes)).tolist()) if modes else ()
    status = list(TrackStatus)[int(rng.integers(len(TrackStatus)))]
    return TrackOutput(
        1.5, status, x, p, float(rng.uniform(0, 9)), float(rng.uniform(0, 30)),
        bool(rng.integers(2)), True, False, int(rng.integers(1, 1000)), probs,
    )  # fmt: skip


def _fields(m) -> dict:
    return {name: getattr(m, name) for name in m.get_fieldnames()}


def _same(a: dict, b: dict) -> bool:
    def eq(x, y) -> bool:
        if isinstance(x, list):
            return len(x) == len(y) and all(eq(u, w) for u, w in zip(x, y, strict=True))
        return (isinstance(x, float) and math.isnan(x) and math.isnan(y)) or (
            x == y and type(x) is type(y)
        )

    return a.keys() == b.keys() and all(eq(a[k], b[k]) for k in a)


def test_estimate_builders_equal_the_reference() -> None:
    rng = np.random.default_rng(17)
    cfg = TrackerConfig()
    frame = LocalFrame(-35.363261, 149.165230, 1000.0)
    ref_mav, mav = dialect.MAVLink(None, 1, 191), dialect.MAVLink(None, 1, 191)
    for i in range(500):
        out = _output(rng, modes=i % 5)
        observer = rng.normal(0, 2e3, 3)
        tid, age = int(rng.integers(0, 2**32)), float(rng.uniform(0, 40))
        fast = estimates.locate(frame, tid, 10**6 + i, out, observer, age, bool(i % 2))
        ref = locate_reference(frame, tid, 10**6 + i, out, observer, age, bool(i % 2))
        assert (fast.lat_deg, fast.lon_deg, fast.alt_m) == (ref.lat_deg, ref.lon_deg, ref.alt_m)
        np.testing.assert_allclose(fast.vel_local_enu_mps, ref.vel_local_enu_mps, atol=1e-11)
        for e in (fast, ref):  # the same estimate through both builders: the same message
            for new, old in (
                (estimates.estimate_message(e), estimate_message_reference(e)),
                (estimates.adsb_message(e, cfg), adsb_message_reference(e, cfg)),
            ):
                assert _same(_fields(new), _fields(old))
                assert codec_mod.pack_message(new, mav) == bytes(old.pack(ref_mav))


def test_estimate_builders_refuse_what_the_reference_refuses() -> None:
    rng = np.random.default_rng(18)
    frame = LocalFrame(-35.36, 149.16, 1000.0)
    out = _output(rng, 0)
    e = estimates.locate(frame, 7, 1, out, np.zeros(3))
    bad = [
        Estimate(7, 1, out, math.nan, 0.0, 0.0, e.vel_local_enu_mps),  # round(NaN)
        Estimate(7, 1, _replace(out, mode_probabilities=(0.2,) * 5), 0.0, 0.0, 0.0, np.zeros(3)),
        Estimate(7, 1, _replace(out, p=np.eye(5)), 0.0, 0.0, 0.0, np.zeros(3)),
    ]
    for b in bad:
        with pytest.raises(Exception) as want:
            estimate_message_reference(b)
        with pytest.raises(type(want.value)) as got:
            estimates.estimate_message(b)
        assert str(got.value) == str(want.value)


extreme = st.one_of(
    st.floats(-1e12, 1e12), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0])
)


@settings(max_examples=300)
@given(
    st.integers(0, 2**32 - 1), extreme, extreme, extreme, st.tuples(extreme, extreme, extreme),
    extreme, st.booleans(), st.integers(0, 3), st.sampled_from(list(TrackStatus)),
)  # fmt: skip
def test_adsb_builder_clamps_and_refuses_as_the_reference(
    tid, lat_deg, lon_deg, alt_m, vel, age_s, simulated, updates, status
) -> None:
    # beyond every clamp (altitude, speeds, tslc), at NaN and infinity: the same message and
    # bytes, or the same exception
    out = _replace(_output(np.random.default_rng(1), 0), status=status, update_count=updates)
    e = Estimate(tid, 1, out, lat_deg, lon_deg, alt_m, np.array(vel), age_s, simulated)
    cfg = TrackerConfig()
    try:
        want = adsb_message_reference(e, cfg)
    except Exception as exc:
        with pytest.raises(type(exc)) as got:
            estimates.adsb_message(e, cfg)
        assert str(got.value) == str(exc)
        return
    new = estimates.adsb_message(e, cfg)
    assert _same(_fields(new), _fields(want))
    mav, ref_mav = dialect.MAVLink(None, 1, 191), dialect.MAVLink(None, 1, 191)
    try:
        ref_raw = bytes(want.pack(ref_mav))
    except Exception as exc:  # a latitude beyond int32: refused by both packers alike
        with pytest.raises(type(exc)):
            codec_mod.pack_message(new, mav)
        return
    assert codec_mod.pack_message(new, mav) == ref_raw


def _replace(out: TrackOutput, **kw) -> TrackOutput:
    from dataclasses import replace

    return replace(out, **kw)


# -- end to end ----------------------------------------------------------------------------------


class _Wire:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, raw: bytes) -> bool:
        self.sent.append(raw)
        return True

    def answer(self, addr) -> bool:
        return False


def _scenario_datagrams(duration_s: float) -> list[bytes]:
    from mavtrack.bench.filterstep import load_config
    from mavtrack.sim.uav_plan import plan

    cfg = load_config()
    run = cfg.run.model_copy(update={"duration_s": duration_s})
    uav = plan(cfg.model_copy(update={"run": run}), 3)
    codec = Codec(1, 1)
    return [codec.encode(m) for _, m in uav.events]


def _serve(datagrams: list[bytes]) -> tuple[list[bytes], dict, list]:
    service = TrackerService(TrackerConfig(), clock_s=iter(range(10**9)).__next__)
    wire = _Wire()
    fused = [service.process_datagram(d, wire, ("127.0.0.1", 14550)) for d in datagrams]
    counters = service.counters({})
    return wire.sent, counters, fused


def _reference_paths(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pipeline_mod, "locate", locate_reference)
    monkeypatch.setattr(pipeline_mod, "estimate_message", estimate_message_reference)
    monkeypatch.setattr(pipeline_mod, "adsb_message", adsb_message_reference)
    monkeypatch.setattr(
        pipeline_mod.TrackerPipeline, "_observer_rotation", observer_rotation_reference
    )
    monkeypatch.setattr(codec_mod, "pack_message", lambda m, mav: bytes(m.pack(mav)))
    monkeypatch.setattr(ownship_mod, "hermite", hermite_reference)
    monkeypatch.setattr(pipeline_mod, "measurement_noise_fast", measurement_noise)
    monkeypatch.setattr(
        pipeline_mod,
        "invalid_measurement",
        lambda m, lim=None: invalid_measurement_reference(m, lim or ValidationConfig()),
    )


@pytest.mark.parametrize("traffic", ["scenario", "bench"])
def test_service_fast_paths_equal_the_reference_end_to_end(
    traffic: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the scenario: ownship interpolated between fixes, a maneuver, noise; the bench's: many
    # targets at the fix instant (the observer memo's case), noise-free
    datagrams = _scenario_datagrams(120.0) if traffic == "scenario" else make_traffic(20, 30).frames
    rng = random.Random(5)
    junk = [bytes(rng.randrange(256) for _ in range(40)) for _ in range(20)]
    datagrams = [*datagrams[:50], *junk, *datagrams[50:]]
    fast = _serve(datagrams)
    with monkeypatch.context() as m:
        _reference_paths(m)
        ref = _serve(datagrams)
    assert fast[1] == ref[1]  # the same decisions: every counter
    assert fast[2] == ref[2]
    assert len(fast[0]) == len(ref[0]) > 100
    assert fast[0] == ref[0]  # the same bytes out, in order
