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

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtrack import geodesy
from mavtrack import ownship as ownship_mod
from mavtrack.bench.traffic import make_traffic
from mavtrack.config import TrackerConfig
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


def observer_rotation_reference(self, frame: LocalFrame, observer_enu_m: np.ndarray) -> np.ndarray:
    obs_lat, obs_lon, _ = frame.to_geodetic(observer_enu_m)
    return frame.rotation_to_local(obs_lat, obs_lon)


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
