"""Restarts, coasting, loss, divergence and foreign sources, on the sender's clock."""

from __future__ import annotations

import math

import numpy as np

from mavtrack.config import SourcesConfig, TrackerConfig
from mavtrack.filter.health import healthy
from mavtrack.mavlink import Codec
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.tracker import TrackStatus
from tests.service.conftest import frames, measurement_frame, ownship_frame


def feed(p: TrackerPipeline, raw: bytes, events: list | None = None) -> list:
    """The estimates sent for a datagram; the events its frames caused go to ``events``."""
    out = []
    for f in frames(raw):
        decision = p.handle(f)
        out += decision.messages
        if events is not None:
            events += decision.events
    return [m for m in out if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"]


def fly(
    p: TrackerPipeline,
    uav: Codec,
    t0: float,
    t1: float,
    measure_until: float,
    events: list | None = None,
    **kw,
) -> list:
    est = []
    for k in range(round(t0 * 5), round(t1 * 5) + 1):
        t = k / 5
        est += feed(p, ownship_frame(uav, t), events)
        if k % 5 == 0 and t <= measure_until:
            est += feed(p, measurement_frame(uav, t, np.random.default_rng(k), **kw), events)
    return est


def kinds(events: list) -> list[str]:
    return [e.kind for e in events]


def test_unmeasured_track_coasts_then_is_lost_then_starts_again() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    events: list = []
    est = fly(p, uav, 0.0, 30.0, measure_until=10.0, events=events)
    statuses = [TrackStatus(e.status) for e in est]
    assert statuses[:2] == [TrackStatus.INITIATING, TrackStatus.TRACKING]
    assert statuses[-2:] == [TrackStatus.COASTING, TrackStatus.LOST]  # one of each, in order
    coasting, lost = est[-2], est[-1]
    assert 13.0 < coasting.time_usec * 1e-6 <= 13.2 and 20.0 < lost.time_usec * 1e-6 <= 20.2
    assert kinds(events) == ["track_started", "track_coasting", "track_lost"]
    assert p.track_count == 0
    again = feed(p, measurement_frame(uav, 30.0, None))
    assert [TrackStatus(e.status) for e in again] == [TrackStatus.INITIATING]
    assert p.sources[(1, 1)].reconciles()


def test_sender_restart_reinitiates_instead_of_diverging() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    before = fly(p, uav, 0.0, 60.0, measure_until=60.0)
    assert TrackStatus(before[-1].status) is TrackStatus.TRACKING
    events: list = []  # the UAV rebooted: its clock is back at 0
    after = fly(p, uav, 0.0, 20.0, measure_until=20.0, events=events)
    # the new timeline is believed once it has held for confirm_s (10 s of its own clock);
    # until then its fixes are unconfirmed and the old track goes on
    assert kinds(events)[:3] == ["sender_restart", "track_dropped", "track_started"]
    assert TrackStatus(after[0].status) is TrackStatus.INITIATING
    assert after[0].time_usec == 10_000_000 and after[-1].update_count == 11
    c = p.sources[(1, 1)]
    assert c.rejected["ownship_timeline_unconfirmed"] == 50  # 0.0 .. 9.8 s at 5 Hz
    # the 10 measurements of those 10 s find no ownship of theirs (or the old track's, later)
    assert c.rejected.total() == 60 and c.reconciles()
    assert after[-1].nis < 20  # a healthy track, not one dragged across the restart


def test_a_diverged_filter_is_dropped_and_started_again(monkeypatch) -> None:
    from mavtrack.tracker import Track

    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    fly(p, uav, 0.0, 10.0, measure_until=10.0)
    monkeypatch.setattr(Track, "healthy", lambda self: False)  # e.g. a covariance gone bad
    events: list = []
    assert fly(p, uav, 10.2, 11.0, measure_until=11.0, events=events) == []
    assert kinds(events) == ["track_diverged"] and p.track_count == 0
    assert p.sources[(1, 1)].rejected["track_diverged"] == 1
    monkeypatch.undo()
    again = fly(p, uav, 11.2, 12.0, measure_until=12.0)
    assert [TrackStatus(e.status) for e in again] == [TrackStatus.INITIATING]


def test_a_gross_outlier_is_gated_and_the_track_goes_on() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    fly(p, uav, 0.0, 20.0, measure_until=20.0)
    wild = fly(p, uav, 20.2, 21.0, measure_until=21.0, range_m=50_000.0)
    assert len(wild) == 1 and wild[0].update_count == 21  # reported, not fused
    assert p.sources[(1, 1)].rejected == {"outlier": 1}
    good = fly(p, uav, 21.2, 22.0, measure_until=22.0)
    assert good[0].update_count == 22


def test_sources_not_allowed_are_ignored_and_counted() -> None:
    cfg = TrackerConfig(sources=SourcesConfig(allowed=("1/1",)))
    p = TrackerPipeline(cfg)
    intruder = Codec(7, 1)
    assert fly(p, intruder, 0.0, 3.0, measure_until=3.0) == []
    assert p.sources[(7, 1)].ignored == {"source_not_allowed": 20}
    assert fly(p, Codec(1, 1), 0.0, 3.0, measure_until=3.0) != []


def test_health_check() -> None:
    x = np.zeros(6)
    p = np.eye(6)
    assert healthy(x, p)
    assert not healthy(x + np.nan, p)
    bad = p.copy()
    bad[0, 1] = 0.5  # not symmetric
    assert not healthy(x, bad)
    neg = p.copy()
    neg[2, 2] = -1.0  # not positive definite
    assert not healthy(x, neg)


def test_coasting_traffic_reports_its_age_and_headings_wrap() -> None:
    import math

    from mavtrack.service.estimates import adsb_message

    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    out = []
    for k in range(0, 30 * 5 + 1):
        t = k / 5
        for f in frames(ownship_frame(uav, t)):
            out += p.handle(f).messages
        if k % 5 == 0 and t <= 10.0:
            for f in frames(measurement_frame(uav, t, None)):
                out += p.handle(f).messages
    adsb = [m for m in out if m.get_type() == "ADSB_VEHICLE"]
    assert adsb[0].tslc == 0 and adsb[-3].tslc == 0  # fresh while measured
    assert [m.tslc for m in adsb[-2:]] == [4, 11]  # coasting at 13.2 s, lost at 20.2 s
    # a course a hair short of 360 deg is heading 0, not a clamped 359.99
    from mavtrack.service.estimates import Estimate
    from mavtrack.tracker import TrackOutput

    o = TrackOutput(0.0, TrackStatus.TRACKING, np.zeros(6), np.eye(6), 0, 0, False, True, False, 1)
    v = np.array([-1e-5, 100.0, 0.0])  # course 359.999994 deg
    north = Estimate(1, 0, o, -35.0, 149.0, 100.0, v)
    assert adsb_message(north, TrackerConfig()).heading == 0
    assert math.isclose(adsb_message(north, TrackerConfig()).hor_velocity, 10000)


def test_an_imm_track_coasts_on_its_own_prediction() -> None:
    from mavtrack.config import FilterConfig

    p = TrackerPipeline(TrackerConfig(filter=FilterConfig(method="imm")))
    est = fly(p, Codec(1, 1), 0.0, 14.0, measure_until=10.0)
    assert TrackStatus(est[-1].status) is TrackStatus.COASTING
    assert np.isfinite(est[-1].lat) and est[-1].update_count == est[-2].update_count
    # it reports the mode mix predicted to its time, drifting toward the chain's stationary one
    coasting, last = np.array(est[-1].mode_probability[:3]), np.array(est[-2].mode_probability[:3])
    assert np.isfinite(coasting).all() and math.isclose(coasting.sum(), 1.0, rel_tol=1e-5)
    stationary = np.array([4 / 6, 1 / 6, 1 / 6])
    assert np.linalg.norm(coasting - stationary) < np.linalg.norm(last - stationary)
