"""The codec's fast path: a frame is checked from its header and unpacked only when read.

pymavlink's ``MAVLink.decode`` checks a frame and unpacks it in one go, in a few microseconds
of Python. What the codec counts (a frame's length, its incompat flags, whether its id is in
our dialect, its CRC with the message's CRC_EXTRA) is all in the header and the checksum, so
:func:`check` decides a frame from those alone (the CRC in C: ``fastcrc``, pymavlink's own, or
``binascii``), and :func:`unpack` builds the message only when someone reads it: a tracker
that only counts a type never pays for its fields. Once a frame passes :func:`check`,
unpacking cannot fail (a short MAVLink 2 payload is zero-padded, a long one cut, as pymavlink
does), so a lazy frame counts exactly what an eager one would.

:func:`unpack` returns what pymavlink's ``decode`` returns for the same bytes: the same class,
the same fields, the same private attributes (the codec's parser holds no key, so ``_signed``
is False). :func:`fields` and :func:`wire_fields` give a message's fields as ``to_dict`` does
without building it (the replay's estimates). ``tests/mavlink/test_fastpath.py`` checks all of
them against pymavlink's parser.
"""

from __future__ import annotations

import binascii
import operator
import re
import struct
from dataclasses import dataclass
from typing import Any, Final

from mavtrack.mavlink.generated import mavtrack as dialect

MAVLINK2_MAGIC: Final = 0xFD  # first byte of every MAVLink 2 frame
MAVLINK1_MAGIC: Final = 0xFE
MAGIC_BYTE: Final = re.compile(rb"[\xfd\xfe]")
_SIGNATURE_LEN: Final = 13  # link id, timestamp, signature (mavtrack.mavlink.signing)

Message = Any  # a generated message object (the generated module is not type-checked)


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """What checking and unpacking one message id needs, taken from its generated class."""

    cls: Any  # the generated message class
    name: str
    crc_extra: bytes  # the one byte appended to the CRC'd bytes
    unpacker: struct.Struct
    # per field, in field order: (start, 0) for wire value ``start``, (start, stop) for the list
    # of wire values start..stop (an array); None when the wire order is the field order
    order: tuple[tuple[int, int], ...] | None
    strings: tuple[int, ...]  # the fields that unpack as bytes (char, char[]): NULs stripped
    wire_values: Any  # attrgetter of the fields in wire order (as the class's pack takes them)
    wire_arrays: tuple[tuple[int, int], ...]  # (wire index, length) of each array, last first


_SPECS: dict[int, MessageSpec] = {}


def spec_of(msg_id: int) -> MessageSpec | None:
    """The spec of a message id of our dialect, None for an id it does not define."""
    spec = _SPECS.get(msg_id)
    if spec is None:
        cls = dialect.mavlink_map.get(msg_id)
        if cls is None:
            return None  # not cached: a flood of random ids must not grow the table
        spec = _SPECS[msg_id] = _make_spec(cls)
    return spec


def _make_spec(cls: Any) -> MessageSpec:
    """The field order of ``MAVLink.decode`` (``orders``, ``lengths``), computed once."""
    unpacker: struct.Struct = cls.unpacker
    wire = unpacker.unpack(bytes(unpacker.size))  # the types are fixed by the format
    orders, lengths = list(cls.orders), list(cls.lengths)
    plan: list[tuple[int, int]] = []
    if sum(lengths) == len(lengths):  # no arrays: field i is wire value orders[i]
        plan = [(orders[i], 0) for i in range(len(wire))]
    else:
        for order in orders:
            n, start = lengths[order], sum(lengths[:order])
            scalar = n == 1 or isinstance(wire[start], bytes)
            plan.append((start, 0) if scalar else (start, start + n))
    strings = tuple(i for i, (a, b) in enumerate(plan) if b == 0 and isinstance(wire[a], bytes))
    identity = all(p == (i, 0) for i, p in enumerate(plan)) and len(plan) == len(wire)
    return MessageSpec(
        cls=cls,
        name=str(cls.msgname),
        crc_extra=bytes([cls.crc_extra]),
        unpacker=unpacker,
        order=None if identity else tuple(plan),
        strings=strings,
        # one more name (dropped) so that a message of one field gives a tuple too
        wire_values=operator.attrgetter(*cls.ordered_fieldnames, "id"),
        wire_arrays=tuple((i, int(n)) for i, n in enumerate(cls.array_lengths) if n)[::-1],
    )


_REVERSED_BITS: Final = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def crc16_binascii(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX (MAVLink's X.25 checksum) with the standard library's C CRC-16.

    ``binascii.crc_hqx`` is the same polynomial unreflected: reflecting every byte in, the
    start value and the result gives the reflected CRC."""
    rev = _REVERSED_BITS
    start = (rev[crc & 0xFF] << 8) | rev[crc >> 8]
    out = binascii.crc_hqx(data.translate(rev), start)
    return (rev[out & 0xFF] << 8) | rev[out >> 8]


# pymavlink's generated module uses fastcrc when it is installed (a pymavlink dependency)
_fastcrc = getattr(dialect, "mcrf4xx", None)
crc16: Final = _fastcrc if _fastcrc is not None else crc16_binascii


def check(raw: bytes) -> MessageSpec | str:
    """The spec of the message in ``raw``, exactly one whole frame, or why it is refused:
    ``malformed`` (incompat flags we do not know), ``unknown_message_id``, ``bad_crc``; in
    the order pymavlink's parser finds them."""
    if raw[0] == MAVLINK2_MAGIC:
        flags = raw[2]
        if flags & ~1:
            return "malformed"
        msg_id = raw[7] | raw[8] << 8 | raw[9] << 16
        end = len(raw) - (2 + _SIGNATURE_LEN if flags else 2)
    else:
        msg_id = raw[5]
        end = len(raw) - 2
    spec = spec_of(msg_id)
    if spec is None:
        return "unknown_message_id"
    crc = crc16(raw[1:end] + spec.crc_extra)
    if crc != raw[end] | raw[end + 1] << 8 and not dialect.MAVLINK_IGNORE_CRC:
        return "bad_crc"
    return spec


def unpack(spec: MessageSpec, raw: bytes) -> Message:
    """The message of ``raw``, a frame :func:`check` passed, as pymavlink's ``decode`` builds
    it: the fields in the generated class's order, arrays as lists, strings without NULs."""
    fields = _in_field_order(spec, unpack_payload(spec, raw))
    for i in spec.strings:
        fields[i] = fields[i].rstrip(b"\x00")
    m = spec.cls(*fields)
    if raw[0] == MAVLINK2_MAGIC:
        mlen, flags, compat, seq, system_id, component_id = raw[1:7]
        msg_id = raw[7] | raw[8] << 8 | raw[9] << 16
    else:
        mlen, seq, system_id, component_id, msg_id = raw[1:6]
        flags = compat = 0
    end = len(raw) - (2 + _SIGNATURE_LEN if flags & 1 else 2)
    msgbuf = bytearray(raw)
    m._msgbuf = msgbuf
    m._payload = msgbuf[6:end]  # sic: pymavlink's decode slices from 6 for both versions
    m._crc = raw[end] | raw[end + 1] << 8
    m._header = dialect.MAVLink_header(msg_id, flags, compat, mlen, seq, system_id, component_id)
    return m


def unpack_payload(spec: MessageSpec, raw: bytes) -> tuple[Any, ...]:
    """The payload's values in wire order (zero-padded when MAVLink 2 cut trailing zeros)."""
    unpacker = spec.unpacker
    if raw[0] == MAVLINK2_MAGIC:
        start, mlen = 10, raw[1]
    else:
        start, mlen = 6, raw[1]
    if mlen >= unpacker.size:
        return unpacker.unpack_from(raw, start)
    return unpacker.unpack(raw[start : start + mlen] + bytes(unpacker.size - mlen))


def fields(spec: MessageSpec, raw: bytes) -> dict[str, Any]:
    """The message's fields by name as its ``to_dict()`` gives them (without
    ``mavpackettype``), without building the message when it has no string: a class turns
    its strings into str its own way, so a message with one is built and asked."""
    if spec.strings:
        d: dict[str, Any] = unpack(spec, raw).to_dict()
        d.pop("mavpackettype", None)
        return d
    return _by_name(spec, _in_field_order(spec, unpack_payload(spec, raw)))


def wire_fields(message: Message) -> dict[str, Any]:
    """The fields of ``message`` as they come back from the wire (:func:`fields` of the
    frame :meth:`Codec.encode` would make: floats rounded to float32), from a pack and an
    unpack of its payload with its class's struct, without a frame or a CRC. ValueError for
    a message with a string (its class packs them its own way) or a value beyond its type."""
    spec = spec_of(int(message.get_msgId()))
    if spec is None or spec.strings or type(message) is not spec.cls:
        raise ValueError(f"no wire fields for {message.get_type()}")
    flat = list(spec.wire_values(message)[:-1])
    for i, n in spec.wire_arrays:  # from the last: the indexes before it stay
        flat[i : i + 1] = flat[i][:n]  # as the class's pack: [0] .. [n-1]
    try:
        wire = spec.unpacker.unpack(spec.unpacker.pack(*flat))
    except (struct.error, OverflowError, TypeError, IndexError) as exc:
        raise ValueError(f"cannot pack {spec.name}: {exc}") from exc
    return _by_name(spec, _in_field_order(spec, wire))


def _by_name(spec: MessageSpec, values: list[Any]) -> dict[str, Any]:
    # as many values as names by construction (the plan is the class's); strict= costs 1 us
    return dict(zip(spec.cls.fieldnames, values, strict=False))


def _in_field_order(spec: MessageSpec, wire: tuple[Any, ...]) -> list[Any]:
    """The wire values as the class's fields: reordered, arrays gathered into lists."""
    if spec.order is None:
        return list(wire)
    return [wire[a] if b == 0 else list(wire[a:b]) for a, b in spec.order]
