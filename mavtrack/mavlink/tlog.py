"""Telemetry logs (.tlog) as MAVProxy and QGroundControl write them.

A tlog is a plain sequence of records, each an 8-byte big-endian unsigned timestamp in
microseconds (MAVProxy: ``struct.pack('>Q', int(time.time() * 1e6))``) followed by one raw
MAVLink packet; the packet's own header gives its length. There is no file header.

The writer takes the timestamp as an argument (time is an argument, so replays are exact).
The reader never raises on what a file holds: it reads logs written by other programs (other
autopilots and dialects, MAVLink 1, junk between records) to the end, skipping and counting
what it cannot read, and says in ``defect`` if the file ends inside a record (a log cut short
by a crash still yields everything before the cut).
"""

from __future__ import annotations

import dataclasses
import operator
import os
import re
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import BinaryIO, Final, Literal

from mavtrack.mavlink.codec import (
    MAVLINK1_MAGIC,
    MAVLINK2_MAGIC,
    NO_REJECTS,
    ONE_REJECTED,
    Codec,
    DecodeResult,
    Frame,
    Message,
    RejectCounts,
    packet_length,
)

TIMESTAMP: Final = struct.Struct(">Q")
_V2_OVERHEAD: Final = 12  # header and checksum of a MAVLink 2 packet (codec.packet_length)
_V1_OVERHEAD: Final = 8
_SIGNATURE_LEN: Final = 13
_REJECT_FIELDS: Final = tuple(f.name for f in dataclasses.fields(RejectCounts))
_ONE_UNKNOWN: Final = ONE_REJECTED["unknown_message_id"]  # the codec's, the same object
_reject_values: Final = operator.attrgetter(*_REJECT_FIELDS)
_UINT64_MAX: Final = 2**64 - 1


class TlogWriter:
    """Appends (timestamp, packet) records to a tlog; a context manager."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        append: bool = False,
        flush_each_record: bool = True,
    ) -> None:
        self._file: BinaryIO = open(path, "ab" if append else "wb")  # noqa: SIM115 (closed in close())
        self._flush_each_record = flush_each_record
        self.records_written = 0

    def write(self, timestamp_usec: int, packet: bytes) -> None:
        """Write one record. ``packet`` must be exactly one raw MAVLink packet."""
        if not 0 <= timestamp_usec <= _UINT64_MAX:
            raise ValueError(f"timestamp_usec must fit in uint64, got {timestamp_usec}")
        length = packet_length(packet[:3])
        if length != len(packet):
            raise ValueError(f"not one MAVLink packet: {len(packet)} bytes, header says {length}")
        # One write per record, so a crash leaves at most the last record short.
        self._file.write(TIMESTAMP.pack(timestamp_usec) + packet)
        self.records_written += 1
        if self._flush_each_record:
            self._file.flush()

    @property
    def closed(self) -> bool:
        return self._file.closed

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


@dataclass(frozen=True, slots=True)
class TlogRecord:
    timestamp_usec: int
    frame: Frame  # its message is unpacked when first read

    @property
    def raw(self) -> bytes:
        """The packet exactly as logged."""
        return self.frame.raw

    @property
    def message(self) -> Message:
        return self.frame.message


@dataclass(frozen=True, slots=True)
class TlogDefect:
    """The file does not end on a record boundary: what is at byte ``offset`` to the end.

    ``truncated``: the last record is cut short (a crash while logging). ``not_mavlink``: the
    bytes after the last readable record are not a record at all.
    """

    offset: int
    reason: Literal["truncated", "not_mavlink"]
    detail: str


# pymavlink's own tlog reader (mavutil.mavlogfile.scan_timestamp) trusts a timestamp found
# after bad data only within three days of the last good one; so does the resynchronisation.
_PLAUSIBLE_JUMP_USEC: Final = 3 * 24 * 3600 * 10**6
_MAGIC_BYTE: Final = re.compile(rb"[\xfd\xfe]")  # MAVLink 2, MAVLink 1


class TlogReader:
    """Iterates the records of a tlog, decoding each packet with our dialect.

    Reads to the end of the file whatever it holds. A record whose packet is well framed but
    does not decode (unknown id, bad CRC, ...) is skipped and counted in ``rejected``; unknown
    ids are also counted by id in ``unknown_ids``. Bytes that are not a record (junk between
    records, a record cut short in the middle of the file, a corrupted length) are skipped up to
    the next place where a record can be verified: a MAVLink magic byte 8 bytes after a
    plausible timestamp (within three days of the last record's, as pymavlink's own reader
    requires), starting a packet whose CRC checks or of an id our dialect does not know (whose
    CRC cannot be checked); failing any, the next packet whose CRC checks, whatever its time.
    Each such stretch adds to ``resyncs`` and its bytes to ``rejected.junk_bytes``. Records in
    sequence are taken whatever their timestamps (a log appended to days later is read whole),
    except that a record of an unknown id must be within three days of the one before it.

    After iteration, ``defect`` says how the file ends if not on a record boundary, or is None.
    ``records_by_version`` counts the well-framed records by MAVLink version (1 or 2). Each
    iteration re-reads the file from the start (the whole file is read into memory); during
    it, ``bytes_read`` is how far into the file's ``size`` bytes the records yielded so far end
    (for a progress line), ``size`` after it.
    """

    def __init__(self, path: str | os.PathLike[str], *, codec: Codec | None = None) -> None:
        self.path = path
        self._codec = codec if codec is not None else Codec(system_id=0, component_id=0)
        self._probe = Codec(system_id=0, component_id=0)  # checks resync candidates only
        self.defect: TlogDefect | None = None
        self._rejected = dict.fromkeys(_REJECT_FIELDS, 0)
        self.unknown_ids: Counter[int] = Counter()
        self.records_by_version: Counter[int] = Counter()
        self.resyncs = 0
        self.size = 0
        self.bytes_read = 0

    def __iter__(self) -> Iterator[TlogRecord]:
        for stamp, frame in self.frames():
            yield TlogRecord(stamp, frame)

    def frames(self) -> Iterator[tuple[int, Frame]]:
        """The records as (timestamp in microseconds, frame): the same as iterating, without a
        record object each."""
        self.bytes_read = 0
        yield from self._records()
        self.bytes_read = self.size

    def _records(self) -> Iterator[tuple[int, Frame]]:
        self.defect = None
        self._rejected = dict.fromkeys(_REJECT_FIELDS, 0)
        self.unknown_ids = Counter()
        self.records_by_version = Counter()
        self.resyncs = 0
        with open(self.path, "rb") as file:
            data = file.read()
        size = self.size = len(data)
        offset = 0
        last_usec: int | None = None
        decode_frame, stamp_of = self._codec.decode_frame, TIMESTAMP.unpack_from
        versions = self.records_by_version
        while offset < size:
            packet = offset + TIMESTAMP.size
            magic = data[packet] if packet + 2 < size else None
            if magic == MAVLINK2_MAGIC:  # the common cases inline: _record_end
                signature = _SIGNATURE_LEN if data[packet + 2] & 1 else 0
                end: int | None = packet + _V2_OVERHEAD + data[packet + 1] + signature
            elif magic == MAVLINK1_MAGIC:
                end = packet + _V1_OVERHEAD + data[packet + 1]
            else:
                end = _record_end(data, offset)
            if end is not None and end <= size:
                stamp = stamp_of(data, offset)[0]
                got = decode_frame(data[packet:end])
                if type(got) is Frame:  # one good frame: the common case
                    versions[1 if magic == MAVLINK1_MAGIC else 2] += 1
                    last_usec = stamp
                    offset = self.bytes_read = end
                    yield stamp, got
                    continue
                assert isinstance(got, DecodeResult)
                result = got
                if result.rejected is _ONE_UNKNOWN and (  # a foreign log's other records
                    _plausible(stamp, last_usec)
                    if last_usec is not None
                    else _at_boundary(data, end)
                ):  # as _unknown_id_record and _count below, inline
                    versions[1 if magic == MAVLINK1_MAGIC else 2] += 1
                    self._rejected["unknown_message_id"] += 1
                    self.unknown_ids[_message_id(data, packet)] += 1
                    last_usec = stamp
                    offset = end
                    continue
                if result.frames:
                    self._count(data, offset, result.rejected)
                    last_usec = stamp
                    offset = self.bytes_read = end
                    for frame in result.frames:
                        yield stamp, frame
                    continue
                if (
                    _unknown_id_record(data, end, stamp, last_usec, result)
                    if result.rejected.unknown_message_id
                    else self._damaged_record(data, offset, end, last_usec)
                ):
                    self._count(data, offset, result.rejected)
                    if result.rejected.unknown_message_id:
                        last_usec = stamp
                    offset = end
                    continue
            following = self._next_record(data, offset + 1, last_usec)
            if following is None:
                self._junk(size - offset)
                self.defect = (
                    _truncated(offset, size - offset)
                    if end is not None and end > size
                    else TlogDefect(
                        offset,
                        "not_mavlink",
                        f"{size - offset} bytes after the last record are not a record",
                    )
                )
                return
            self._junk(following - offset)
            self.resyncs += 1
            offset = following

    @property
    def rejected(self) -> RejectCounts:
        """What the records read so far threw away, by reason (``junk_bytes`` in bytes)."""
        return RejectCounts(**self._rejected)

    def _count(self, data: bytes, offset: int, rejected: RejectCounts) -> None:
        packet = offset + TIMESTAMP.size
        self.records_by_version[1 if data[packet] == MAVLINK1_MAGIC else 2] += 1
        if rejected is not NO_REJECTS:
            counts = self._rejected
            for name, n in zip(_REJECT_FIELDS, _reject_values(rejected), strict=True):
                counts[name] += n
        if rejected.unknown_message_id:
            self.unknown_ids[_message_id(data, packet)] += 1

    def _junk(self, n_bytes: int) -> None:
        self._rejected["junk_bytes"] += n_bytes

    def _next_record(self, data: bytes, start: int, last_usec: int | None) -> int | None:
        """Offset of the first verifiable record starting at or after ``start``, or None.

        Within three days of ``last_usec``, a record whose CRC checks or whose id we do not know;
        failing any, the first record whose CRC checks whatever its time (a log appended to
        after a long pause, with the record a crash cut short in between).
        """
        found = self._scan(data, start, last_usec, unknown_ids=True)
        if found is None and last_usec is not None:
            found = self._scan(data, start, None, unknown_ids=False)
        return found

    def _damaged_record(self, data: bytes, offset: int, end: int, last_usec: int | None) -> bool:
        """Whether a framed packet that does not decode (bad CRC, ...) is a damaged record.

        It is if the next record is where its header says and no record starts inside it;
        otherwise it is junk that happens to start with a magic byte.
        """
        inside = self._scan(data, offset + 1, last_usec, unknown_ids=True, before=end)
        follows = end == len(data) or self._verifies(data, end, last_usec, unknown_ids=True)
        return inside is None and follows

    def _scan(
        self,
        data: bytes,
        start: int,
        last_usec: int | None,
        *,
        unknown_ids: bool,
        before: int | None = None,
    ) -> int | None:
        search_from = start + TIMESTAMP.size
        stop = len(data) if before is None else before + TIMESTAMP.size
        while (match := _MAGIC_BYTE.search(data, search_from, stop)) is not None:
            offset = match.start() - TIMESTAMP.size
            if self._verifies(data, offset, last_usec, unknown_ids=unknown_ids):
                return offset
            search_from = match.start() + 1
        return None

    def _verifies(
        self, data: bytes, offset: int, last_usec: int | None, *, unknown_ids: bool
    ) -> bool:
        """Whether a record that can be trusted starts at ``offset``: framed within the file,
        its timestamp plausible, and its CRC checks (or its id is one we do not know)."""
        end = _record_end(data, offset)
        if end is None or end > len(data):
            return False
        stamp = TIMESTAMP.unpack_from(data, offset)[0]
        if not _plausible(stamp, last_usec):
            return False
        result = self._probe.decode(data[offset + TIMESTAMP.size : end])
        if result.frames:
            return True  # the CRC, with the message's CRC_EXTRA, checks
        return unknown_ids and _unknown_id_record(data, end, stamp, last_usec, result)


def _record_end(data: bytes, offset: int) -> int | None:
    """Where the record at ``offset`` ends according to its header.

    None if the byte after its timestamp is not a MAVLink magic byte; past the end of ``data``
    if the file ends before the record (or before its header) does.
    """
    packet = offset + TIMESTAMP.size
    if packet >= len(data):
        return len(data) + 1
    if data[packet] not in (MAVLINK1_MAGIC, MAVLINK2_MAGIC):
        return None
    length = packet_length(data[packet : packet + 3])
    return len(data) + 1 if length is None else packet + length


def _plausible(stamp_usec: int, last_usec: int | None) -> bool:
    return last_usec is None or abs(stamp_usec - last_usec) <= _PLAUSIBLE_JUMP_USEC


def _unknown_id_record(
    data: bytes, end: int, stamp_usec: int, last_usec: int | None, result: DecodeResult
) -> bool:
    """Whether a well-framed packet of an id we do not know is taken for a record.

    Its CRC cannot be checked without the id's CRC_EXTRA, so its timestamp must be within three
    days of the last record's or, first in the file, another record must follow it.
    """
    if not result.rejected.unknown_message_id:
        return False
    if last_usec is None:
        return _at_boundary(data, end)
    return _plausible(stamp_usec, last_usec)


def _at_boundary(data: bytes, offset: int) -> bool:
    """True if a record (or the end of the file, or a record cut short by it) starts here."""
    return offset == len(data) or _record_end(data, offset) is not None


def _message_id(data: bytes, packet: int) -> int:
    if data[packet] == MAVLINK1_MAGIC:
        return data[packet + 5]
    return int.from_bytes(data[packet + 7 : packet + 10], "little")


def _truncated(offset: int, available: int) -> TlogDefect:
    return TlogDefect(offset, "truncated", f"only {available} bytes of the last record")
