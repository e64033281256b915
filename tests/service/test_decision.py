"""``TrackerPipeline.handle`` returns what it decided about the frame, and keeps none of it."""

from __future__ import annotations

import dataclasses
from collections import Counter

import pytest

from mavtrack.config import TrackerConfig, from_overrides
from mavtrack.mavlink import Codec, Frame, dialect
from mavtrack.service.decision import FrameDecision
from mavtrack.service.pipeline import TrackerPipeline
from tests.service.conftest import frames, measurement_frame, ownship_frame


def one(raw: bytes) -> Frame:
    (frame,) = frames(raw)
    return frame


def tracked(p: TrackerPipeline, uav: Codec, until_s: float = 1.0) -> list[FrameDecision]:
    """Ownship fixes at 5 Hz from 0 s to ``until_s``: their decisions."""
    return [p.handle(one(ownship_frame(uav, k / 5))) for k in range(round(until_s * 5) + 1)]


def test_a_fused_measurement_returns_its_estimate_and_messages() -> None:
    p, uav = TrackerPipeline(TrackerConfig()), Codec(1, 1)
    tracked(p, uav)
    d = p.handle(one(measurement_frame(uav, 1.0, None, target_id=7)))
    assert d.fused and d.rejection is None and d.ignored is None
    (estimate,) = d.estimates
    assert estimate.target_id == 7 and estimate.time_usec == 1_000_000
    assert [m.get_type() for m in d.messages] == ["MAVTRACK_TRACK_ESTIMATE", "ADSB_VEHICLE"]
    assert d.messages[0].target_id == 7
    assert p.sources[(1, 1)].fused == 6 + 1


def test_an_ownship_fix_is_fused_with_nothing_to_send() -> None:
    p = TrackerPipeline(TrackerConfig())
    d = p.handle(one(ownship_frame(Codec(1, 1), 0.0)))
    assert d == FrameDecision(fused=True)


@pytest.mark.parametrize(
    ("before_s", "override", "reason"),
    [
        (None, {}, "no_ownship_fix"),  # a measurement before any fix
        (1.0, {"range_m": -1.0}, "range_not_positive"),
        (1.0, {"elevation_sigma_rad": 0.0}, "sigma_not_positive"),
    ],
)
def test_a_rejected_measurement_returns_the_reason_and_nothing_to_send(
    before_s, override, reason
) -> None:
    p, uav = TrackerPipeline(TrackerConfig()), Codec(1, 1)
    if before_s is not None:
        tracked(p, uav, before_s)
    d = p.handle(one(measurement_frame(uav, 1.0, None, **override)))
    assert d.rejection == reason
    assert not d.fused and d.ignored is None
    assert len(d.messages) == len(d.estimates) == 0 and d.events == ()
    assert p.sources[(1, 1)].rejected == {reason: 1}


def test_a_frame_from_another_address_returns_the_binding_refusal() -> None:
    p, uav = TrackerPipeline(TrackerConfig()), Codec(1, 1)
    assert p.handle(one(ownship_frame(uav, 0.0)), ("127.0.0.1", 40001), 0.0).fused
    d = p.handle(one(ownship_frame(uav, 0.2)), ("127.0.0.1", 40002), 0.2)
    assert d == FrameDecision(rejection="source_address_mismatch")


def test_an_outlier_is_rejected_yet_still_reports_its_track() -> None:
    p, uav = TrackerPipeline(TrackerConfig()), Codec(1, 1)
    for k in range(20 * 5 + 1):
        p.handle(one(ownship_frame(uav, k / 5)))
        if k % 5 == 0:
            assert p.handle(one(measurement_frame(uav, k / 5, None))).fused
    p.handle(one(ownship_frame(uav, 20.2)))
    d = p.handle(one(measurement_frame(uav, 20.2, None, range_m=50_000.0)))
    assert d.rejection == "outlier" and not d.fused
    assert len(d.estimates) == 1 and len(d.messages) == 2  # predicted, sent, not fused


def test_an_ignored_frame_returns_its_kind() -> None:
    cfg = from_overrides(TrackerConfig, ['sources.allowed=["1/1", "1/154"]'])
    p = TrackerPipeline(cfg)
    hb = dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    assert p.handle(one(Codec(1, 1).encode(hb))) == FrameDecision(ignored="HEARTBEAT")
    stranger = p.handle(one(ownship_frame(Codec(7, 1), 0.0)))
    assert stranger == FrameDecision(ignored="source_not_allowed")
    gimbal = p.handle(one(ownship_frame(Codec(1, 154), 0.0)))
    assert gimbal == FrameDecision(ignored="ownship_other_component")
    assert p.sources[(1, 154)].ignored == {"ownship_other_component": 1}


def test_the_frame_that_starts_a_track_returns_the_event_and_the_next_does_not() -> None:
    p, uav = TrackerPipeline(TrackerConfig()), Codec(1, 1)
    assert all(d.events == () for d in tracked(p, uav))
    started = p.handle(one(measurement_frame(uav, 1.0, None, target_id=3)))
    assert [(e.kind, e.source, e.target_id, e.time_s) for e in started.events] == [
        ("track_started", (1, 1), 3, 1.0)
    ]
    for k in range(6, 11):  # the next frames: fixes from 1.2 s to 2.0 s, then a measurement
        assert p.handle(one(ownship_frame(uav, k / 5))).events == ()
    again = p.handle(one(measurement_frame(uav, 2.0, None, target_id=3)))
    assert again.fused and again.events == ()


def test_the_frame_that_makes_room_returns_the_eviction() -> None:
    p = TrackerPipeline(from_overrides(TrackerConfig, ["service.max_vehicles=1"]))
    silence_s = TrackerConfig().track.lost_after_s
    assert p.handle(one(ownship_frame(Codec(1, 1), 0.0)), ("127.0.0.1", 1), 0.0).fused
    refused = p.handle(one(ownship_frame(Codec(2, 1), 0.0)), ("127.0.0.1", 2), 1.0)
    assert refused.rejection == "vehicle_table_full" and refused.events == ()
    d = p.handle(one(ownship_frame(Codec(2, 1), 0.2)), ("127.0.0.1", 2), silence_s + 1.0)
    assert d.fused and [(e.kind, e.source) for e in d.events] == [("vehicle_evicted", (1, 0))]


def test_an_estimate_that_cannot_be_built_is_in_the_estimates_not_the_messages(
    monkeypatch,
) -> None:
    import mavtrack.service.pipeline as pipeline_module

    p, uav = TrackerPipeline(TrackerConfig()), Codec(1, 1)
    tracked(p, uav)

    def overflow(e):
        raise OverflowError("cannot convert float infinity to integer")

    monkeypatch.setattr(pipeline_module, "estimate_message", overflow)
    d = p.handle(one(measurement_frame(uav, 1.0, None)))
    assert d.fused and len(d.estimates) == 1 and len(d.messages) == 0
    assert [e.kind for e in d.events] == ["track_started", "estimate_not_built"]
    assert d.events[-1].detail == "OverflowError: cannot convert float infinity to integer"


def test_the_decisions_add_up_to_the_counters() -> None:
    p, uav = TrackerPipeline(TrackerConfig()), Codec(1, 1)
    hb = dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    decisions = [p.handle(one(measurement_frame(uav, 0.0, None)))]  # before any fix
    for k in range(12 * 5 + 1):
        t = k / 5
        decisions.append(p.handle(one(ownship_frame(uav, t))))
        decisions.append(p.handle(one(uav.encode(hb))))
        if k % 5 == 0:
            decisions.append(p.handle(one(measurement_frame(uav, t, None))))
            decisions.append(p.handle(one(measurement_frame(uav, t, None))))  # a duplicate
    for d in decisions:  # each frame one outcome, as counted
        assert d.fused + (d.rejection is not None) + (d.ignored is not None) == 1, d
    c = p.sources[(1, 1)]
    assert c.fused == sum(d.fused for d in decisions) == 61 + 13
    assert c.rejected == Counter(d.rejection for d in decisions if d.rejection is not None)
    assert c.rejected == {"no_ownship_fix": 1, "duplicate": 13}
    assert c.ignored == Counter(d.ignored for d in decisions if d.ignored is not None)
    assert p.estimates_sent == sum(len(d.estimates) for d in decisions) == 13
    assert c.received == len(decisions) and c.reconciles()


def test_the_pipeline_keeps_no_decision_to_poll() -> None:
    p = TrackerPipeline(TrackerConfig())
    p.handle(one(ownship_frame(Codec(1, 1), 0.0)))
    for name in ("last_rejection", "last_fused", "last_estimates", "events", "drain_events"):
        assert not hasattr(p, name), name


def test_a_decision_is_frozen() -> None:
    d = FrameDecision(rejection="duplicate")
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.rejection = None  # type: ignore[misc]
    assert len(d.messages) == len(d.estimates) == 0 and d.events == () and not d.fused


def test_the_decisions_that_send_nothing_are_shared_and_still_counted() -> None:
    # an ignored kind, an early rejection and a fused fix without events: one object each,
    # handed out again; every frame still counted once; a decision with events is its own
    p, uav, home = TrackerPipeline(TrackerConfig()), Codec(1, 1), ("127.0.0.1", 40001)
    hb = dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    first, again = (p.handle(one(uav.encode(hb)), home, 0.0) for _ in range(2))
    assert first is again and first == FrameDecision(ignored="HEARTBEAT")
    away = ("127.0.0.1", 40002)
    wrong = [p.handle(one(ownship_frame(uav, 0.0)), away, 0.0) for _ in range(2)]
    assert wrong[0] is wrong[1] and wrong[0] == FrameDecision(rejection="source_address_mismatch")
    fixes = [p.handle(one(ownship_frame(uav, k / 5)), home, k / 5) for k in range(4)]
    assert fixes[1] is fixes[2] is fixes[3] and fixes[1] == FrameDecision(fused=True)
    started = p.handle(one(measurement_frame(uav, 0.6, None, target_id=3)), home, 0.6)
    assert started.events and started.fused and started is not fixes[1]
    src = p.sources[(1, 1)]
    assert (src.received, src.ignored["HEARTBEAT"], src.rejected["source_address_mismatch"]) == (
        9, 2, 2,
    )  # fmt: skip
    assert src.reconciles()
