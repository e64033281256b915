"""Sans-IO MAVLink 2 codec: one UDP datagram in, typed frames and named rejection counts out.

No sockets and no clock: the caller hands in bytes and sends the bytes it gets back.
Incoming datagrams are framed as pymavlink's parser frames them in robust mode and checked by
:mod:`.fastpath` (pymavlink's parser itself is kept as :meth:`Codec.decode_reference`, the
reference the fast path is tested equal to), so garbage becomes a counted rejection rather
than an exception.
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Final

from mavtrack.mavlink import fastpath
from mavtrack.mavlink.fastpack import pack_message
from mavtrack.mavlink.fastpath import MAGIC_BYTE, MessageSpec
from mavtrack.mavlink.fastpath import MAVLINK1_MAGIC as MAVLINK1_MAGIC
from mavtrack.mavlink.fastpath import MAVLINK2_MAGIC as MAVLINK2_MAGIC
from mavtrack.mavlink.generated import mavtrack as dialect
from mavtrack.mavlink.signing import (
    IFLAG_SIGNED,
    SIGNATURE_LEN,
    SignatureVerifier,
    SigningKey,
    Stream,
    signing_timestamp,
)

# A generated message object (``dialect.MAVLink_*_message``); its fields are plain attributes.
# The generated module is not type-checked, so this is ``Any`` by necessity.
Message = Any

# MAVLink 2: magic, len, incompat_flags, compat_flags, seq, sysid, compid, msgid[3]; crc[2].
_V2_OVERHEAD: Final = 10 + 2
# MAVLink 1: magic, len, seq, sysid, compid, msgid; crc[2].
_V1_OVERHEAD: Final = 6 + 2


def packet_length(head: bytes) -> int | None:
    """Total length of the MAVLink packet whose first bytes are ``head``.

    Needs 3 bytes for MAVLink 2 (magic, payload length, incompat flags) and 2 for MAVLink 1;
    None if ``head`` is too short or does not start with a MAVLink magic byte.
    """
    if len(head) >= 3 and head[0] == MAVLINK2_MAGIC:
        signature = SIGNATURE_LEN if head[2] & IFLAG_SIGNED else 0
        return _V2_OVERHEAD + head[1] + signature
    if len(head) >= 2 and head[0] == MAVLINK1_MAGIC:
        return _V1_OVERHEAD + head[1]
    return None


class Frame:
    """One decoded MAVLink frame: the message and the exact bytes it arrived as; immutable.

    The header's fields (``name``, ``msg_id``, ``system_id``, ``component_id``, ``sequence``)
    are plain attributes. A frame the codec decoded was checked whole (framing, CRC, signing)
    but its payload is unpacked the first time ``message`` is read (:mod:`.fastpath`): a
    frame that is only counted by its type never is.
    """

    __slots__ = ("_head", "_message", "raw")
    raw: bytes
    _head: tuple[str, int, int, int, int]  # name, msg id, system id, component id, sequence
    _message: Message | MessageSpec  # the spec until the message is unpacked

    def __init__(self, message: Message, raw: bytes) -> None:
        m = message
        head = (str(m.get_type()), int(m.get_msgId()), int(m.get_srcSystem()),
                int(m.get_srcComponent()), int(m.get_seq()))  # fmt: skip
        _set(self, "raw", raw)
        _set(self, "_head", head)
        _set(self, "_message", message)

    @classmethod
    def checked(cls, raw: bytes, spec: MessageSpec) -> Frame:
        """The frame of ``raw``, one whole frame that :func:`fastpath.check` passed with
        ``spec``; its message is unpacked when first read."""
        frame = _new_frame(cls)
        _set(frame, "raw", raw)
        if raw[0] == MAVLINK2_MAGIC:
            head = (spec.name, raw[7] | raw[8] << 8 | raw[9] << 16, raw[5], raw[6], raw[4])
        else:
            head = (spec.name, raw[5], raw[3], raw[4], raw[2])
        _set(frame, "_head", head)
        _set(frame, "_message", spec)
        return frame

    @property
    def message(self) -> Message:
        m = self._message
        if type(m) is MessageSpec:
            m = fastpath.unpack(m, self.raw)
            _set(self, "_message", m)
        return m

    def fields(self) -> dict[str, Any]:
        """The message's fields by name, as its ``to_dict()`` without ``mavpackettype``
        (arrays as lists, strings as str); from the payload when not yet unpacked."""
        if type(self._message) is MessageSpec:
            return fastpath.fields(self._message, self.raw)
        d: dict[str, Any] = self.message.to_dict()
        d.pop("mavpackettype", None)
        return d

    @property
    def name(self) -> str:
        return self._head[0]

    @property
    def msg_id(self) -> int:
        return self._head[1]

    @property
    def system_id(self) -> int:
        return self._head[2]

    @property
    def component_id(self) -> int:
        return self._head[3]

    @property
    def sequence(self) -> int:
        return self._head[4]

    def __setattr__(self, name: str, value: object) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot delete field {name!r}")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Frame):
            return NotImplemented
        return self.raw == other.raw and bool(self.message == other.message)

    __hash__ = None  # type: ignore[assignment]  # as the message: mutable, compared by value

    def __repr__(self) -> str:
        return f"Frame(message={self.message!r}, raw={self.raw!r})"

    def __reduce__(self) -> tuple[type[Frame], tuple[Message, bytes]]:
        return (Frame, (self.message, self.raw))  # copy and pickle: unpacked, immutable


_set = object.__setattr__
_new_frame = object.__new__


@dataclass(frozen=True, slots=True)
class RejectCounts:
    """What a decode threw away, by reason. ``junk_bytes`` counts bytes, the rest frames."""

    junk_bytes: int = 0  # bytes that do not start a MAVLink frame (skipped to the next 0xFD/0xFE)
    bad_crc: int = 0  # a whole frame whose checksum (with CRC_EXTRA) does not match
    truncated: int = 0  # a frame start whose frame does not fit in the rest of the datagram
    unknown_message_id: int = 0  # a well-framed message that is not in our dialect
    malformed: int = 0  # bad incompat flags, bad length, payload that does not unpack
    bad_signature: int = 0  # signed, but not with our key (or altered)
    unsigned: int = 0  # not signed while a key is required
    replayed: int = 0  # genuine signature, timestamp not newer than its stream's last

    @property
    def frames(self) -> int:
        """Rejected frames, all reasons but junk bytes."""
        return (
            self.bad_crc
            + self.truncated
            + self.unknown_message_id
            + self.malformed
            + self.bad_signature
            + self.unsigned
            + self.replayed
        )

    def nonzero(self) -> dict[str, int]:
        """The reasons with a count, by name, in field order."""
        counts = {name: getattr(self, name) for name in _REJECT_FIELDS}
        return {name: n for name, n in counts.items() if n}

    def __add__(self, other: RejectCounts) -> RejectCounts:
        return RejectCounts(*(getattr(self, f) + getattr(other, f) for f in _REJECT_FIELDS))


@dataclass(frozen=True, slots=True)
class DecodeResult:
    """The frames of one datagram, in order, and what was rejected."""

    frames: tuple[Frame, ...]
    rejected: RejectCounts

    @property
    def messages(self) -> list[Message]:
        return [frame.message for frame in self.frames]


class Codec:
    """Encodes and decodes MAVLink 2 for one local (system_id, component_id).

    Owns a generated ``MAVLink`` instance: its outgoing sequence number and (later) signing
    state. Decoding is independent per datagram: bytes left over at the end of one datagram
    are counted as truncated and dropped, never joined to the next datagram.
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        *,
        signing_key: SigningKey | None = None,
        link_id: int = 0,
        clock_usec: Callable[[], int] | None = None,
    ) -> None:
        """``clock_usec`` (unix microseconds) dates signed frames when no time is passed in;
        the I/O layer injects it (the codec itself never reads a clock)."""
        for label, value in (("system_id", system_id), ("component_id", component_id)):
            if not 0 <= value <= 255:
                raise ValueError(f"{label} must be in 0..255, got {value}")
        self.system_id: Final = system_id
        self.component_id: Final = component_id
        # file=None: we never call send(); encode() returns the bytes instead. _tx packs (and
        # signs); incoming frames are parsed without the key (decode_reference: a parser that
        # never holds it), so that pymavlink's own signature check (which advances a stream's
        # timestamp before it checks the signature) never runs; SignatureVerifier checks them.
        self._tx = dialect.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._verifier: SignatureVerifier | None = None
        self._clock = clock_usec
        if signing_key is not None:
            if not 0 <= link_id <= 255:
                raise ValueError(f"link_id must be in 0..255, got {link_id}")
            self._tx.signing.secret_key = signing_key.secret
            self._tx.signing.link_id = link_id
            self._tx.signing.sign_outgoing = True
            self._verifier = SignatureVerifier(signing_key)
        self._totals = dict.fromkeys(_REJECT_FIELDS, 0)  # rejections over every decode()
        self._frames_total = 0

    @property
    def next_sequence(self) -> int:
        """The sequence number the next encoded frame will carry (0..255, wrapping)."""
        return int(self._tx.seq)

    @property
    def signing(self) -> bool:
        return self._verifier is not None

    def signing_streams(self) -> dict[Stream, int]:
        """Each incoming signed stream's last accepted timestamp, (link id, system id,
        component id) -> 10 us units since 2015; empty without a key. Saved across restarts
        by ``mavtrack.mavlink.signing_state``."""
        return {} if self._verifier is None else self._verifier.streams()

    def restore_signing_streams(self, streams: Mapping[Stream, int]) -> None:
        """Load saved last timestamps (each stream keeps the later one): a frame not newer
        than its stream's is then a replay. ValueError without a key or for a bad value."""
        if self._verifier is None:
            raise ValueError("signing streams can only be restored with a signing key")
        self._verifier.restore(streams)

    @property
    def rejected_total(self) -> RejectCounts:
        """Rejections summed over every decode() of this codec."""
        return RejectCounts(**self._totals)

    @property
    def frames_total(self) -> int:
        """Frames accepted over every decode() of this codec."""
        return self._frames_total

    def encode(self, message: Message, now_unix_usec: int | None = None) -> bytes:
        """Pack ``message`` as a MAVLink 2 frame with our ids and the next sequence number.

        With a signing key the frame is signed; its timestamp is the later of the clock
        (``now_unix_usec``, when given) and one past the previous frame's, so it never repeats.
        Raises ValueError if a field does not fit its wire type (an out-of-range integer, a
        float beyond float32, an array of the wrong length): that is a bug in the caller.
        """
        if now_unix_usec is None and self._clock is not None and self._verifier is not None:
            now_unix_usec = self._clock()  # only signing reads the time
        if self._verifier is not None and now_unix_usec is not None:
            sig = self._tx.signing
            sig.timestamp = max(sig.timestamp, signing_timestamp(now_unix_usec))
        try:
            raw = pack_message(message, self._tx)  # pymavlink's pack, or its equal
        except (struct.error, OverflowError, TypeError) as exc:
            raise ValueError(f"cannot pack {message.get_type()}: {exc}") from exc
        self._tx.seq = (self._tx.seq + 1) % 256
        return raw

    def decode(self, datagram: bytes, now_unix_usec: int | None = None) -> DecodeResult:
        """Decode every frame in one datagram; never raises on malformed input.

        With a signing key, a frame must carry a genuine signature newer than its stream's last
        (and, with ``now_unix_usec``, a new stream must not be over a minute old).

        pymavlink's parser (:meth:`decode_reference`) reads a datagram byte by byte in Python;
        this walks it with a C search for the magic bytes and checks each frame from its
        header and CRC (:mod:`.fastpath`), unpacking a message only when it is read. Both
        give the same frames and the same counts (``tests/mavlink/test_fastpath.py``).
        """
        verifier = self._verifier
        if now_unix_usec is None and self._clock is not None and verifier is not None:
            now_unix_usec = self._clock()  # only the signature check reads the time
        now = signing_timestamp(now_unix_usec) if now_unix_usec is not None else None
        raw = datagram if type(datagram) is bytes else bytes(datagram)
        if packet_length(raw) == len(raw):  # the common case: exactly one frame
            got = fastpath.check(raw)
            if verifier is not None and not isinstance(got, str):
                got = verifier.check(raw, now) or got
            if isinstance(got, str):
                self._totals[got] += 1
                return DecodeResult((), ONE_REJECTED[got])
            self._frames_total += 1
            return DecodeResult((Frame.checked(raw, got),), NO_REJECTS)
        return self._decode_frames(raw, now)

    def decode_frame(self, packet: bytes) -> Frame | DecodeResult:
        """:meth:`decode` of a packet that should be one frame (a tlog record's): in the
        common case, one good frame and no signing key, the frame itself (counted), without
        a result around it; else what :meth:`decode` gives."""
        if self._verifier is None and packet_length(packet) == len(packet):
            got = fastpath.check(packet)
            if isinstance(got, str):
                self._totals[got] += 1
                return DecodeResult((), ONE_REJECTED[got])
            self._frames_total += 1
            return Frame.checked(packet, got)
        return self.decode(packet)

    def _decode_frames(self, raw: bytes, now: int | None) -> DecodeResult:
        """Any datagram, framed as pymavlink's robust parser frames a stream: bytes up to the
        next magic byte are junk, a frame takes the length its header says (consumed whole
        even if it then fails), a frame start whose frame does not fit ends the datagram."""
        verifier = self._verifier
        frames: list[Frame] = []
        counts = dict.fromkeys(_REJECT_FIELDS, 0)
        n, i = len(raw), 0
        while i < n:
            first = raw[i]
            if first != MAVLINK2_MAGIC and first != MAVLINK1_MAGIC:
                found = MAGIC_BYTE.search(raw, i + 1)
                following = n if found is None else found.start()
                counts["junk_bytes"] += following - i
                i = following
                continue
            length = packet_length(raw[i : i + 3])
            if length is None or i + length > n:
                counts["truncated"] += 1
                break
            packet = raw[i : i + length]
            i += length
            got = fastpath.check(packet)
            if verifier is not None and not isinstance(got, str):
                got = verifier.check(packet, now) or got
            if isinstance(got, str):
                counts[got] += 1
            else:
                frames.append(Frame.checked(packet, got))
        return self._counted(frames, counts)

    def _counted(self, frames: list[Frame], counts: dict[str, int]) -> DecodeResult:
        totals = self._totals
        for reason, n in counts.items():
            if n:
                totals[reason] += n
        self._frames_total += len(frames)
        return DecodeResult(tuple(frames), RejectCounts(**counts))

    def decode_reference(self, datagram: bytes, now_unix_usec: int | None = None) -> DecodeResult:
        """:meth:`decode` done by pymavlink's own parser (robust mode, a new parser per
        datagram, every frame unpacked): the reference the fast path is tested equal to.
        Counts into the same totals; slow (a Python loop per byte)."""
        if now_unix_usec is None and self._clock is not None and self._verifier is not None:
            now_unix_usec = self._clock()
        now = signing_timestamp(now_unix_usec) if now_unix_usec is not None else None
        mav = self._new_parser()  # a datagram is a message boundary: nothing carried over
        frames: list[Frame] = []
        counts = dict.fromkeys(_REJECT_FIELDS, 0)
        chunk: bytes = datagram
        while True:
            try:
                # The first call feeds the datagram; later calls drain what it buffered.
                m = mav.parse_char(chunk)
            except Exception:  # the edge: any parser failure on hostile bytes is a rejection
                counts["malformed"] += 1
                break
            chunk = b""
            if m is None:
                break
            reason = _classify(m)
            if reason is None and self._verifier is not None:
                reason = self._verifier.check(bytes(m.get_msgbuf()), now)
            if reason is None:
                frames.append(Frame(m, bytes(m.get_msgbuf())))
            elif reason == "junk_bytes":
                counts["junk_bytes"] += len(m.get_msgbuf())
            else:
                counts[reason] += 1
        if mav.buf_len() > 0:  # a frame start whose bytes ran out
            counts["truncated"] += 1
        return self._counted(frames, counts)

    def _new_parser(self) -> Any:
        """An empty parser in robust mode. pymavlink's parser is a byte stream and a UDP
        datagram is a message boundary, so each datagram the general path decodes gets a new
        one (2 us) rather than a reset of the parser's undocumented buffer fields: only its
        public API (the constructor, ``robust_parsing``, ``parse_char``, ``buf_len``,
        ``decode``) is used, whatever pymavlink generated the module."""
        mav = dialect.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        mav.robust_parsing = True
        return mav


_REJECT_FIELDS: Final = tuple(f.name for f in dataclasses.fields(RejectCounts))
NO_REJECTS: Final = RejectCounts()  # a clean datagram's: the same object every time
# a datagram's rejections when it is one frame rejected for one reason: the same object each time
ONE_REJECTED: Final = {name: RejectCounts(**{name: 1}) for name in _REJECT_FIELDS}


def _classify(message: Message) -> str | None:
    """The RejectCounts field for a parser result, or None for a good message."""
    if isinstance(message, dialect.MAVLink_unknown):
        return "unknown_message_id"
    if not isinstance(message, dialect.MAVLink_bad_data):
        return None
    reason = str(message.reason)
    if reason == "Bad prefix":
        return "junk_bytes"
    if reason.startswith("invalid MAVLink CRC"):
        return "bad_crc"
    if reason == "Invalid signature":
        return "bad_signature"
    return "malformed"
