"""The service's own bounds: what cannot be sent is counted, the loop is given back within a
bounded number of frames, and no input makes more than one log line per kind per interval."""

from __future__ import annotations

import asyncio
import itertools

from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec, dialect
from mavtrack.service.serve import YIELD_EVERY, TrackerService, _receive
from tests.service.conftest import measurement_frame, ownship_frame


class FakeOut:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, raw: bytes) -> bool:
        self.sent.append(raw)
        return True


class FakeIn:
    """Hands out the given datagrams, then waits for ever."""

    def __init__(self, datagrams: list[bytes]) -> None:
        self.datagrams = list(datagrams)
        self.answered: list[tuple] = []
        self.peer: tuple | None = None

    async def recv(self) -> tuple[bytes, tuple]:
        if self.datagrams:
            return self.datagrams.pop(0), ("127.0.0.1", 40001)
        await asyncio.Event().wait()
        raise AssertionError("unreachable")

    def pending(self) -> int:
        return len(self.datagrams)

    def answer(self, addr: tuple) -> bool:
        self.answered.append(addr)
        self.peer = addr
        return True


def test_a_message_that_cannot_be_encoded_is_counted_not_raised(capsys) -> None:
    service = TrackerService(TrackerConfig())
    out = FakeOut()
    bad = dialect.MAVLink_heartbeat_message(300, 0, 0, 0, 0, 3)  # type is a uint8
    service.send(bad, out)  # type: ignore[arg-type]
    service.send(bad, out)  # type: ignore[arg-type]
    assert out.sent == [] and service.encode_errors["HEARTBEAT"] == 2
    assert capsys.readouterr().err.count("cannot send HEARTBEAT") == 1  # logged once


def test_a_datagram_packed_with_frames_gives_the_loop_back_every_yield_every_frames() -> None:
    uav = Codec(1, 1)
    packed = b"".join(ownship_frame(uav, k / 5) for k in range(1_000))  # 40 kB, one datagram

    async def run() -> list[int]:
        service = TrackerService(TrackerConfig())
        inbound = FakeIn([packed])
        done: list[int] = []
        handle = service.process_frame

        def counted(frame, address, out):  # type: ignore[no-untyped-def]
            done.append(1)
            return handle(frame, address, out)

        service.process_frame = counted  # type: ignore[method-assign]
        runs: list[int] = []

        async def other_task() -> None:  # a heartbeat, a signal handler: anything else
            while True:
                runs.append(len(done))
                await asyncio.sleep(0)

        receive = asyncio.create_task(_receive(service, inbound, FakeOut()))  # type: ignore[arg-type]
        other = asyncio.create_task(other_task())
        while len(done) < 1_000:
            await asyncio.sleep(0)
        receive.cancel()
        other.cancel()
        assert inbound.answered == [("127.0.0.1", 40001)]
        return runs

    runs = asyncio.run(run())
    frames_between = [b - a for a, b in itertools.pairwise(runs)]
    assert max(frames_between) <= YIELD_EVERY and sum(frames_between) >= 1_000 - YIELD_EVERY


def test_input_driven_log_lines_are_rate_limited(capsys) -> None:
    service = TrackerService(TrackerConfig(), clock_s=lambda: 100.0)  # one instant
    uav = Codec(1, 1)
    out = FakeOut()
    for k in range(11):
        service.process_datagram(ownship_frame(uav, k / 5), out)
    for target_id in range(5_000):  # 5,000 "track_started" events and as many estimates
        service.process_datagram(measurement_frame(uav, 2.0, None, target_id=target_id), out)
    for _ in range(1_000):  # and 1,000 junk datagrams, 1,000 refused measurements
        service.process_datagram(b"\xfd\x01junk", out)
        service.process_datagram(measurement_frame(uav, 2.0, None, range_m=-1.0), out)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) <= 8, lines  # one per kind: event kinds, decode reasons, rejections
    assert service.pipeline.track_count == TrackerConfig().track.max_tracks_per_vehicle


def test_only_the_sender_of_a_fused_frame_takes_the_replies() -> None:
    service = TrackerService(TrackerConfig())
    out = FakeOut()
    uav, stranger = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
    codec = Codec(1, 1)
    inbound = FakeIn([])
    sent = [
        (ownship_frame(codec, 0.0), uav),
        (b"\xfd\x09junk" + bytes(20), stranger),  # junk
        (ownship_frame(codec, 0.2), stranger),  # the UAV's ids from another port: refused
        (ownship_frame(Codec(1, 154), 0.2), uav),  # a valid frame, not fused (a gimbal's)
    ]
    for raw, address in sent:
        if service.process_datagram(raw, out, address):
            service.answer(inbound, address)  # type: ignore[arg-type]
    assert inbound.answered == [uav]


def test_a_tlog_that_cannot_be_written_is_counted_not_fatal(capsys) -> None:
    class FullDisk:
        def write(self, timestamp_usec: int, raw: bytes) -> None:
            raise OSError(28, "No space left on device")

    service = TrackerService(TrackerConfig(), tlog=FullDisk())  # type: ignore[arg-type]
    out = FakeOut()
    codec = Codec(1, 1)
    for k in range(11):
        service.process_datagram(ownship_frame(codec, k / 5), out)
    service.process_datagram(measurement_frame(codec, 2.0, None), out)
    assert service.tlog_errors == 12 + 2  # 12 frames in, the estimate and its ADS-B twin out
    assert len(out.sent) == 2
    assert capsys.readouterr().err.count("cannot write the tlog") == 1
