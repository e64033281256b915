"""The codec's fast path against pymavlink's parser: the same frames, messages and counts.

``Codec.decode`` frames a datagram with a C search for the magic bytes, checks each frame from
its header and CRC and unpacks a message only when it is read (``mavtrack.mavlink.fastpath``).
``Codec.decode_reference`` is pymavlink's robust parser, every frame unpacked: the reference.
Every test here holds the two equal, field for field and counter for counter, on every message
of the dialect, on hostile bytes, on signed traffic and on whole tlogs (the shared ArduPilot
log, the project's own, damaged ones), and through ``replay``.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import pickle
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.generator.mavcrc import x25crc_slow

from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec, DecodeResult, Frame, TlogReader, dialect, fastpath
from mavtrack.mavlink.signing import SigningKey, signature_of
from mavtrack.mavlink.tlog import TIMESTAMP
from tests.conftest import ROOT, SHARED_DATA

SHARED_TLOG = SHARED_DATA / "arduplane-sitl-vtol.tlog"
OWN_TLOG = ROOT / "tests" / "data" / "replay_regression.tlog"
IDS = sorted(dialect.mavlink_map)
V1_IDS = [i for i in IDS if i < 256]
UNKNOWN_ID = 60_123  # in no dialect
KEY = SigningKey(bytes(range(32)))


def crc_extra(msg_id: int) -> int:
    return int(dialect.mavlink_map[msg_id].crc_extra) if msg_id in dialect.mavlink_map else 0


def frame_v2(
    msg_id: int, payload: bytes, *, seq: int = 3, system: int = 7, component: int = 1,
    flags: int = 0, signature: bytes = b"",
) -> bytes:  # fmt: skip
    head = bytes([0xFD, len(payload), flags, 0, seq, system, component])
    body = head + msg_id.to_bytes(3, "little") + payload
    crc = x25crc_slow(body[1:] + bytes([crc_extra(msg_id)])).crc
    return body + crc.to_bytes(2, "little") + signature


def frame_v1(msg_id: int, payload: bytes, *, seq: int = 3, system: int = 7) -> bytes:
    body = bytes([0xFE, len(payload), seq, system, 1, msg_id]) + payload
    crc = x25crc_slow(body[1:] + bytes([crc_extra(msg_id)])).crc
    return body + crc.to_bytes(2, "little")


def state(message: Any) -> str:
    """Everything a message holds (its header's too), NaN-safe: repr of its attributes."""
    items = {
        k: vars(v) if isinstance(v, dialect.MAVLink_header) else v for k, v in vars(message).items()
    }
    return f"{type(message).__name__} {sorted(items.items())!r}"


def assert_same(fast: DecodeResult, ref: DecodeResult) -> None:
    assert fast.rejected == ref.rejected
    assert [f.raw for f in fast.frames] == [f.raw for f in ref.frames]
    for a, b in zip(fast.frames, ref.frames, strict=True):
        head = ("name", "msg_id", "system_id", "component_id", "sequence")
        assert [getattr(a, h) for h in head] == [getattr(b, h) for h in head]
        assert repr(a.fields()) == repr(b.fields())  # from the payload: not yet unpacked
        assert state(a.message) == state(b.message)
        assert a.name == a.message.get_type()


def both(datagrams: list[bytes], key: SigningKey | None = None) -> None:
    """Each datagram through a fast and a reference codec in turn: equal at every step."""
    fast, ref = Codec(9, 9, signing_key=key), Codec(9, 9, signing_key=key)
    now = 1_800_000_000_000_000
    for d in datagrams:
        assert_same(fast.decode(d, now), ref.decode_reference(d, now))
    assert fast.rejected_total == ref.rejected_total
    assert fast.frames_total == ref.frames_total
    assert fast.signing_streams() == ref.signing_streams()


def test_the_c_crcs_are_pymavlinks_x25() -> None:
    for n in (0, 1, 2, 7, 40, 255, 300):
        data = os.urandom(n)
        want = x25crc_slow(data).crc
        assert fastpath.crc16_binascii(data) == want
        assert fastpath.crc16(data, 0xFFFF) == want


@settings(max_examples=400, deadline=None)
@given(
    st.sampled_from(IDS), st.binary(min_size=0, max_size=255), st.booleans(), st.booleans(),
    st.integers(0, 255),
)  # fmt: skip
def test_every_message_of_the_dialect_decodes_as_pymavlink(
    msg_id: int, payload: bytes, v1: bool, signed: bool, seq: int
) -> None:
    """Any payload length (short ones zero-padded, long ones cut), MAVLink 1 and 2, signed
    (no key: accepted as is): the lazy frame unpacks to pymavlink's own message."""
    if v1 and msg_id in V1_IDS:
        raw = frame_v1(msg_id, payload, seq=seq)
    else:
        sig = bytes(range(13)) if signed else b""
        raw = frame_v2(msg_id, payload, seq=seq, flags=int(signed), signature=sig)
    both([raw])


def test_a_datagram_of_one_frame_with_unknown_incompat_flags_is_malformed() -> None:
    """pymavlink's ``decode`` does not look at the flags (its parser does): a single-frame
    datagram with an unknown flag was once taken as good by the codec's old fast path."""
    raw = frame_v2(0, bytes(9), flags=0x02)
    assert Codec(1, 1).decode(raw).rejected.malformed == 1
    both([raw, raw + frame_v2(0, bytes(9))])


def pieces() -> st.SearchStrategy[bytes]:
    good = st.builds(frame_v2, st.sampled_from([0, 33, 24, 246]), st.binary(max_size=40))
    v1 = st.builds(frame_v1, st.sampled_from([0, 33, 30]), st.binary(max_size=30))
    unknown = st.builds(frame_v2, st.just(UNKNOWN_ID), st.binary(max_size=20))

    def corrupt(raw: bytes, where: int, bit: int) -> bytes:
        b = bytearray(raw)
        b[where % len(b)] ^= 1 << bit
        return bytes(b)

    def cut(raw: bytes, n: int) -> bytes:
        return raw[: n % len(raw)]

    frame = st.one_of(good, v1, unknown)
    return st.one_of(
        frame,
        st.builds(corrupt, frame, st.integers(0, 300), st.integers(0, 7)),
        st.builds(cut, frame, st.integers(0, 300)),
        st.binary(max_size=80),  # random bytes, with a stray magic byte now and then
        st.sampled_from([b"\xfd", b"\xfe", b"\xfd\x05", b"\xfe\xff", b"\xfd\x00\x02"]),
        st.text(max_size=40).map(str.encode),
    )


@settings(max_examples=500, deadline=None)
@given(st.lists(pieces(), min_size=1, max_size=6))
def test_hostile_datagrams_are_counted_as_pymavlink_counts_them(parts: list[bytes]) -> None:
    """Junk, truncations, bad CRCs, unknown ids, bit flips anywhere, in any order."""
    both([b"".join(parts), *parts])


def signed(raw_unsigned: bytes, timestamp: int, key: SigningKey = KEY, link: int = 0) -> bytes:
    """A MAVLink 2 frame signed (flag set, CRC recomputed) at ``timestamp``."""
    b = bytearray(raw_unsigned)
    b[2] |= 1
    body = bytes(b[:-2])
    crc = x25crc_slow(body[1:] + bytes([crc_extra(int.from_bytes(body[7:10], "little"))])).crc
    frame = body + crc.to_bytes(2, "little") + bytes([link]) + timestamp.to_bytes(6, "little")
    return frame + signature_of(key.secret, frame)


def test_signed_traffic_is_judged_as_with_pymavlinks_parser() -> None:
    """Genuine, replayed, forged and unsigned frames, alone and several to a datagram: the
    same frames accepted, the same reasons, the same streams remembered."""
    now = (1_800_000_000_000_000 - 1_420_070_400 * 10**6) // 10
    hb = frame_v2(0, bytes(9))
    good = [signed(hb, now + i) for i in range(4)]
    forged = signed(hb, now + 10, SigningKey(bytes(32)))
    other_link = signed(frame_v2(0, bytes(9), system=8), now + 1, link=3)
    old_stream = signed(frame_v2(0, bytes(9), system=9), now - 10**7)
    datagrams = [
        good[0], good[0], good[1] + good[2], forged, hb, good[1], other_link,
        good[3] + forged + hb + other_link, old_stream, b"junk" + good[3],
    ]  # fmt: skip
    both(datagrams, KEY)
    both(datagrams)  # without a key: signatures are not checked, every frame is good


class ReferenceCodec(Codec):
    """A codec that decodes with pymavlink's parser only (no fast path anywhere)."""

    def decode(self, datagram: bytes, now_unix_usec: int | None = None) -> DecodeResult:
        return self.decode_reference(datagram, now_unix_usec)

    def decode_frame(self, packet: bytes) -> Frame | DecodeResult:
        return self.decode_reference(packet)


def reference_reader(path: Path) -> TlogReader:
    reader = TlogReader(path, codec=ReferenceCodec(0, 0))
    reader._probe = ReferenceCodec(0, 0)  # the resynchronisation's checks too
    return reader


def assert_reads_the_same(path: Path) -> int:
    fast, ref = TlogReader(path), reference_reader(path)
    a, b = list(fast.frames()), list(ref.frames())
    assert [s for s, _ in a] == [s for s, _ in b]
    assert_same(DecodeResult(tuple(f for _, f in a), fast.rejected),
                DecodeResult(tuple(f for _, f in b), ref.rejected))  # fmt: skip
    for name in ("unknown_ids", "records_by_version", "resyncs", "defect", "size"):
        assert getattr(fast, name) == getattr(ref, name), name
    return len(a)


tlogs = [
    pytest.param(SHARED_TLOG, marks=pytest.mark.skipif(
        not SHARED_TLOG.is_file(), reason=f"{SHARED_TLOG} is absent (shared test data)")),
    OWN_TLOG,
]  # fmt: skip


@pytest.mark.parametrize("path", tlogs)
def test_tlogs_read_as_with_pymavlinks_parser(path: Path) -> None:
    assert assert_reads_the_same(path) > 100


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 10**6), pieces()), min_size=1, max_size=5))
def test_damaged_tlogs_read_as_with_pymavlinks_parser(tmp_path_factory, damage) -> None:
    """The project's own tlog with hostile bytes spliced in anywhere (inside records too)."""
    data = bytearray(OWN_TLOG.read_bytes()[:20_000])
    for where, junk in sorted(damage, reverse=True):
        data[where % len(data) : where % len(data)] = junk
    path = tmp_path_factory.mktemp("damaged") / "damaged.tlog"
    path.write_bytes(bytes(data) + TIMESTAMP.pack(5) + frame_v2(UNKNOWN_ID, b"x"))
    assert_reads_the_same(path)


@pytest.mark.parametrize("path", tlogs)
def test_replay_with_lazy_frames_gives_what_eager_frames_give(path: Path, monkeypatch) -> None:
    """The pipeline reads only the messages it uses: the same estimates and counters as a
    replay whose every frame was unpacked by pymavlink."""
    from mavtrack import replay as replay_module

    fast = replay_module.replay(path, TrackerConfig())
    monkeypatch.setattr(replay_module, "TlogReader", reference_reader)
    ref = replay_module.replay(path, TrackerConfig())
    assert repr(fast.summary()) == repr(ref.summary())
    assert repr(fast.estimates) == repr(ref.estimates)
    assert fast.estimate_record_usec == ref.estimate_record_usec
    assert fast.records > 100


@pytest.mark.parametrize("path", tlogs)
def test_replay_unpacks_only_the_types_the_tracker_uses(path: Path, monkeypatch) -> None:
    from mavtrack.replay import replay

    unpacked: Counter[str] = Counter()
    unpack = fastpath.unpack

    def counting(spec: fastpath.MessageSpec, raw: bytes) -> Any:
        unpacked[spec.name] += 1
        return unpack(spec, raw)

    monkeypatch.setattr(fastpath, "unpack", counting)
    result = replay(path, TrackerConfig())
    used = {"GLOBAL_POSITION_INT", "MAVTRACK_TARGET_MEASUREMENT"}
    assert set(unpacked) <= used | {"ATTITUDE", "ADSB_VEHICLE", "CAMERA_TRACKING_GEO_STATUS"}
    assert sum(unpacked.values()) < result.records  # the rest was counted from its header
    assert set(result.by_type) - set(unpacked)  # some types only counted


def test_a_checked_frame_is_immutable_and_unpacks_once() -> None:
    raw = frame_v2(33, bytes(range(28)))
    spec = fastpath.check(raw)
    assert isinstance(spec, fastpath.MessageSpec)
    frame = Frame.checked(raw, spec)
    assert (frame.name, frame.msg_id, frame.system_id, frame.sequence) == (
        "GLOBAL_POSITION_INT", 33, 7, 3
    )  # fmt: skip
    first = frame.message
    assert frame.message is first
    assert frame == Frame(first, raw)
    with pytest.raises(dataclasses.FrozenInstanceError):
        frame.raw = b""  # type: ignore[misc]
    copied = pickle.loads(pickle.dumps(Frame.checked(raw, spec)))
    assert copied == frame and copy.copy(frame) == frame and copied.sequence == 3
    assert fastpath.check(raw[:-1] + bytes([raw[-1] ^ 1])) == "bad_crc"
    assert fastpath.check(frame_v2(UNKNOWN_ID, b"x")) == "unknown_message_id"


f32 = st.floats(allow_nan=True, allow_infinity=True)  # float64 values: the wire rounds them


@settings(max_examples=300, deadline=None)
@given(
    st.fixed_dictionaries({
        "time_usec": st.integers(0, 2**64 - 1), "target_id": st.integers(0, 2**32 - 1),
        "lat": st.integers(-(2**31), 2**31 - 1), "lon": st.integers(-(2**31), 2**31 - 1),
        "alt_m": f32, "vel_east_mps": f32, "vel_north_mps": f32, "vel_up_mps": f32,
        "speed_mps": f32, "course_rad": f32, "covariance": st.lists(f32, min_size=21, max_size=21),
        "maneuver": st.integers(0, 1), "nis": f32, "window_statistic": f32,
        "status": st.integers(0, 3), "update_count": st.integers(0, 2**32 - 1),
        "mode_probability": st.lists(f32, min_size=4, max_size=4),
    })
)  # fmt: skip
def test_wire_fields_are_what_the_wire_gives_back(fields: dict[str, Any]) -> None:
    """The replay's estimates: the payload packed and unpacked, equal to encoding the
    message and decoding the frame with pymavlink (float32 rounding, NaN, infinities)."""
    from mavtrack.replay import estimate_fields

    message = dialect.MAVLink_mavtrack_track_estimate_message(**fields)
    codec = Codec(1, 1)
    try:
        raw = codec.encode(message)
    except ValueError:  # a float beyond float32: the payload's pack refuses it as well
        with pytest.raises(ValueError):
            fastpath.wire_fields(message)
        return
    (frame,) = codec.decode_reference(raw).frames
    assert repr(fastpath.wire_fields(message)) == repr(estimate_fields(frame.message))


def test_wire_fields_refuse_a_message_with_a_string() -> None:
    text = dialect.MAVLink_statustext_message(6, b"hello", 0, 0)
    with pytest.raises(ValueError):
        fastpath.wire_fields(text)
    gpi = dialect.MAVLink_global_position_int_message(1, 2, 3, 4, 5, 6, 7, 8, 9)
    assert fastpath.wire_fields(gpi) == {
        "time_boot_ms": 1, "lat": 2, "lon": 3, "alt": 4, "relative_alt": 5, "vx": 6, "vy": 7,
        "vz": 8, "hdg": 9,
    }  # fmt: skip
