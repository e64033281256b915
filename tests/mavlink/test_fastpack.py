"""The precomputed packers equal pymavlink's pack: bytes, sequence numbers, signing state."""

from __future__ import annotations

import math
import random
import struct

import pytest

from mavtrack.mavlink import Codec, dialect
from mavtrack.mavlink.fastpack import pack_message
from mavtrack.mavlink.signing import SigningKey


def _estimate(rng: random.Random, zeros: bool = False) -> object:
    f = (lambda: 0.0) if zeros else (lambda: rng.uniform(-1e4, 1e4))
    return dialect.MAVLink_mavtrack_track_estimate_message(
        0 if zeros else rng.randrange(2**63), 0 if zeros else rng.randrange(2**32),
        0 if zeros else rng.randrange(-(2**31), 2**31),
        0 if zeros else rng.randrange(-(2**31), 2**31),
        f(), f(), f(), f(), f(), f(), [f() for _ in range(21)],
        0 if zeros else rng.randrange(2), f(), f(), 0 if zeros else rng.randrange(5),
        0 if zeros else rng.randrange(2**32), [math.nan, 0.0, f(), 0.0] if not zeros else [0.0] * 4,
    )  # fmt: skip


def _adsb(rng: random.Random, zeros: bool = False) -> object:
    z = zeros
    return dialect.MAVLink_adsb_vehicle_message(
        0 if z else rng.randrange(2**24), 0 if z else rng.randrange(-(2**31), 2**31),
        0 if z else rng.randrange(-(2**31), 2**31), 0 if z else 1,
        0 if z else rng.randrange(-(2**31), 2**31), 0 if z else rng.randrange(36000),
        0 if z else rng.randrange(65536), 0 if z else rng.randrange(-32768, 32768),
        b"" if z else f"TGT{rng.randrange(100000):05d}".encode(), 0 if z else 14,
        0 if z else rng.randrange(256), 0 if z else rng.randrange(65536), 0,
    )  # fmt: skip


def _mav(signed: bool) -> object:
    mav = dialect.MAVLink(None, srcSystem=7, srcComponent=191)
    if signed:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.link_id = 3
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 123456789
    return mav


def _mavs(signed: bool) -> tuple[object, object]:
    return _mav(signed), _mav(signed)


@pytest.mark.parametrize("signed", [False, True])
@pytest.mark.parametrize("make", [_estimate, _adsb])
def test_pack_equals_pymavlink(make, signed: bool) -> None:
    rng = random.Random(15)
    ref, fast = _mavs(signed)
    for i in range(300):
        m = make(rng, zeros=(i % 50 == 0))  # an all-zero payload keeps one byte
        ref.seq = fast.seq = i % 256
        want = bytes(m.pack(ref))
        got = pack_message(m, fast)
        assert got == want
        assert fast.signing.timestamp == ref.signing.timestamp


def test_other_messages_go_through_pymavlink() -> None:
    ref, fast = _mavs(False)
    hb = dialect.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
    assert pack_message(hb, fast) == bytes(hb.pack(ref))


@pytest.mark.parametrize("signed", [False, True])
def test_codec_encode_is_pymavlink_encode(signed: bool) -> None:
    """Through the codec: sequence numbers wrap and signed timestamps advance as before."""
    key = SigningKey(bytes(range(32))) if signed else None
    codec = Codec(9, 191, signing_key=key)
    ref, _ = _mavs(False)
    ref.srcSystem, ref.srcComponent = 9, 191
    if signed:
        ref.signing.secret_key, ref.signing.sign_outgoing = bytes(range(32)), True
    rng = random.Random(1)
    for i in range(600):
        m = (_estimate if i % 2 else _adsb)(rng)
        now = 1_700_000_000_000_000 + i
        got = codec.encode(m, now_unix_usec=now)
        if signed:
            from mavtrack.mavlink.signing import signing_timestamp

            ref.signing.timestamp = max(ref.signing.timestamp, signing_timestamp(now))
        assert got == bytes(m.pack(ref))
        ref.seq = (ref.seq + 1) % 256


def test_same_errors_as_pymavlink() -> None:
    rng = random.Random(2)
    mav, _ = _mavs(False)
    bad_int = _adsb(rng)
    bad_int.lat = 2**31  # beyond int32
    bad_float = _estimate(rng)
    bad_float.alt_m = 1e300  # beyond float32
    short = _estimate(rng)
    short.covariance = [0.0] * 20
    for m in (bad_int, bad_float, short):
        with pytest.raises(Exception) as want:
            m.pack(mav)
        with pytest.raises(type(want.value)):
            pack_message(m, mav)
    with pytest.raises(struct.error):
        pack_message(bad_int, mav)
    with pytest.raises(ValueError):
        Codec(1, 1).encode(bad_float)


def test_pure_python_crc_gives_the_same_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without fastcrc (the CRC then in binascii), the same bytes."""
    from mavtrack.mavlink import fastpack, fastpath

    rng = random.Random(3)
    messages = [_estimate(rng) for _ in range(20)] + [_adsb(rng) for _ in range(20)]
    with_fast = [pack_message(m, _mav(True)) for m in messages]
    monkeypatch.setattr(fastpack, "crc16", fastpath.crc16_binascii)
    assert [pack_message(m, _mav(True)) for m in messages] == with_fast
    assert with_fast == [bytes(m.pack(_mav(True))) for m in messages]
