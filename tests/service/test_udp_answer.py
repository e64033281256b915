"""A udpin link answers whom its owner names (issue #11 item 9): a stranger's junk datagram
does not take the return path, a valid frame (with a key: a verified one) does."""

from __future__ import annotations

import asyncio
import hashlib
import socket

import pytest

from mavtrack.mavlink import Codec
from mavtrack.mavlink.signing import SigningKey
from mavtrack.service.clock import wall_usec
from mavtrack.service.udp import UdpLink
from tests.sim.test_station import heartbeat

KEY = SigningKey(hashlib.sha256(b"mavtrack udp answer test").digest())
TIMEOUT_S = 5.0


def _socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)  # loopback delivers within sendto: what was sent is there now
    return sock


def _inbox(sock: socket.socket) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(sock.recv(65536))
        except BlockingIOError:
            return out


async def _answering(signing_key: SigningKey | None) -> dict[str, object]:
    """A tracker and a stranger send to a udpin link whose owner answers the sender of every
    datagram that decoded to a frame; then the link replies."""
    codec = Codec(255, 190, signing_key=signing_key, clock_usec=wall_usec)
    tracker_codec = Codec(1, 191, signing_key=signing_key, clock_usec=wall_usec)
    unsigned = Codec(1, 191)  # the tracker's ids, valid CRC, no key
    async with await UdpLink.open("udpin:127.0.0.1:0") as link:
        dest = link.local_address[:2]
        with _socket() as tracker, _socket() as stranger:
            sent_without_peer = link.send(b"nobody yet")

            async def deliver(sock: socket.socket, data: bytes) -> int:
                sock.sendto(data, dest)
                payload, addr = await asyncio.wait_for(link.recv(), TIMEOUT_S)
                assert addr == sock.getsockname()
                frames = codec.decode(payload).frames
                if frames:  # what the owner does: a valid (verified) frame names the peer
                    link.answer(addr)
                return len(frames)

            await deliver(tracker, tracker_codec.encode(heartbeat()))
            n_junk = await deliver(stranger, b"\xfd junk from a stranger \x00\x01")
            n_unsigned = None  # without a key, an unsigned frame is a valid one
            if signing_key is not None:
                n_unsigned = await deliver(stranger, unsigned.encode(heartbeat()))
            link.send(b"reply 1")
            after_junk = (_inbox(tracker), _inbox(stranger))
            moved = await deliver(stranger, tracker_codec.encode(heartbeat()))  # a valid frame
            link.send(b"reply 2")
            after_valid = (_inbox(tracker), _inbox(stranger))
            return {
                "sent_without_peer": sent_without_peer,
                "n_junk": n_junk,
                "n_unsigned": n_unsigned,
                "after_junk": after_junk,
                "moved": moved,
                "after_valid": after_valid,
                "peer": link.peer,
                "stranger": stranger.getsockname(),
                "counters": link.counters,
            }


def test_junk_does_not_move_the_peer_and_a_valid_frame_does() -> None:
    r = asyncio.run(_answering(None))
    assert r["sent_without_peer"] is False
    assert r["n_junk"] == 0 and r["n_unsigned"] is None
    assert r["after_junk"] == ([b"reply 1"], [])  # to the tracker, not the stranger
    assert r["moved"] == 1 and r["after_valid"] == ([], [b"reply 2"])
    assert r["peer"] == r["stranger"]
    counters = r["counters"]
    assert counters.peer_changes == 1 and counters.send_without_peer == 1  # type: ignore[attr-defined]


def test_with_a_key_an_unsigned_frame_does_not_move_the_peer() -> None:
    r = asyncio.run(_answering(KEY))
    assert r["n_junk"] == 0 and r["n_unsigned"] == 0  # refused: unsigned while a key is set
    assert r["after_junk"] == ([b"reply 1"], [])
    assert r["moved"] == 1 and r["after_valid"] == ([], [b"reply 2"])  # a verified frame


def test_answer_on_a_udpout_link_does_nothing() -> None:
    async def go() -> tuple[bool, object, object, int]:
        async with await UdpLink.open("udpout:127.0.0.1:9") as link:
            before = link.peer
            moved = link.answer(("127.0.0.1", 4242))
            return moved, before, link.peer, link.counters.peer_changes

    moved, before, after, changes = asyncio.run(go())
    assert moved is False and before == after == ("127.0.0.1", 9) and changes == 0


@pytest.mark.parametrize("same", [True, False])
def test_answer_says_whether_the_peer_moved(same: bool) -> None:
    async def go() -> tuple[bool, bool, int]:
        async with await UdpLink.open("udpin:127.0.0.1:0") as link:
            first = link.answer(("127.0.0.1", 5000))
            second = link.answer(("127.0.0.1", 5000 if same else 5001))
            return first, second, link.counters.peer_changes

    first, second, changes = asyncio.run(go())
    assert first is True and second is (not same) and changes == (0 if same else 1)
