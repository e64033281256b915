"""Sans-IO MAVLink 2 codec: one UDP datagram in, typed frames and named rejection counts out.

No sockets and no clock: the caller hands in bytes and sends the bytes it gets back.
pymavlink's parser is used in robust mode, and everything it can raise is caught here, at the
edge, so garbage becomes a counted rejection rather than an exception.
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Final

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

MAVLINK2_MAGIC: Final = 0xFD  # first byte of every MAVLink 2 frame
MAVLINK1_MAGIC: Final = 0xFE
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


@dataclass(frozen=True, slots=True)
class Frame:
    """One decoded MAVLink frame: the message and the exact bytes it arrived as."""

    message: Message
    raw: bytes

    @property
    def name(self) -> str:
        return str(self.message.get_type())

    @property
    def msg_id(self) -> int:
        return int(self.message.get_msgId())

    @property
    def system_id(self) -> int:
        return int(self.message.get_srcSystem())

    @property
    def component_id(self) -> int:
        return int(self.message.get_srcComponent())

    @property
    def sequence(self) -> int:
        return int(self.message.get_seq())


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
        # file=None: we never call send(); encode() returns the bytes instead. Two instances:
        # _tx packs (and signs), _mav parses and never holds the key, so that pymavlink's own
        # signature check (which advances a stream's timestamp before it checks the
        # signature) never runs; SignatureVerifier checks incoming frames instead.
        self._tx = dialect.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._mav = self._new_parser()  # decode() only; a datagram's frames: a parser each
        self._verifier: SignatureVerifier | None = None
        self._clock = clock_usec
        if signing_key is not None:
            if not 0 <= link_id <= 255:
                raise ValueError(f"link_id must be in 0..255, got {link_id}")
            self._tx.signing.secret_key = signing_key.secret
            self._tx.signing.link_id = link_id
            self._tx.signing.sign_outgoing = True
            self._verifier = SignatureVerifier(signing_key)
        self._rejected_total = RejectCounts()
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
        return self._rejected_total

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
            raw = bytes(message.pack(self._tx))
        except (struct.error, OverflowError, TypeError) as exc:
            raise ValueError(f"cannot pack {message.get_type()}: {exc}") from exc
        self._tx.seq = (self._tx.seq + 1) % 256
        return raw

    def decode(self, datagram: bytes, now_unix_usec: int | None = None) -> DecodeResult:
        """Decode every frame in one datagram; never raises on malformed input.

        With a signing key, a frame must carry a genuine signature newer than its stream's last
        (and, with ``now_unix_usec``, a new stream must not be over a minute old).
        """
        if now_unix_usec is None and self._clock is not None and self._verifier is not None:
            now_unix_usec = self._clock()  # only the signature check reads the time
        now = signing_timestamp(now_unix_usec) if now_unix_usec is not None else None
        single = self._decode_single(datagram, now)
        if single is not None:
            return single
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
        rejected = RejectCounts(**counts)
        self._rejected_total = self._rejected_total + rejected
        self._frames_total += len(frames)
        return DecodeResult(tuple(frames), rejected)

    def _decode_single(self, datagram: bytes, now: int | None) -> DecodeResult | None:
        """The common case, fast: a datagram that is exactly one good frame.

        Decoded directly (CRC checked, payload unpacked) without the byte-by-byte stream
        parser; anything else (several frames, junk, a bad CRC, an unknown id) returns None
        and goes the general way, which classifies it.
        """
        if packet_length(datagram) != len(datagram):  # not exactly one frame (or not MAVLink)
            return None
        try:
            m = self._mav.decode(bytearray(datagram))
        except Exception:  # bad CRC, unknown id, ...: let the general path name it
            return None
        if _classify(m) is not None:
            return None
        if self._verifier is not None:
            reason = self._verifier.check(datagram, now)
            if reason is not None:  # counted here: the general path would find the same
                rejected = RejectCounts(**{reason: 1})
                self._rejected_total = self._rejected_total + rejected
                return DecodeResult((), rejected)
        self._frames_total += 1
        return DecodeResult((Frame(m, bytes(datagram)),), _NO_REJECTS)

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
_NO_REJECTS: Final = RejectCounts()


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
