"""A MAVLink byte stream cut into frames however it was split across reads."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from mavtrack.mavlink import Codec, dialect
from mavtrack.mavlink.signing import SigningKey
from mavtrack.mavlink.stream import StreamFramer
from tests.service.conftest import measurement_frame, ownship_frame


def _frames(n: int = 6) -> list[bytes]:
    uav = Codec(1, 1)
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        out.append(ownship_frame(uav, k / 5))
        out.append(measurement_frame(uav, k / 5, rng))
    return out


def test_a_frame_fed_byte_by_byte_comes_out_once_whole() -> None:
    frame = _frames(1)[0]
    framer = StreamFramer()
    outs = [framer.feed(frame[i : i + 1]) for i in range(len(frame))]
    assert all(out == [] for out in outs[:-1])  # nothing before its last byte
    assert outs[-1] == [frame]
    assert framer.buffered == 0
    # and the codec takes it as it takes a datagram
    decoded = Codec(255, 190).decode(outs[-1][0])
    assert [f.name for f in decoded.frames] == ["GLOBAL_POSITION_INT"]


def test_a_stream_split_byte_by_byte_decodes_to_every_frame_with_junk_counted() -> None:
    frames = _frames()
    junk = b"\x00\x01garbage"
    stream = junk + b"".join(frames[:3]) + junk + b"".join(frames[3:])
    framer, codec = StreamFramer(), Codec(255, 190)
    names = []
    for i in range(len(stream)):
        for packet in framer.feed(stream[i : i + 1]):
            names += [f.name for f in codec.decode(packet).frames]
    expected = [Codec(0, 0).decode(f).frames[0].name for f in frames]
    assert names == expected
    assert codec.rejected_total.junk_bytes == 2 * len(junk)
    assert codec.rejected_total.truncated == 0  # no frame was cut at a read boundary


@given(st.lists(st.integers(1, 40), min_size=1, max_size=60))
def test_any_split_gives_the_same_packets(sizes: list[int]) -> None:
    frames = _frames(3)
    stream = b"".join(frames) + b"\xfd\x20"  # and the start of one still on its way
    framer = StreamFramer()
    packets: list[bytes] = []
    at = 0
    for size in [*sizes, len(stream)]:
        packets += framer.feed(stream[at : at + size])
        at += size
    assert packets == frames
    assert framer.buffered == 2
    assert framer.reset() == 2 and framer.discarded_partial == 1 and framer.buffered == 0


def test_signed_and_mavlink1_frames_are_cut_at_their_length() -> None:
    signed = Codec(1, 1, signing_key=SigningKey(bytes(range(32)))).encode(
        dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), now_unix_usec=1_700_000_000_000_000
    )
    v1 = b"\xfe\x09" + bytes(range(4 + 9 + 2))  # MAVLink 1: 6 header bytes, 9, CRC
    framer = StreamFramer()
    assert framer.feed(signed + v1) == [signed, v1]
    assert len(signed) == 12 + 9 + 13


def test_it_agrees_with_pymavlinks_own_stream_parser() -> None:
    """pymavlink's parse_char, fed the same stream a byte at a time (robust mode, as mavutil's
    TCP and serial connections), frames it the same: same frames, same junk, same order."""
    frames = _frames()
    bad_crc = bytearray(frames[1])
    bad_crc[-1] ^= 0xFF
    stream = b"xx" + frames[0] + bytes(bad_crc) + b"\x07" + b"".join(frames[2:])
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    theirs = []
    for i in range(len(stream)):
        m = mav.parse_char(stream[i : i + 1])
        while m is not None:
            theirs.append(bytes(m.get_msgbuf()))
            m = mav.parse_char(b"")
    framer = StreamFramer()
    ours = [p for i in range(len(stream)) for p in framer.feed(stream[i : i + 1])]
    assert ours == theirs
    assert bytes(bad_crc) in ours and b"\x07" in ours
