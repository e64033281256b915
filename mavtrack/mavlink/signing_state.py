"""The signing streams' last timestamps, kept in a small file across restarts.

Without it a receiver forgets, when it stops, how far each signed stream had got, and a frame
captured before a restart is accepted after it (a new stream is only held to the one-minute
rule). The MAVLink 2 signing specification asks senders to persist their timestamp; this is
the same for the receiving side. The file::

    {"version": 1, "streams": [
     {"link_id": 0, "system_id": 1, "component_id": 1, "timestamp": 34500000000},
     ...
    ]}

``timestamp`` is the stream's last accepted one, in the signing clock's 10 us units since
2015-01-01. It is written safely (a temporary file in the same folder, flushed and fsynced,
renamed over the old one with ``os.replace``, then the folder fsynced; mode 0600), so a crash
leaves the old file or the new one, never half of one. A missing file is an empty state; a file
that cannot be read, or is not exactly this format with every value in range, raises
:class:`SigningStateError` naming the file: the caller decides (the processes refuse to start,
safer than silently accepting replays).

What is saved is only as recent as the last save: after a crash (not a clean stop, which saves
last) the frames accepted since the last save can be replayed, within a minute of their time.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Final

from mavtrack.mavlink.codec import Codec
from mavtrack.mavlink.signing import MAX_TIMESTAMP, Stream

__all__ = [
    "DEFAULT_SAVE_INTERVAL_S",
    "FORMAT_VERSION",
    "MAX_FILE_BYTES",
    "MAX_STREAMS",
    "SigningStateError",
    "SigningStateStore",
    "open_store",
    "read_state",
    "save_and_log",
    "write_state",
]

FORMAT_VERSION: Final = 1
MAX_STREAMS: Final = 65_536
# The largest file write_state makes (MAX_STREAMS streams, every value at its maximum) is
# about 5.7 MB; anything bigger is not one of ours.
MAX_FILE_BYTES: Final = 8 * 1024 * 1024
DEFAULT_SAVE_INTERVAL_S: Final = 10.0
_FIELDS: Final = ("link_id", "system_id", "component_id", "timestamp")


class SigningStateError(ValueError):
    """The state file exists but cannot be read or is not a valid state; names the file."""


def read_state(path: str | Path) -> dict[Stream, int]:
    """The saved streams, (link id, system id, component id) -> last timestamp.

    A missing file is an empty state. Raises :class:`SigningStateError` for a file that cannot
    be read, is not a regular file, is larger than ``MAX_FILE_BYTES``, is not the format, holds
    more than ``MAX_STREAMS`` streams or a value out of range. A stream listed twice keeps the
    later timestamp.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise SigningStateError(f"{path}: the signing state is not a regular file")
            data = f.read(MAX_FILE_BYTES + 1)  # bounded: never more than that in memory
    except FileNotFoundError:
        return {}
    except OSError as exc:
        raise SigningStateError(f"{path}: cannot read the signing state: {exc}") from exc
    if len(data) > MAX_FILE_BYTES:
        raise SigningStateError(f"{path}: the signing state is over {MAX_FILE_BYTES} bytes")
    try:
        doc = json.loads(data.decode("utf-8"))
        return _parse(doc)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError, ValueError) as exc:
        raise SigningStateError(f"{path}: corrupt signing state: {exc}") from exc


def _parse(doc: Any) -> dict[Stream, int]:
    if not isinstance(doc, dict) or set(doc) != {"version", "streams"}:
        raise ValueError('expected an object with exactly "version" and "streams"')
    if type(doc["version"]) is not int or doc["version"] != FORMAT_VERSION:
        raise ValueError(f"version {doc['version']!r}, expected {FORMAT_VERSION}")
    entries = doc["streams"]
    if not isinstance(entries, list):
        raise ValueError('"streams" is not a list')
    if len(entries) > MAX_STREAMS:
        raise ValueError(f"{len(entries)} streams, more than {MAX_STREAMS}")
    streams: dict[Stream, int] = {}
    for n, entry in enumerate(entries):
        if not isinstance(entry, dict) or set(entry) != set(_FIELDS):
            raise ValueError(f"stream {n}: expected exactly the keys {', '.join(_FIELDS)}")
        for name in _FIELDS:
            value = entry[name]
            top = MAX_TIMESTAMP if name == "timestamp" else 255
            if type(value) is not int or not 0 <= value <= top:  # not a bool, not a float
                raise ValueError(f"stream {n}: {name} {value!r} is not an integer in 0..{top}")
        key = (entry["link_id"], entry["system_id"], entry["component_id"])
        streams[key] = max(entry["timestamp"], streams.get(key, 0))
    return streams


def _encode(streams: Mapping[Stream, int]) -> bytes:
    if len(streams) > MAX_STREAMS:  # keep the most recent: the others fall back to the 1 min rule
        newest = sorted(streams.items(), key=lambda kv: kv[1], reverse=True)[:MAX_STREAMS]
        streams = dict(newest)
    lines = [
        json.dumps(dict(zip(_FIELDS, (*stream, timestamp), strict=True)))
        for stream, timestamp in sorted(streams.items())
    ]
    body = "".join(f"\n {line}," for line in lines).rstrip(",") + ("\n" if lines else "")
    return f'{{"version": {FORMAT_VERSION}, "streams": [{body}]}}\n'.encode()


def write_state(path: str | Path, streams: Mapping[Stream, int]) -> None:
    """Replace the file at ``path`` with ``streams``, atomically and durably (mode 0600).

    Of more than ``MAX_STREAMS`` streams only the most recent are kept. Raises OSError (the
    old file, if any, is then untouched and no temporary file is left).
    """
    path = Path(path)
    data = _encode(streams)
    folder = path.parent
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o600)
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    # the rename is durable only once the folder is: fsync it too
    dir_fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


class SigningStateStore:
    """One state file for one codec: loaded at start, saved when the streams have changed.

    A failed save is retried at the next one; :meth:`try_save` never raises and says what to
    log: the first failure, then at most one line per ``log_interval_s`` (with how many were
    held back), and one line when saving works again.
    """

    def __init__(self, path: str | Path, log_interval_s: float = 10.0) -> None:
        self.path = Path(path)
        self.log_interval_s = log_interval_s
        self.saves = 0  # files written
        self.failures = 0  # saves that raised OSError
        self._saved: dict[Stream, int] | None = None  # what the file holds, None if unknown
        self._failing = False
        self._last_logged_s: float | None = None
        self._held = 0

    def load_into(self, codec: Codec) -> int:
        """Restore the file's streams into ``codec``; how many. SigningStateError if corrupt."""
        streams = read_state(self.path)
        codec.restore_signing_streams(streams)
        self._saved = streams or None  # a missing file is written at the first save
        return len(streams)

    def save_from(self, codec: Codec) -> bool:
        """Write the codec's streams if they changed since the last save (True if written).

        Raises OSError when the file cannot be written (it is then tried again next time).
        """
        streams = codec.signing_streams()
        if streams == self._saved:
            return False
        write_state(self.path, streams)
        self._saved = streams
        self.saves += 1
        return True

    def try_save(self, codec: Codec, now_s: float) -> str | None:
        """:meth:`save_from` that never raises: the line to log, if any (``now_s`` monotonic)."""
        try:
            self.save_from(codec)
        except OSError as exc:
            self.failures += 1
            self._failing = True
            last = self._last_logged_s
            if last is not None and now_s - last < self.log_interval_s:
                self._held += 1
                return None
            held, self._held = self._held, 0
            self._last_logged_s = now_s
            more = f" (+{held} more since the last line)" if held else ""
            return f"cannot save the signing state to {self.path}: {exc}{more}"
        if self._failing:
            self._failing = False
            self._held = 0
            return f"signing state saved to {self.path} again"
        return None


# -- the pair every process uses -----------------------------------------------------------------


def open_store(
    path: str | Path | None, codec: Codec, log_interval_s: float, log: Callable[[str], None]
) -> SigningStateStore | None:
    """The store of ``path`` with its streams loaded into ``codec`` (call it before the first
    datagram is decoded), logging ``signing state PATH: N streams loaded``; None without a path.

    A corrupt file raises :class:`SigningStateError` (a ValueError naming it): the process does
    not start rather than accept the replays the file was there to refuse.
    """
    if path is None:
        return None
    store = SigningStateStore(path, log_interval_s)
    n = store.load_into(codec)
    log(f"signing state {path}: {n} streams loaded")
    return store


def save_and_log(
    store: SigningStateStore, codec: Codec, now_s: float, log: Callable[[str], None]
) -> None:
    """Save ``codec``'s streams if they changed; a failure is logged (at most one line per
    ``log_interval_s`` of ``now_s``, a monotonic clock), never raised."""
    line = store.try_save(codec, now_s)
    if line is not None:
        log(line)
