"""Sans-IO framing of a MAVLink byte stream (TCP, serial) into packets, one per frame.

UDP hands the codec whole datagrams; TCP and serial hand over whatever bytes arrived, with a
frame split across reads anywhere (a serial radio delivers a few bytes at a time).
:class:`StreamFramer` keeps the bytes between reads and gives back each whole frame (or each
run of junk bytes) as its own packet, so that :meth:`mavtrack.mavlink.Codec.decode` sees on a
stream what it sees on UDP, and one decode path (CRC, signing, rejection counters) serves both.

The framing rule is pymavlink's own (``MAVLink.__parse_char_legacy`` in robust mode, what
``parse_buffer`` and ``mavutil``'s stream connections use): bytes up to the next 0xFD/0xFE are
junk; a frame's length is read from its header (payload length, the signed flag); a frame is
complete when that many bytes are there. Like pymavlink, a frame that then fails its CRC has
consumed its whole length (the next frame is found after it). pymavlink's parser is not used
directly because it decodes while it frames, and the codec must decode once, with its signing
check and its counters; ``tests/mavlink/test_stream_framer.py`` checks the two agree on the
same stream.
"""

from __future__ import annotations

from typing import Final

from mavtrack.mavlink.codec import MAVLINK1_MAGIC, MAVLINK2_MAGIC, packet_length
from mavtrack.mavlink.fastpath import MAGIC_BYTE

_MAGICS: Final = (MAVLINK2_MAGIC, MAVLINK1_MAGIC)

__all__ = ["StreamFramer"]


class StreamFramer:
    """Bytes in (any split), packets out: each a whole frame or a run of junk bytes."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.packets = 0  # packets given back (frames and junk runs)
        self.discarded_partial = 0  # frames cut off by :meth:`reset` (a dropped link)

    @property
    def buffered(self) -> int:
        """Bytes held: the start of a frame still waiting for the rest."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[bytes]:
        """Add ``data``; return every packet now complete, in stream order."""
        buf = self._buf
        buf += data
        out: list[bytes] = []
        start = 0
        while start < len(buf):
            if buf[start] not in _MAGICS:  # junk up to the next magic byte, as pymavlink
                found = MAGIC_BYTE.search(buf, start + 1)  # in C, not a byte at a time
                end = len(buf) if found is None else found.start()
                out.append(bytes(buf[start:end]))
                start = end
                continue
            length = packet_length(bytes(buf[start : start + 3]))
            if length is None or start + length > len(buf):
                break  # the header or the body is still on its way
            out.append(bytes(buf[start : start + length]))
            start += length
        del buf[:start]
        self.packets += len(out)
        return out

    def reset(self) -> int:
        """Forget a partial frame (the link dropped: its rest will never come); its bytes."""
        held = len(self._buf)
        if held:
            self.discarded_partial += 1
        self._buf.clear()
        return held
