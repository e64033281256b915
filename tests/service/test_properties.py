"""Property tests at the validation edge: nothing raises past it, and garbage changes nothing."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec, dialect, target_measurement
from mavtrack.replay import estimate_fields, same_estimate
from mavtrack.service.pipeline import TrackerPipeline
from tests.service.conftest import measurement_frame, ownship_frame

f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
u32 = st.integers(0, 2**32 - 1)
i32 = st.integers(-(2**31), 2**31 - 1)
i16 = st.integers(-(2**15), 2**15 - 1)


def run(datagrams: list[bytes]) -> tuple[list[dict], TrackerPipeline]:
    codec = Codec(1, 191)
    p = TrackerPipeline(TrackerConfig())
    estimates = []
    for d in datagrams:
        for frame in codec.decode(d).frames:
            for m in p.handle(frame).messages:
                if m.get_type() == "MAVTRACK_TRACK_ESTIMATE":
                    estimates.append(estimate_fields(m))
    return estimates, p


def valid_stream(seconds: int = 30) -> list[bytes]:
    uav = Codec(1, 1)
    rng = np.random.default_rng(3)
    out = []
    for k in range(seconds * 5 + 1):
        out.append(ownship_frame(uav, k / 5))
        if k % 5 == 0:
            out.append(measurement_frame(uav, k / 5, rng))
    return out


VALID = valid_stream()
EXPECTED, _ = run(VALID)


@settings(max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.binary(max_size=300), max_size=20))
def test_arbitrary_bytes_never_raise(datagrams: list[bytes]) -> None:
    estimates, p = run(VALID[:20] + datagrams + VALID[20:40])
    assert all(s.reconciles() for s in p.sources.values())
    assert len(estimates) == len(run(VALID[:40])[0])  # the noise added nothing, took nothing


@settings(max_examples=150, deadline=None)
@given(
    st.fixed_dictionaries(
        {
            "time_usec": st.integers(0, 2**64 - 1),
            "target_id": u32,
            "range_m": f32,
            "bearing_rad": f32,
            "elevation_rad": f32,
            "range_sigma_m": f32,
            "bearing_sigma_rad": f32,
            "elevation_sigma_rad": f32,
            "flags": st.integers(0, 255),
        }
    ),
    st.fixed_dictionaries(
        {
            "time_boot_ms": u32,
            "lat": i32,
            "lon": i32,
            "alt": i32,
            "relative_alt": i32,
            "vx": i16,
            "vy": i16,
            "vz": i16,
            "hdg": st.integers(0, 65535),
        }
    ),
)
def test_arbitrary_field_values_never_raise(measurement: dict, ownship: dict) -> None:
    uav = Codec(1, 1)
    bad_m = uav.encode(target_measurement(**measurement))
    bad_o = uav.encode(dialect.MAVLink_global_position_int_message(**ownship))
    estimates, p = run([*VALID[:30], bad_o, bad_m, *VALID[30:60], bad_m])
    src = p.sources[(1, 1)]
    assert src.reconciles()
    for e in estimates:  # whatever got through is a finite, plausible estimate
        assert math.isfinite(e["alt_m"]) and -900_000_000 <= e["lat"] <= 900_000_000


def corruptions(frame: bytes) -> st.SearchStrategy[bytes]:
    return st.one_of(
        st.integers(1, len(frame) - 1).map(lambda n: frame[:n]),  # truncated
        st.integers(0, 8 * len(frame) - 1).map(  # one bit flipped: the CRC catches it
            lambda b: (
                frame[: b // 8] + bytes([frame[b // 8] ^ (1 << (b % 8))]) + frame[b // 8 + 1 :]
            )
        ),
        st.binary(min_size=1, max_size=64),  # noise
        st.binary(max_size=16).map(lambda junk: junk + b"\xfd"),  # a frame start, then nothing
    )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_garbage_interleaved_gives_the_same_estimates(data: st.DataObject) -> None:
    stream = list(VALID)
    n = data.draw(st.integers(1, 25))
    for _ in range(n):
        at = data.draw(st.integers(0, len(stream)))
        victim = VALID[data.draw(st.integers(0, len(VALID) - 1))]
        stream.insert(at, data.draw(corruptions(victim)))
    estimates, _ = run(stream)
    assert len(estimates) == len(EXPECTED)
    for got, want in zip(estimates, EXPECTED, strict=True):
        assert same_estimate(got, want)
