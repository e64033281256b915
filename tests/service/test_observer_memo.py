"""The observer rotation memo is kept per vehicle: measurements of several vehicles, however
they interleave, each reuse their own vehicle's rotation at a shared fix instant; and what the
memo returns is what the computation gives (the same bytes out as without it)."""

from __future__ import annotations

import io
from contextlib import redirect_stderr

import pytest

from mavtrack.bench.traffic import make_traffic
from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec
from mavtrack.service import pipeline as pipeline_mod
from mavtrack.service.serve import TrackerService

TARGETS, ROUNDS = 4, 12


def _as_system(frames: list[bytes], system_id: int) -> list[bytes]:
    reader, writer = Codec(0, 0), Codec(system_id, 1)
    return [writer.encode(m) for raw in frames for m in reader.decode(raw).messages]


def interleaved() -> list[bytes]:
    """Two vehicles, each a fix then TARGETS measurements at its instant per round; per round
    both fixes first, then the measurements alternating between the vehicles."""
    a = make_traffic(TARGETS, ROUNDS).frames
    b = _as_system(make_traffic(TARGETS, ROUNDS, start_s=1.05, target_base=50).frames, 2)
    per = TARGETS + 1
    out: list[bytes] = []
    for r in range(ROUNDS):
        ra, rb = a[r * per : (r + 1) * per], b[r * per : (r + 1) * per]
        out += [ra[0], rb[0]]
        for ma, mb in zip(ra[1:], rb[1:], strict=True):
            out += [ma, mb]
    return out


class _Wire:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, raw: bytes) -> bool:
        self.sent.append(raw)
        return True


def _serve(datagrams: list[bytes]) -> tuple[TrackerService, list[bytes]]:
    service = TrackerService(TrackerConfig(), clock_s=iter(range(10**9)).__next__)
    wire = _Wire()
    with redirect_stderr(io.StringIO()):
        for d in datagrams:
            service.process_datagram(d, wire, ("127.0.0.1", 14550))  # type: ignore[arg-type]
    return service, wire.sent


def _count_misses(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """How many times the memo worked a rotation out (it replaces the vehicle's memo)."""
    misses = [0]
    memoized = pipeline_mod.TrackerPipeline._observer_rotation

    def counted(self, v, frame, observer_enu_m):  # type: ignore[no-untyped-def]
        before = v.rotation_memo
        rotation = memoized(self, v, frame, observer_enu_m)
        misses[0] += v.rotation_memo is not before
        assert v.rotation_memo is not None and rotation is v.rotation_memo[2]
        return rotation

    monkeypatch.setattr(pipeline_mod.TrackerPipeline, "_observer_rotation", counted)
    return misses


def test_interleaved_vehicles_each_keep_their_rotation(monkeypatch: pytest.MonkeyPatch) -> None:
    misses = _count_misses(monkeypatch)
    service, sent = _serve(interleaved())
    fused = service.pipeline.totals()["fused"]
    assert len(service.pipeline.vehicles) == 2
    assert fused == 2 * ROUNDS * (TARGETS + 1)  # every fix and measurement
    # one rotation per vehicle per fix instant; a single shared memo would miss on every one
    # of the 2 * ROUNDS * TARGETS measurements, as they alternate between the vehicles
    assert misses[0] == 2 * ROUNDS
    assert len(sent) == 2 * 2 * ROUNDS * TARGETS  # two messages per measurement


def test_the_memo_gives_what_the_computation_gives(monkeypatch: pytest.MonkeyPatch) -> None:
    datagrams = interleaved()
    _, fast = _serve(datagrams)

    def no_memo(self, v, frame, observer_enu_m):  # type: ignore[no-untyped-def]
        obs_lat, obs_lon, _ = frame.to_geodetic(observer_enu_m)
        return frame.rotation_to_local(obs_lat, obs_lon)

    monkeypatch.setattr(pipeline_mod.TrackerPipeline, "_observer_rotation", no_memo)
    _, ref = _serve(datagrams)
    assert len(fast) == 2 * 2 * ROUNDS * TARGETS
    assert fast == ref
