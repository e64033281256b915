"""``mavtrack replay``: the tracker core driven by a recording instead of a socket.

As fast as it can, with the recording's own timestamps (the measurement and ownship times in
the packets, never the clock): the same pipeline as ``mavtrack serve`` sees the same frames in
the same order, so it gives the same estimates, bit for bit. Records the tracker itself wrote
(its own system and component id) are not fed back in; their estimates are compared with the
replay's instead. ``resend`` plays a recording back over UDP at its original pace.
"""

from __future__ import annotations

import asyncio
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import TrackerConfig
from .mavlink import (
    TARGET_MEASUREMENT,
    TRACK_ESTIMATE,
    Message,
    TlogDefect,
    TlogReader,
)
from .mavlink.endpoints import parse_udp_endpoint
from .mavlink.fastpath import wire_fields
from .service.links import open_option_link
from .service.pipeline import TrackerPipeline


def estimate_fields(message: Message) -> dict[str, Any]:
    """The fields of an estimate message, as plain values."""
    d: dict[str, Any] = message.to_dict()
    d.pop("mavpackettype", None)
    return d


def same_estimate(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Field-for-field equality, NaN equal to NaN (the wire's 'unknown')."""

    def eq(x: Any, y: Any) -> bool:
        if isinstance(x, list) and isinstance(y, list):
            return len(x) == len(y) and all(eq(u, v) for u, v in zip(x, y, strict=True))
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            return True
        return bool(x == y)

    return a.keys() == b.keys() and all(eq(a[k], b[k]) for k in a)


@dataclass
class ReplayResult:
    records: int = 0
    by_type: Counter[str] = field(default_factory=Counter)
    estimates: list[dict[str, Any]] = field(default_factory=list)
    # per estimate, the recording's time (us) of the record it answered: the receive time
    estimate_record_usec: list[int] = field(default_factory=list)
    recorded_estimates: list[dict[str, Any]] = field(default_factory=list)
    skipped_own: int = 0
    defect: TlogDefect | None = None
    rejected_records: dict[str, int] = field(default_factory=dict)
    counters: dict[str, Any] = field(default_factory=dict)
    unknown_ids: Counter[int] = field(default_factory=Counter)  # records of ids we do not know
    records_by_version: Counter[int] = field(default_factory=Counter)  # MAVLink 1 or 2
    resyncs: int = 0  # stretches of bytes that were not records, skipped

    @property
    def measurements(self) -> int:
        return int(self.by_type.get(TARGET_MEASUREMENT, 0))

    @property
    def matches_recording(self) -> bool | None:
        """True if the recording holds estimates and the replay's equal them, one for one."""
        if not self.recorded_estimates:
            return None
        return len(self.estimates) == len(self.recorded_estimates) and all(
            same_estimate(a, b)
            for a, b in zip(self.estimates, self.recorded_estimates, strict=True)
        )

    def notes(self) -> list[str]:
        """What a reader of a recording the project did not write most needs to know."""
        notes: list[str] = []
        if self.measurements == 0:
            notes.append(f"no target measurements ({TARGET_MEASUREMENT}): nothing to track")
        if self.unknown_ids:
            ids = ", ".join(str(i) for i in sorted(self.unknown_ids))
            notes.append(
                f"{sum(self.unknown_ids.values())} records of message ids this dialect "
                f"(common.xml + mavtrack.xml) does not define, skipped: {ids}"
            )
        if self.records_by_version.get(1):
            notes.append(f"{self.records_by_version[1]} records are MAVLink 1 frames")
        junk = self.rejected_records.get("junk_bytes", 0)
        if self.resyncs:
            notes.append(f"{junk} bytes in {self.resyncs} stretches were not records, skipped")
        if self.defect is not None:
            notes.append(f"the end of the file is not a whole record: {self.defect.detail}")
        return notes

    def summary(self) -> dict[str, Any]:
        return {
            "records": self.records,
            "messages_by_type": dict(sorted(self.by_type.items())),
            "unknown_message_ids": {str(k): v for k, v in sorted(self.unknown_ids.items())},
            "mavlink_versions": {str(k): v for k, v in sorted(self.records_by_version.items())},
            "target_measurements": self.measurements,
            "estimates": len(self.estimates),
            "recorded_estimates": len(self.recorded_estimates),
            "matches_recording": self.matches_recording,
            "skipped_own_records": self.skipped_own,
            "bad_records_skipped": self.rejected_records,
            "junk_stretches_skipped": self.resyncs,
            "unreadable_end": None
            if self.defect is None
            else {
                "offset": self.defect.offset,
                "reason": self.defect.reason,
                "detail": self.defect.detail,
            },
            "counters": self.counters,
            "notes": self.notes(),
        }


def check_tlog_file(path: str | Path) -> None:
    """A ValueError naming ``path`` unless it is a regular file (a device such as /dev/zero
    would be read for ever, a directory not at all)."""
    if not Path(path).is_file():
        what = "no such file" if not Path(path).exists() else "not a regular file (a tlog is one)"
        raise ValueError(f"{path}: {what}")


def check_was_tlog(path: str | Path, reader: TlogReader) -> None:
    """After ``reader`` read ``path`` to the end: a ValueError naming the file if it held bytes
    but not one well-framed MAVLink record (of any dialect, any CRC): a text file, an image, a
    DataFlash .bin log. The reader itself never raises (it reads what other programs wrote, to
    the end); this is the one thing it reports that means "not a tlog at all". An empty file is
    a tlog with no records."""
    if reader.size == 0 or sum(reader.records_by_version.values()) > 0:
        return
    with open(path, "rb") as f:
        head = f.read(4096)
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:  # a cut multi-byte character at the end is still text
        text = head[:-3].decode("utf-8", errors="replace")
    what = (
        "a text file, not a tlog"
        if text.strip() and all(c.isprintable() or c in "\t\r\n" for c in text)
        else "not a tlog"
    )
    raise ValueError(
        f"{path}: {what}: none of its {reader.size} bytes is a MAVLink record (a tlog holds "
        "records of an 8-byte timestamp and a MAVLink packet)"
    )


def replay(
    path: str | Path,
    cfg: TrackerConfig,
    on_record: Callable[[int, int, int], None] | None = None,
) -> ReplayResult:
    """Run the tracker over the tlog at ``path``. A ValueError if it is not a tlog at all
    (:func:`check_was_tlog`). ``on_record`` (a progress line) is called after every record
    with the records read, the bytes read and the file's size."""
    check_tlog_file(path)
    pipeline = TrackerPipeline(cfg)
    own = (cfg.service.system_id, cfg.service.component_id)
    result = ReplayResult()
    reader = TlogReader(path)
    by_type, handle = result.by_type, pipeline.handle
    records = 0
    # a frame's message is unpacked only if the pipeline reads it: what it ignores (by type)
    # is counted from the header alone
    for stamp_usec, frame in reader.frames():
        if on_record is not None:
            on_record(records, reader.bytes_read, reader.size)
        records += 1
        by_type[frame.name] += 1
        if frame.system_id == own[0] and frame.component_id == own[1]:
            result.skipped_own += 1
            if frame.name == TRACK_ESTIMATE:
                result.recorded_estimates.append(frame.fields())
            continue
        # the recording's own receive times stand for the live service's clock (a new ownship
        # timeline waits confirm_s of it); no addresses: a recording has none to bind. Only
        # the messages are kept: a replay has no log to write the decision's events to
        for message in handle(frame, None, stamp_usec * 1e-6).messages:
            if message.get_type() == TRACK_ESTIMATE:
                # its fields as the wire gives them back (float32): its payload packed and
                # unpacked, the same as estimate_fields(wire.decode(wire.encode(message)))
                result.estimates.append(wire_fields(message))
                result.estimate_record_usec.append(stamp_usec)
    result.records = records
    check_was_tlog(path, reader)
    result.defect = reader.defect
    result.rejected_records = reader.rejected.nonzero()
    result.counters = pipeline.counters()
    result.unknown_ids = Counter(reader.unknown_ids)
    result.records_by_version = Counter(reader.records_by_version)
    result.resyncs = reader.resyncs
    return result


async def resend(
    path: str | Path, to: str, speed: float, skip_source: tuple[int, int] | None = None
) -> int:
    """Send the recording's packets to ``to`` at its recorded pace divided by ``speed``.

    ``to`` is UDP: ``udpout:`` or ``udpbcast:``; a ``udpin`` (it never sends first), a host
    that does not resolve, ... are an OptionError for ``--to``; a file that is not a tlog a
    ValueError (:func:`check_was_tlog`)."""
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    parse_udp_endpoint(to)  # a ValueError: UDP only
    check_tlog_file(path)
    sent = 0
    loop = asyncio.get_running_loop()
    reader = TlogReader(path)
    async with await open_option_link("--to", to, sends_first=True) as link:
        start_wall = loop.time()
        first_usec: int | None = None
        for stamp_usec, frame in reader.frames():
            if skip_source is not None and (frame.system_id, frame.component_id) == skip_source:
                continue
            if first_usec is None:
                first_usec = stamp_usec
            due = start_wall + (stamp_usec - first_usec) * 1e-6 / speed
            delay = due - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            sent += int(link.send(frame.raw))
    check_was_tlog(path, reader)
    return sent
