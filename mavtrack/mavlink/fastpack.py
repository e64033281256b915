"""The service's outgoing messages packed from precomputed structs, byte for byte as pymavlink.

pymavlink's generic ``MAVLink_message.pack`` builds a header object, a bytearray and a CRC object
per frame and keeps them on the message; for the two messages the service sends per estimate
(MAVTRACK_TRACK_ESTIMATE, ADSB_VEHICLE) :func:`pack_message` packs the payload with the
message's own ``struct`` (same field order, same errors for a value beyond its wire type), drops
the trailing zeros as MAVLink 2 does (keeping one byte), adds the header with the sender's
sequence number, the X.25 CRC with the message's CRC_EXTRA and, with signing on, the signature
(link id, timestamp, SHA-256 of key and frame), advancing the signing timestamp as pymavlink
does. Any other message goes through pymavlink's own ``pack``. ``tests/mavlink/test_fastpack.py``
holds the two equal, bytes and signing state, to pymavlink's ``pack`` (the reference).
Nothing is kept on the message (pymavlink's ``_msgbuf``, ``_header``, ``_crc``): nothing reads
them from an outgoing message.
"""

from __future__ import annotations

import hashlib
import operator
import struct
from collections.abc import Callable
from typing import Any, Final

from mavtrack.mavlink.fastpath import crc16
from mavtrack.mavlink.generated import mavtrack as dialect

_HEADER: Final = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id
_CRC: Final = struct.Struct("<H")
_SIGNATURE_HEAD: Final = struct.Struct("<BQ")  # link id, timestamp (48 bits used: [:7])
_MAGIC_V2: Final = 0xFD
_IFLAG_SIGNED: Final = dialect.MAVLINK_IFLAG_SIGNED

_ESTIMATE = dialect.MAVLink_mavtrack_track_estimate_message
_ADSB = dialect.MAVLink_adsb_vehicle_message
_covariance: Final = operator.itemgetter(*range(21))  # as pymavlink indexes: [0] .. [20]
_modes: Final = operator.itemgetter(0, 1, 2, 3)


_pack_estimate: Final[Callable[..., bytes]] = _ESTIMATE.unpacker.pack
_pack_adsb: Final[Callable[..., bytes]] = _ADSB.unpacker.pack
_pack_header: Final = _HEADER.pack
_pack_crc: Final = _CRC.pack


def _estimate_payload(m: Any) -> bytes:
    return _pack_estimate(  # struct.pack gives bytes
        m.time_usec, m.target_id, m.lat, m.lon, m.alt_m, m.vel_east_mps, m.vel_north_mps,
        m.vel_up_mps, m.speed_mps, m.course_rad, *_covariance(m.covariance), m.nis,
        m.window_statistic, m.update_count, *_modes(m.mode_probability), m.maneuver,
        m.status,
    )  # fmt: skip


def _adsb_payload(m: Any) -> bytes:
    return _pack_adsb(
        m.ICAO_address, m.lat, m.lon, m.altitude, m.heading, m.hor_velocity, m.ver_velocity,
        m.flags, m.squawk, m.altitude_type, m._callsign_raw, m.emitter_type, m.tslc,
    )  # fmt: skip


# message class -> (msg id, CRC_EXTRA, payload packer)
_PLANS: Final[dict[type, tuple[int, int, Callable[[Any], bytes]]]] = {
    _ESTIMATE: (_ESTIMATE.id, _ESTIMATE.crc_extra, _estimate_payload),
    _ADSB: (_ADSB.id, _ADSB.crc_extra, _adsb_payload),
}
_CRC_EXTRA_BYTES: Final = tuple(bytes((i,)) for i in range(256))
_FAST: Final = dialect.WIRE_PROTOCOL_VERSION == "2.0"


def frame(mav: Any, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """One MAVLink 2 frame of ``payload`` from ``mav`` (a generated ``MAVLink``: its sequence
    number, ids and signing), as ``MAVLink_message._pack`` makes it. The caller advances the
    sequence number (as after pymavlink's pack)."""
    body = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 drops trailing zeros, keeps one
    signing = mav.signing
    signed = bool(signing.sign_outgoing)
    head = _pack_header(
        _MAGIC_V2, len(body), _IFLAG_SIGNED if signed else 0, 0, mav.seq, mav.srcSystem,
        mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16,
    )  # fmt: skip
    msgbuf = head + body
    extra = _CRC_EXTRA_BYTES[crc_extra]
    # in one call: header and payload after the magic, then CRC_EXTRA; the decoder's CRC (C:
    # fastcrc where installed, else binascii), not pymavlink's pure-Python X.25 fallback
    checksum = crc16(msgbuf[1:] + extra, 0xFFFF)
    msgbuf += _pack_crc(checksum)
    if signed:
        msgbuf += _SIGNATURE_HEAD.pack(signing.link_id, signing.timestamp)[:7]
        msgbuf += hashlib.sha256(signing.secret_key + msgbuf).digest()[:6]
        signing.timestamp += 1
    return msgbuf


def pack_message(message: Any, mav: Any) -> bytes:
    """``message`` as a frame from ``mav``: the precomputed plan for the service's two estimate
    messages, pymavlink's ``pack`` for any other. Raises what pymavlink's would for a field
    beyond its wire type (``struct.error``, ``OverflowError``, ``TypeError``)."""
    plan = _PLANS.get(type(message)) if _FAST else None
    if plan is None:
        return bytes(message.pack(mav))
    msg_id, crc_extra, payload = plan
    return frame(mav, msg_id, crc_extra, payload(message))
