"""What a real link sends besides the stream: each input the pipeline once broke on (issue 11).

Every test here failed on the pipeline before it was built for them: it raised, reset the
track, went blind or grew without bound.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mavtrack import geodesy
from mavtrack.config import ConfigError, TrackerConfig, from_overrides
from mavtrack.mavlink import Codec, dialect
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.service.track_table import TrackTable
from mavtrack.tracker import Track, TrackStatus
from tests.service.conftest import (
    ORIGIN,
    frames,
    measurement_frame,
    observer_enu,
    ownship_frame,
    target_enu,
)

FLT_MAX = 3.4028234663852886e38


def estimates_of(out: list) -> list:
    return [m for m in out if m.get_type() == "MAVTRACK_TRACK_ESTIMATE"]


def feed(
    p: TrackerPipeline,
    raw: bytes,
    address: tuple | None = None,
    now_s: float | None = None,
    *,
    events: list | None = None,
) -> list:
    """The estimates sent for a datagram; the events its frames caused go to ``events``."""
    out = []
    for f in frames(raw):
        decision = p.handle(f, address, now_s)
        out += decision.messages
        if events is not None:
            events += decision.events
    return estimates_of(out)


def error_m(est) -> float:
    """Horizontal distance of an estimate from the true target, metres."""
    true = geodesy.enu_to_geodetic(target_enu(est.time_usec * 1e-6), *ORIGIN)
    enu = geodesy.geodetic_to_enu(est.lat * 1e-7, est.lon * 1e-7, est.alt_m, *true)
    return float(np.hypot(enu[0], enu[1]))


def fly(
    p: TrackerPipeline,
    t0: float,
    t1: float,
    extra=None,
    uav: Codec | None = None,
    events: list | None = None,
) -> list:
    """The synthetic UAV at 5 Hz ownship, 1 Hz measurements; ``extra(t)`` adds datagrams."""
    uav = uav or Codec(1, 1)
    est = []
    for k in range(round(t0 * 5), round(t1 * 5) + 1):
        t = k / 5
        est += feed(p, ownship_frame(uav, t), events=events)
        if extra is not None:
            for raw in extra(t):
                est += feed(p, raw, events=events)
        if k % 5 == 0:
            est += feed(p, measurement_frame(uav, t, np.random.default_rng(k)), events=events)
    return est


def ownship_at(codec: Codec, t: float, *, time_boot_ms: int | None = None, shift_e_m=0.0) -> bytes:
    """A GLOBAL_POSITION_INT of the synthetic UAV at ``t``, optionally stamped or moved."""
    lat, lon, alt = geodesy.enu_to_geodetic(observer_enu(t) + np.array([shift_e_m, 0, 0]), *ORIGIN)
    msg = dialect.MAVLink_global_position_int_message(
        time_boot_ms=round(t * 1000) if time_boot_ms is None else time_boot_ms,
        lat=round(float(lat) * 1e7),
        lon=round(float(lon) * 1e7),
        alt=round(float(alt) * 1000),
        relative_alt=0,
        vx=0,
        vy=2000,
        vz=0,
        hdg=9000,
    )
    return codec.encode(msg)


# -- 1. finite values beyond what a sensor or the wire carries ---------------------------------


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("range_m", 1e22, "range_beyond_limit"),
        ("range_m", FLT_MAX, "range_beyond_limit"),
        ("range_sigma_m", 1e30, "sigma_beyond_limit"),
        ("bearing_sigma_rad", 1e30, "sigma_beyond_limit"),
        ("range_sigma_m", 1e-30, "sigma_below_sensor_limit"),
        ("elevation_sigma_rad", 1e-30, "sigma_below_sensor_limit"),
        ("bearing_rad", 1e20, "bearing_out_of_range"),
    ],
)
def test_extreme_finite_measurements_are_refused_by_name(field, value, reason) -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    fly(p, 0.0, 10.0, uav=uav)
    assert feed(p, measurement_frame(uav, 10.1, None, **{field: value})) == []
    c = p.sources[(1, 1)]
    assert c.rejected[reason] == 1 and c.reconciles()
    after = fly(p, 10.2, 20.0, uav=uav)  # and the track goes on
    assert len(after) == 10 and after[-1].status == TrackStatus.TRACKING


def test_an_estimate_that_cannot_be_built_is_counted_and_the_pipeline_goes_on(monkeypatch) -> None:
    import mavtrack.service.pipeline as pipeline_module

    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    fly(p, 0.0, 5.0, uav=uav)

    def overflow(e):
        raise OverflowError("cannot convert float infinity to integer")

    monkeypatch.setattr(pipeline_module, "estimate_message", overflow)
    assert feed(p, measurement_frame(uav, 5.2, None)) == []
    assert p.lifecycle["estimate_build_errors"] == 1
    monkeypatch.undo()
    assert len(fly(p, 5.4, 10.0, uav=uav)) == 5


def test_a_bug_in_handling_one_frame_is_a_counted_rejection(monkeypatch) -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    fly(p, 0.0, 5.0, uav=uav)

    def boom(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(Track, "process", boom)
    (frame,) = frames(measurement_frame(uav, 5.2, None))
    decision = p.handle(frame)
    assert len(decision.messages) == 0 and decision.rejection == "internal_error"
    c = p.sources[(1, 1)]
    assert c.rejected["internal_error"] == 1 and c.reconciles()
    assert decision.events[-1].kind == "internal_error"
    assert decision.events[-1].detail == "ZeroDivisionError: a bug"


@pytest.mark.parametrize(
    "assignment",
    [
        "filter.sigma_w_mps2=1e200",
        "filter.init_speed_sigma_mps=1e200",
        "filter.imm.sojourn_cv_s=1e-300",
        "service.heartbeat_interval_s=1e-9",
        "service.counters_interval_s=1e-9",
        "service.log_interval_s=0.0",
        "ownship.max_fixes=1000000000000",
        "validation.max_future_s=inf",
        "track.lost_after_s=nan",
    ],
)
def test_config_values_that_overflow_or_make_no_sense_are_refused_by_key(assignment) -> None:
    key = assignment.split("=")[0]
    with pytest.raises(ConfigError) as err:
        from_overrides(TrackerConfig, [assignment])
    assert key in str(err.value)


# -- 2. stale copies, 3. glitched clocks and GPS jumps ------------------------------------------


def test_a_flood_of_stale_copies_neither_restarts_nor_blinds_the_tracker() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    recorded = [ownship_frame(uav, k / 5) for k in range(0, 300)]  # the first minute, recorded
    rng = np.random.default_rng(3)

    def stale(t: float) -> list[bytes]:  # each tick, five copies of fixes minutes old
        return [recorded[i] for i in rng.integers(0, len(recorded), 5)] if t >= 180 else []

    events: list = []
    est = fly(p, 0.0, 300.0, extra=stale, events=events)
    assert len(est) == 301  # every measurement an estimate
    assert "sender_restart" not in [e.kind for e in events]
    assert est[-1].update_count == 301 and error_m(est[-1]) < 30.0
    c = p.sources[(1, 1)]
    assert (
        c.rejected["ownship_timeline_unconfirmed"] + c.rejected["ownship_duplicate_time"] == 5 * 601
        and c.reconciles()
    )


def test_one_fix_stamped_hours_ahead_does_not_lose_the_track() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)

    def glitch(t: float) -> list[bytes]:
        return [ownship_at(uav, t, time_boot_ms=round(t * 1000) + 3 * 3600_000)] if t == 60 else []

    est = fly(p, 0.0, 120.0, extra=glitch, uav=uav)
    statuses = {TrackStatus(e.status) for e in est[1:]}
    assert statuses == {TrackStatus.TRACKING} and len(est) == 121
    assert p.sources[(1, 1)].rejected["ownship_timeline_unconfirmed"] == 1


@pytest.mark.parametrize("jump_m", [1_000.0, 30_000.0, 1_000_000.0])
def test_a_gps_jump_of_a_few_seconds_is_refused_and_puts_no_target_off(jump_m) -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    jumping = [100.0 + k / 5 for k in range(20)]  # 4 s of jumped fixes

    def fixes(t: float) -> list[bytes]:
        return [ownship_at(uav, t, shift_e_m=jump_m)] if t in jumping else []

    est = []
    for k in range(0, 200 * 5 + 1):
        t = k / 5
        if t not in jumping:
            est += feed(p, ownship_frame(uav, t))
        for raw in fixes(t):
            est += feed(p, raw)
        if k % 5 == 0:
            est += feed(p, measurement_frame(uav, t, np.random.default_rng(k)))
    tracking = [e for e in est if e.status == TrackStatus.TRACKING and e.time_usec > 30e6]
    assert max(error_m(e) for e in tracking) < 100.0  # 75 m without the jump: never off by it
    assert max(e.speed_mps for e in tracking) < 300.0  # no phantom speed (truth: 269 m/s)
    c = p.sources[(1, 1)]
    assert (
        c.rejected["ownship_implausible_motion"] + c.rejected["ownship_timeline_unconfirmed"] == 20
    )
    assert c.rejected["ownship_extrapolation_limit"] <= 4  # the measurements of those 4 s


def test_a_position_jump_that_stays_becomes_the_timeline_after_confirm_s() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    events: list = []
    for k in range(0, 50):
        feed(p, ownship_frame(uav, k / 5), events=events)
    for k in range(50, 120):  # from 10 s on, every fix 500 m east: a reset that stays
        feed(p, ownship_at(uav, k / 5, shift_e_m=500.0), events=events)
    assert [e.kind for e in events] == ["ownship_new_timeline"]
    assert p.vehicles[1].ownship.last_time_s == pytest.approx(23.8)


# -- 4. a second component, 5. the 49.7-day wrap -------------------------------------------------


def test_a_second_component_on_its_own_clock_is_ignored() -> None:
    p = TrackerPipeline(TrackerConfig())
    gimbal = Codec(1, 154)

    def other(t: float) -> list[bytes]:  # booted 1234 s later than the autopilot
        return [ownship_at(gimbal, t, time_boot_ms=max(0, round((t - 1234.0) * 1000)) + 7)]

    events: list = []
    est = fly(p, 0.0, 60.0, extra=other, events=events)
    assert len(est) == 61 and est[-1].update_count == 61
    assert p.sources[(1, 154)].ignored["ownship_other_component"] == 301
    assert not [e for e in events if e.kind == "sender_restart"]


def test_another_ownship_component_can_be_chosen() -> None:
    cfg = from_overrides(TrackerConfig, ["ownship.component_id=154"])
    p = TrackerPipeline(cfg)
    est = fly(p, 0.0, 10.0, uav=Codec(1, 154))
    assert len(est) == 11


def test_time_boot_ms_is_unwrapped_after_49_7_days() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    wrap_s = 2**32 / 1000.0
    est = []
    for k in range(0, 120 * 5 + 1):  # two minutes across the wrap, 60 s before it
        t = k / 5
        boot_s = wrap_s - 60.0 + t
        est += feed(p, ownship_at(uav, t, time_boot_ms=round(boot_s * 1000) % 2**32))
        if k % 5 == 0:
            raw = measurement_frame(uav, t, np.random.default_rng(k))
            m = frames(raw)[0].message
            m.time_usec = round(boot_s * 1e6)  # the sensor's uint64 clock does not wrap
            est += feed(p, uav.encode(m))
    assert len(est) == 121
    assert est[-1].status == TrackStatus.TRACKING and est[-1].update_count == 121
    assert p.sources[(1, 1)].rejected.total() == 0


# -- 6. tracks age out, are capped, and idle ones cost nothing -----------------------------------


def test_fresh_target_ids_are_capped_and_aged_out() -> None:
    cfg = TrackerConfig()
    p = TrackerPipeline(cfg)
    uav = Codec(1, 1)
    n = 0

    def false_alarms(t: float) -> list[bytes]:  # 40 fresh ids every 0.2 s for 30 s
        nonlocal n
        if t > 30:
            return []
        n += 40
        return [measurement_frame(uav, t, None, target_id=10_000 + n + i) for i in range(40)]

    est = fly(p, 0.0, 30.0, extra=false_alarms, uav=uav)
    cap = cfg.track.max_tracks_per_vehicle
    assert p.track_count == cap
    # the false alarms make room for each other (each waits 1.3 s for a second measurement
    # at 200/s and 256 places): the real target, past its second, is never evicted
    real = [e for e in est if e.target_id == 1]
    assert len(real) == 31 and real[-1].update_count == 31
    assert p.lifecycle["tracks_evicted"] == n + 1 - cap
    fly(p, 30.2, 45.0, uav=uav)  # lost_after_s later, none of the one-measurement tracks is left
    assert p.vehicles[1].tracks.ids() == [1]
    assert p.lifecycle["tracks_expired_initiating"] == cap - 1


def test_aging_looks_only_at_the_stalest_tracks(monkeypatch) -> None:
    table = TrackTable(max_tracks=10_000)
    cfg = TrackerConfig()
    for target_id in range(5_000):
        track = Track(cfg.filter.params())
        track._pending = type("P", (), {"time_s": 100.0 + target_id * 1e-3})()  # measured once
        table.add(target_id, track)
    reads = 0
    original = Track.last_time_s

    def counted(self):
        nonlocal reads
        reads += 1
        return original.fget(self)

    monkeypatch.setattr(Track, "last_time_s", property(counted))
    assert table.age(101.0, 3.0, 10.0) == []
    assert reads == 1  # the stalest is young enough: nothing else is looked at
    reads = 0
    table.age(110.5, 3.0, 10.0)  # the first 500 are lost (no estimate: never past initiation)
    assert reads == 501 and len(table) == 4_500


# -- 7. bounded counters, 10. sources bound to their address ------------------------------------


def test_65536_forged_source_ids_give_a_bounded_counters_line() -> None:
    p = TrackerPipeline(TrackerConfig())
    fly(p, 0.0, 5.0)
    for system_id in range(256):
        for component_id in range(256):
            for f in frames(ownship_at(Codec(system_id, component_id), 1.0)):
                p.handle(f)
    counters = p.counters()
    line = json.dumps(counters)
    assert len(line) < 20_000, len(line)
    assert len(counters["sources"]) == TrackerConfig().service.max_sources + 1  # + "other"
    totals = p.totals()
    assert totals["received"] == 26 + 6 + 65536  # the UAV's 5 s, then the forgeries
    assert totals["received"] == totals["fused"] + totals["rejected"] + totals["ignored"]
    assert all(c.reconciles() for c in p.sources.values())
    assert len(p.vehicles) == TrackerConfig().service.max_vehicles
    assert 1 in p.vehicles  # the vehicle with a track was not the one evicted


def test_a_stranger_with_the_uavs_ids_from_another_address_is_refused() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav, stranger = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
    codec = Codec(1, 1)
    for k in range(0, 51):
        feed(p, ownship_frame(codec, k / 5), uav, now_s=k / 5)
        if k % 5 == 0:
            feed(p, measurement_frame(codec, k / 5, None), uav, now_s=k / 5)
    moved = measurement_frame(codec, 10.1, None, bearing_rad=0.0)
    assert feed(p, moved, stranger, now_s=10.1) == []
    c = p.sources[(1, 1)]
    assert c.rejected["source_address_mismatch"] == 1 and c.reconciles()
    # a sender silent for rebind_after_s may come back from another port (its router restarted)
    assert len(feed(p, measurement_frame(codec, 11.0, None), stranger, now_s=10.1 + 11.0)) == 0
    assert p.binding.address_of((1, 1)) == stranger and p.binding.rebinds == 1


def test_a_configured_address_never_moves() -> None:
    cfg = from_overrides(TrackerConfig, ['sources.allowed=["1/1@127.0.0.1:40001"]'])
    p = TrackerPipeline(cfg)
    codec = Codec(1, 1)
    feed(p, ownship_frame(codec, 0.0), ("127.0.0.1", 40002), now_s=0.0)
    feed(p, ownship_frame(codec, 0.2), ("127.0.0.1", 40002), now_s=1000.0)
    feed(p, ownship_frame(codec, 0.4), ("127.0.0.1", 40001), now_s=1000.0)
    c = p.sources[(1, 1)]
    assert c.rejected["source_address_mismatch"] == 2 and c.fused == 1


def test_a_malformed_bound_source_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"sources\.allowed"):
        from_overrides(TrackerConfig, ['sources.allowed=["1/1@127.0.0.1:99999"]'])


def test_no_estimate_value_leaves_the_wire_types() -> None:
    # the largest range and sigmas that pass validation still encode
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    fly(p, 0.0, 4.0, uav=uav)
    lim = TrackerConfig().validation
    worst = measurement_frame(
        uav,
        4.2,
        None,
        target_id=2,
        range_m=lim.max_range_m,
        range_sigma_m=lim.max_range_m,
        bearing_sigma_rad=3.14,  # pi and pi/2 as float32 are a little over the limits
        elevation_sigma_rad=1.57,
    )
    out = []
    for f in frames(worst):
        out += p.handle(f).messages
    assert len(out) == 2
    for m in out:
        uav.encode(m)  # raises ValueError if a field does not fit


# -- what a hostile review found after the first round ------------------------------------------


def test_a_burst_of_forged_fixes_spaced_on_their_own_clock_confirms_nothing() -> None:
    # three fixes 20, 25 and 30 s ahead in one datagram "hold" 10 s of their own clock, but
    # not of the receiver's: no new timeline, and the real one goes on
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    est, events = [], []
    for k in range(0, 40 * 5 + 1):
        t, now = k / 5, 1000.0 + k / 5
        est += feed(p, ownship_frame(uav, t), ("127.0.0.1", 40001), now, events=events)
        if k == 50:
            forged = b"".join(
                ownship_at(uav, t, time_boot_ms=round((t + ahead) * 1000)) for ahead in (20, 25, 30)
            )
            est += feed(p, forged, ("127.0.0.1", 40001), now, events=events)
        if k % 5 == 0:
            est += feed(
                p, measurement_frame(uav, t, None), ("127.0.0.1", 40001), now, events=events
            )
    assert [e.kind for e in events if "timeline" in e.kind or "restart" in e.kind] == []
    assert len(est) == 41 and {e.status for e in est[1:]} == {TrackStatus.TRACKING}


def test_new_system_ids_cannot_push_out_a_vehicle_that_is_talking() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    strangers = [Codec(s, 1) for s in range(100, 140)]
    est = []
    for k in range(0, 30 * 5 + 1):
        t = k / 5
        est += feed(p, ownship_frame(uav, t), ("127.0.0.1", 40001), now_s=t)
        for i, c in enumerate(strangers):  # 40 fresh vehicles, each from its own port
            feed(p, ownship_frame(c, t), ("127.0.0.1", 50000 + i), now_s=t)
        if k % 5 == 0:
            est += feed(p, measurement_frame(uav, t, None), ("127.0.0.1", 40001), now_s=t)
    assert len(est) == 31 and est[-1].update_count == 31
    assert len(p.vehicles) == TrackerConfig().service.max_vehicles
    refused = sum(c.rejected["vehicle_table_full"] for c in p.sources.values())
    assert refused == 25 * 151  # 15 strangers got room, the other 25 never did


def test_a_stranger_cannot_flush_the_address_table_or_join_the_vehicle() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav, stranger = ("127.0.0.1", 40001), ("10.6.6.6", 40002)  # another host
    codec = Codec(1, 1)
    for k in range(0, 26):
        feed(p, ownship_frame(codec, k / 5), uav, now_s=k / 5)
    heartbeat = dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    for system_id in range(2, 256):  # 2,032 forged ids, each from its own port: a flood
        for component_id in range(8):
            forged = Codec(system_id, component_id).encode(heartbeat)
            feed(p, forged, ("127.0.0.1", 10000 + system_id * 8 + component_id), now_s=5.1)
    as_uav = feed(p, measurement_frame(codec, 5.2, None), stranger, now_s=5.2)
    as_component = feed(p, measurement_frame(Codec(1, 200), 5.2, None), stranger, now_s=5.2)
    assert as_uav == [] and as_component == []
    assert p.sources[(1, 1)].rejected["source_address_mismatch"] == 1
    assert feed(p, measurement_frame(codec, 5.2, None), uav, now_s=5.2) != []  # still the UAV's


def test_a_restart_after_38_days_up_is_a_restart_not_a_wrap() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    boot0_ms = 3_300_000_000  # 38.2 days
    events: list = []
    for k in range(0, 50):
        feed(p, ownship_at(uav, k / 5, time_boot_ms=boot0_ms + k * 200), events=events)
    est = []
    for k in range(0, 30 * 5):  # it reboots: the boot clock and the sensor's from 0
        t = k / 5
        est += feed(p, ownship_at(uav, t, time_boot_ms=k * 200), events=events)
        if k % 5 == 0:
            est += feed(p, measurement_frame(uav, t, None), events=events)
    assert next(e.kind for e in events) == "sender_restart"
    assert len(est) == 20 and est[-1].status == TrackStatus.TRACKING  # from 10 s on


@pytest.mark.parametrize("late", [4, 5])  # the fix from just before the wrap, or just after
def test_a_late_fix_across_the_wrap_is_put_in_its_place(late) -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    wrap_ms = 2**32
    stamps = [wrap_ms - 1000 + 200 * k for k in range(10)]  # the wrap between k = 4 and 5
    order = list(range(10))
    order[late], order[late + 1] = order[late + 1], order[late]
    for k in order:
        feed(p, ownship_at(uav, k / 5, time_boot_ms=stamps[k] % wrap_ms))
    assert p.sources[(1, 1)].rejected.total() == 0
    times = p.vehicles[1].ownship.times_s
    assert list(times) == pytest.approx([s * 1e-3 for s in stamps])


def test_configured_addresses_must_be_ip_and_match_in_any_spelling() -> None:
    with pytest.raises(ConfigError, match="not an IP address"):
        from_overrides(TrackerConfig, ['sources.allowed=["1/1@localhost"]'])
    cfg = from_overrides(
        TrackerConfig, ['sources.allowed=["1/1@0:0:0:0:0:0:0:1", "2/1@127.0.0.1"]']
    )
    p = TrackerPipeline(cfg)
    feed(p, ownship_frame(Codec(1, 1), 0.0), ("::1", 40001, 0, 0), now_s=0.0)
    feed(p, ownship_frame(Codec(2, 1), 0.0), ("::ffff:127.0.0.1", 40001, 0, 0), now_s=0.0)
    assert p.sources[(1, 1)].fused == 1 and p.sources[(2, 1)].fused == 1


def test_forged_sources_cannot_pin_the_own_counter_places() -> None:
    p = TrackerPipeline(TrackerConfig())
    for system_id in range(100, 140):  # 40 forged vehicles, one fused fix each, heard first
        feed(p, ownship_frame(Codec(system_id, 1), 0.0))
    fly(p, 0.0, 10.0)  # the real UAV, heard after them, gets a place of its own
    assert (1, 1) in p.sources and p.sources[(1, 1)].fused == 51 + 11  # every frame of its own
    totals = p.totals()
    assert totals["received"] == totals["fused"] + totals["rejected"] + totals["ignored"]
    assert all(c.reconciles() for c in p.sources.values())


def test_a_vehicles_components_may_speak_from_ports_of_their_own_not_other_hosts() -> None:
    p = TrackerPipeline(TrackerConfig())
    autopilot, sensor = Codec(1, 1), Codec(1, 154)
    est = []
    for k in range(0, 51):
        t = k / 5
        feed(p, ownship_frame(autopilot, t), ("10.0.0.2", 5000), now_s=t)
        if k % 5 == 0:
            est += feed(p, measurement_frame(sensor, t, None), ("10.0.0.2", 6000), now_s=t)
            feed(p, measurement_frame(Codec(1, 200), t, None, target_id=9), ("10.6.6.6", 7000), t)
    assert len(est) == 11
    assert p.sources[(1, 200)].rejected["source_address_mismatch"] == 11


def test_a_configured_address_binds_its_systems_host() -> None:
    cfg = from_overrides(TrackerConfig, ['sources.allowed=["1/1@10.0.0.2", "1/154"]'])
    p = TrackerPipeline(cfg)
    feed(p, ownship_frame(Codec(1, 1), 0.0), ("10.0.0.2", 5000), now_s=0.0)
    assert feed(p, measurement_frame(Codec(1, 154), 0.1, None), ("10.6.6.6", 7000), 0.1) == []
    assert feed(p, measurement_frame(Codec(1, 154), 0.1, None), ("10.0.0.2", 6000), 0.1) != []
    assert p.sources[(1, 154)].rejected["source_address_mismatch"] == 1


@pytest.mark.parametrize("text", ["1/1@[::1]junk", "1/1@[::1", "1/1@[::1]:0"])
def test_malformed_bracketed_addresses_are_refused(text) -> None:
    with pytest.raises(ConfigError, match=r"sources\.allowed"):
        from_overrides(TrackerConfig, [f'sources.allowed=["{text}"]'])


def test_a_link_silent_across_the_wrap_is_not_a_restart() -> None:
    p = TrackerPipeline(TrackerConfig())
    uav = Codec(1, 1)
    wrap_s = 2**32 / 1000.0
    est, events = [], []
    for k in range(0, 120 * 5 + 1):  # silent from 10 s before the wrap to 20 s after it
        t = k / 5
        boot_s = wrap_s - 60.0 + t
        if wrap_s - 10.0 <= boot_s <= wrap_s + 20.0:
            continue
        fix = ownship_at(uav, t, time_boot_ms=round(boot_s * 1000) % 2**32)
        est += feed(p, fix, events=events)
        if k % 5 == 0:
            m = frames(measurement_frame(uav, t, np.random.default_rng(k)))[0].message
            m.time_usec = round(boot_s * 1e6)
            est += feed(p, uav.encode(m), events=events)
    kinds = [e.kind for e in events]
    assert "sender_restart" not in kinds and "ownship_new_timeline" in kinds
    assert est[-1].time_usec == round((wrap_s + 60.0) * 1e6) and len(est) > 80
