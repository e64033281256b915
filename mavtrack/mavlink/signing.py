"""MAVLink 2 message signing, verified here rather than by pymavlink's parser.

A signed frame ends with link id (1 byte), timestamp (6 bytes, little endian, 10 us units
since 2015-01-01 00:00 UTC) and signature: the first 6 bytes of
``sha256(secret_key + frame_without_signature)`` (MAVLink 2 signing specification).

pymavlink's ``check_signature`` stores a stream's timestamp *before* it checks the signature,
so one forged packet carrying a future timestamp makes every later genuine packet of that
stream look like a replay: the real sender is locked out. :class:`SignatureVerifier` checks the
signature first and advances a stream's timestamp only for a frame that is genuine.

Keys, as MAVProxy takes them: a file of exactly 32 bytes is the key itself; any other file is a
passphrase whose SHA-256 is the key (``signing setup PASSPHRASE``). The key is never logged.
"""

from __future__ import annotations

import hashlib
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

SIGNATURE_LEN: Final = 13  # link id + timestamp + signature
IFLAG_SIGNED: Final = 0x01
EPOCH_2015_UNIX_S: Final = 1_420_070_400
NEW_STREAM_MAX_AGE: Final = 6_000_000  # 1 minute in 10 us units, as the specification says
MAX_TIMESTAMP: Final = 2**48 - 1  # the wire field is 6 bytes

Stream = tuple[int, int, int]  # (link id, system id, component id)


def signing_timestamp(unix_usec: int) -> int:
    """The signing clock: 10 us units since 2015-01-01 00:00 UTC."""
    return max(0, (unix_usec - EPOCH_2015_UNIX_S * 1_000_000) // 10)


@dataclass(frozen=True)
class SigningKey:
    secret: bytes = field(repr=False)  # never printed
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.secret) != 32:
            raise ValueError("a MAVLink signing key is 32 bytes")

    @property
    def fingerprint(self) -> str:
        """A short, safe name for the key in logs: not the key, not reversible."""
        return hashlib.sha256(b"mavtrack-key-id" + self.secret).hexdigest()[:8]


def load_key(path: str | Path) -> SigningKey:
    """Read a key file; warn (never fail) if others may read it."""
    path = Path(path)
    data = path.read_bytes()
    warnings: list[str] = []
    mode = os.stat(path).st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        warnings.append(f"{path}: the signing key file is readable by others (chmod 600 it)")
    if len(data) == 32:
        return SigningKey(data, tuple(warnings))
    passphrase = data.decode("utf-8", errors="strict").strip()
    if not passphrase:
        raise ValueError(f"{path}: empty key file")
    return SigningKey(hashlib.sha256(passphrase.encode("utf-8")).digest(), tuple(warnings))


def is_signed(raw: bytes) -> bool:
    return len(raw) > 10 and raw[0] == 0xFD and bool(raw[2] & IFLAG_SIGNED)


def signature_of(secret: bytes, raw_without_signature: bytes) -> bytes:
    return hashlib.sha256(secret + raw_without_signature).digest()[:6]


class SignatureVerifier:
    """Accepts a frame only if it is signed with our key and newer than its stream's last.

    Streams are (link id, system id, component id). A stream seen for the first time must not
    be more than a minute behind ``now`` (the signing clock of the receiver), so an old
    recording cannot be replayed as a new stream.

    The last timestamps can be saved (:meth:`streams`) and loaded after a restart
    (:meth:`restore`), so that a frame captured before the restart is still a replay after it.
    A restored stream also keeps the one-minute rule until its first genuine frame since the
    restore: loading a state never accepts a frame that a fresh start would refuse.
    """

    def __init__(self, key: SigningKey) -> None:
        self._secret = key.secret
        self._last: dict[Stream, int] = {}
        self._restored: set[Stream] = set()  # loaded, no genuine frame since: still "new"

    def streams(self) -> dict[Stream, int]:
        """Each stream's last accepted timestamp (a copy), to persist across restarts."""
        return dict(self._last)

    def restore(self, streams: Mapping[Stream, int]) -> None:
        """Load saved last timestamps; a stream keeps the later of its own and the loaded one.

        Raises ValueError (and loads nothing) if an id is not in 0..255 or a timestamp not in
        0..2**48-1.
        """
        for stream, timestamp in streams.items():
            if len(stream) != 3 or not all(0 <= i <= 255 for i in stream):
                raise ValueError(f"a signing stream is 3 ids in 0..255, got {stream!r}")
            if not 0 <= timestamp <= MAX_TIMESTAMP:
                raise ValueError(f"a signing timestamp is in 0..2**48-1, got {timestamp!r}")
        for stream, timestamp in streams.items():
            last = self._last.get(stream)
            if last is None:
                self._restored.add(stream)
            if last is None or timestamp > last:
                self._last[stream] = timestamp

    def check(self, raw: bytes, now: int | None = None) -> str | None:
        """None if the frame is good, else the reason: unsigned, bad_signature, replayed."""
        if not is_signed(raw):
            return "unsigned"
        body, sig = raw[:-6], raw[-6:]
        if signature_of(self._secret, body) != sig:
            return "bad_signature"  # nothing is remembered of a forgery
        link_id = raw[-13]
        timestamp = int.from_bytes(raw[-12:-6], "little")
        stream = (link_id, raw[5], raw[6])
        last = self._last.get(stream)
        if last is not None and timestamp <= last:
            return "replayed"
        new = last is None or stream in self._restored
        if new and now is not None and timestamp + NEW_STREAM_MAX_AGE < now:
            return "replayed"
        self._last[stream] = timestamp
        if self._restored:
            self._restored.discard(stream)
        return None
