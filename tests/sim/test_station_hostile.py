"""The station under forgery (issue #11 item 8), sans-IO: only the tracker is believed, at the
address it was first heard from; every table is bounded; scoring never fails for what others
sent."""

from __future__ import annotations

import json

import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.mavlink import Codec, Message
from mavtrack.service.binding import FixedAddress, SourceBinding
from mavtrack.sim.station import (
    MAX_GAPS_PER_TARGET,
    MAX_SOURCES,
    MAX_TARGETS,
    Station,
    score,
    score_targets,
)
from mavtrack.sim.truth_csv import TruthRecord
from tests.sim.test_station import (
    WALL_USEC,
    adsb,
    estimate,
    heartbeat,
    truth_estimates,
    truth_record,
)

TRACKER = ("127.0.0.1", 40000)  # where the tracker's datagrams come from
STRANGER = ("127.0.0.1", 40001)  # another socket on the same host


@pytest.fixture(scope="module")
def record2(scenario2: ScenarioConfig) -> TruthRecord:
    return truth_record(scenario2)


class Wire:
    """Datagrams into one station, each from an address, on a monotonic clock that advances
    10 ms per datagram."""

    def __init__(self, station: Station) -> None:
        self.station = station
        self.now_s = 100.0
        self.from_tracker: list[int] = []  # per datagram: frames of the tracker's

    def send(self, codec: Codec, addr: tuple[str, int], *messages: Message) -> None:
        for m in messages:
            self.now_s += 0.01
            received = self.station.receive(codec.encode(m), WALL_USEC, addr, self.now_s)
            self.from_tracker.append(received.from_tracker)


def test_estimates_from_another_source_are_refused(record2: TruthRecord) -> None:
    wire = Wire(Station())
    real = truth_estimates(record2)
    wire.send(Codec(1, 191), TRACKER, *real[:3])
    forger = Codec(7, 191)  # another component: not the tracker
    wire.send(forger, STRANGER, *truth_estimates(record2, course_offset_deg=10.0)[3:])
    wire.send(forger, TRACKER, estimate(target_id=1, time_usec=round(record2.times_s[5] * 1e6)))
    c = wire.station.counters()
    assert c["refused_estimates"] == {"not_tracker": len(real) - 3 + 1}
    assert c["estimates"] == 3 and c["tracker"]["sources"] == ["1/191"]
    assert wire.from_tracker == [1, 1, 1] + [0] * (len(real) - 2)  # never answered
    c_msgs = c["messages"]["MAVTRACK_TRACK_ESTIMATE"]
    assert c_msgs == c["estimates"] + c["duplicates"] + sum(c["refused_estimates"].values())


def test_the_trackers_ids_from_another_address_are_refused(record2: TruthRecord) -> None:
    wire = Wire(Station())
    tracker, forger = Codec(1, 191), Codec(1, 191)  # the stranger writes the tracker's ids
    wire.send(tracker, TRACKER, estimate(time_usec=1_000_000))  # its first valid estimate: bound
    wire.send(forger, STRANGER, estimate(time_usec=2_000_000, lat=-350000000), heartbeat())
    wire.send(tracker, TRACKER, estimate(time_usec=2_000_000), heartbeat())
    c = wire.station.counters()
    assert c["refused_estimates"] == {"source_address_mismatch": 1}
    assert c["estimates"] == 2 and c["duplicates"] == 0
    assert wire.station.estimates[1].lat_deg_e7 == -353632610  # the tracker's, not the forgery
    assert wire.from_tracker == [1, 0, 0, 1, 1]  # the stranger's heartbeat is not answered
    assert wire.station.trust.binding.address_of((1, 191)) == TRACKER


def test_before_a_valid_estimate_no_frame_is_the_trackers() -> None:
    """Without --tracker: a stranger's HEARTBEAT (or the tracker's own, or an invalid estimate)
    heard first neither chooses the tracker nor binds an address nor may be answered."""
    wire = Wire(Station())
    stranger, tracker = Codec(7, 191), Codec(1, 191)
    wire.send(stranger, STRANGER, heartbeat(), adsb())
    wire.send(tracker, TRACKER, heartbeat(), estimate(lat=910_000_000))  # invalid
    chosen_before = wire.station.counters()["tracker"]["sources"]
    wire.send(tracker, TRACKER, estimate(), heartbeat())  # chosen and bound: answered
    wire.send(stranger, STRANGER, heartbeat())
    wire.send(tracker, STRANGER, heartbeat())  # the tracker's ids from another address
    assert wire.from_tracker == [0, 0, 0, 0, 1, 1, 0, 0]
    c = wire.station.counters()
    assert chosen_before == [] and c["tracker"]["sources"] == ["1/191"] and c["estimates"] == 1
    assert c["invalid_estimates"] == {"position_out_of_range": 1}
    assert len(wire.station.trust.binding) == 1  # the tracker's address, no stranger's


def test_a_strangers_heartbeat_with_a_configured_trackers_ids_binds_nothing() -> None:
    """--tracker 1/191 (no address): a stranger who speaks first as 1/191, and keeps repeating
    its HEARTBEAT, does not lock the real tracker's estimates out; nor does an invalid
    estimate bind."""
    wire = Wire(Station(trackers={(1, 191): None}))
    forger, tracker = Codec(1, 191), Codec(1, 191)
    wire.send(forger, STRANGER, heartbeat(), estimate(lat=910_000_000))
    for k in range(1, 4):
        wire.send(tracker, TRACKER, estimate(time_usec=k * 1_000_000))
        wire.send(forger, STRANGER, heartbeat())  # every 10 ms: far less than rebind_after_s
    wire.send(forger, STRANGER, estimate(time_usec=9_000_000, lat=910_000_000))
    c = wire.station.counters()
    assert c["estimates"] == 3 and c["refused_estimates"] == {"source_address_mismatch": 1}
    assert c["invalid_estimates"] == {"position_out_of_range": 1}
    assert wire.from_tracker == [0, 0, 1, 0, 1, 0, 1, 0, 0]
    assert wire.station.trust.binding.address_of((1, 191)) == TRACKER


def test_a_full_address_table_is_counted_under_its_own_name() -> None:
    station = Station(trackers={(1, 191): None, (2, 191): None})
    station.trust.binding = SourceBinding(max_entries=1)  # room for one tracker's address
    wire = Wire(station)
    wire.send(Codec(1, 191), TRACKER, estimate())
    wire.send(Codec(2, 191), STRANGER, estimate(target_id=2))  # the first is alive: no room
    c = station.counters()
    assert c["refused_estimates"] == {"source_table_full": 1} and c["estimates"] == 1
    assert wire.from_tracker == [1, 0]


def test_forged_estimates_sent_ahead_do_not_make_the_real_ones_duplicates(
    record2: TruthRecord,
) -> None:
    wire = Wire(Station())
    real = truth_estimates(record2)
    wire.send(Codec(1, 191), TRACKER, *real[:10])
    forged = truth_estimates(record2, course_offset_deg=10.0)[10:]  # every grid time to come
    wire.send(Codec(1, 191), STRANGER, *forged)
    wire.send(Codec(1, 191), TRACKER, *real[10:])
    c = wire.station.counters()
    assert c["duplicates"] == 0 and c["estimates"] == len(real)
    assert c["refused_estimates"] == {"source_address_mismatch": len(forged)}
    result = score(wire.station.estimates, record2)
    assert result.convergence["before"]["course"][0] == 1.0  # the real track, not 10 deg off


def test_fifty_thousand_forged_target_ids_leave_the_tables_bounded() -> None:
    wire = Wire(Station())
    tracker = Codec(1, 191)
    wire.send(tracker, TRACKER, estimate(target_id=1))
    forger = Codec(1, 191)
    for k in range(50_000):  # from the stranger's socket: refused outright
        wire.send(forger, STRANGER, estimate(target_id=1000 + k, time_usec=2_000_000))
        if k % 100 == 0:  # the tracker's 1 Hz HEARTBEAT keeps its address (10 ms a datagram)
            wire.send(tracker, TRACKER, heartbeat())
    c = wire.station.counters()
    assert c["refused_estimates"] == {"source_address_mismatch": 50_000}
    assert list(c["targets"]) == ["1"] and len(wire.station.estimates) == 1
    assert len(json.dumps(c)) < 3_000


def test_target_ids_of_the_trackers_own_source_are_bounded() -> None:
    """The worst case: the forger is taken for the tracker (it spoke first, or the tracker
    itself is faulty). Targets, counters and the JSON line stay bounded."""
    wire = Wire(Station())
    codec = Codec(1, 191)
    for k in range(50_000):
        wire.send(codec, TRACKER, estimate(target_id=k, time_usec=1_000_000 + k))
    c = wire.station.counters()
    assert len(wire.station.targets) == MAX_TARGETS == len(c["targets"])
    assert c["refused_estimates"] == {"targets_over_limit": 50_000 - MAX_TARGETS}
    assert len(wire.station.estimates) == MAX_TARGETS
    size = len(json.dumps(c))
    print(f"counters JSON with {MAX_TARGETS} targets: {size} bytes")
    assert size < 100_000


def test_fifty_thousand_sources_are_counted_in_a_bounded_table() -> None:
    wire = Wire(Station())
    for k in range(50_000):
        wire.send(Codec(1 + k // 250, k % 250), STRANGER, heartbeat())
    c = wire.station.counters()
    assert len(c["sources"]) == MAX_SOURCES + 1
    assert c["sources"]["other"] == {"HEARTBEAT": 50_000 - MAX_SOURCES}
    assert sum(sum(n.values()) for n in c["sources"].values()) == c["frames"] == 50_000
    assert len(json.dumps(c)) < 5_000
    wire.send(Codec(1, 191), TRACKER, estimate())  # the tracker, heard last: still its own
    assert wire.station.counters()["sources"]["1/191"] == {"MAVTRACK_TRACK_ESTIMATE": 1}


def test_gaps_are_counted_and_the_last_kept() -> None:
    station = Station(gap_s=1.0)
    codec = Codec(1, 191)
    for k in range(100):  # a gap of 2 s before every estimate but the first
        station.receive(codec.encode(estimate(time_usec=k * 2_000_000)), WALL_USEC)
    target = station.counters()["targets"]["1"]
    assert target["gaps_total"] == 99 and station.counters()["gaps"] == 99
    assert len(target["gaps"]) == MAX_GAPS_PER_TARGET
    assert target["gaps"][-1]["end_time_usec"] == 99 * 2_000_000  # the latest are kept
    assert len(station.gaps) <= 64


def test_a_forged_target_0_does_not_stop_the_scoring(record2: TruthRecord) -> None:
    """Even from the tracker's own source (a forger who cannot be told apart): the main report
    is the target with the most estimates on truth times, the forged one is listed."""
    station = Station()
    codec = Codec(1, 191)
    for m in truth_estimates(record2):
        station.receive(codec.encode(m), WALL_USEC)
    station.receive(codec.encode(estimate(target_id=0, time_usec=1_500_000)), WALL_USEC)
    station.receive(codec.encode(estimate(target_id=0, time_usec=2_000_000)), WALL_USEC)
    main, *others = score_targets(station.estimates, record2)
    assert main.target_id == 1 and main.result is not None
    assert main.result.convergence["before"]["total"][0] == 1.0
    ((other),) = others
    assert (other.target_id, other.estimates, other.on_truth_times) == (0, 2, 1)
    assert other.result is not None  # one estimate on a truth time: scored, and listed
    assert score(station.estimates, record2).convergence["before"]["total"][0] == 1.0


def test_a_target_that_cannot_be_scored_is_reported(
    record2: TruthRecord, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mavtrack.sim.station.scoring as scoring

    station = Station()
    codec = Codec(1, 191)
    for tid in (1, 2):
        for m in truth_estimates(record2, target_id=tid)[: 50 * tid]:
            station.receive(codec.encode(m), WALL_USEC)
    real_evaluate = scoring._evaluate

    def failing(mine, truth, step_of, target_id):  # type: ignore[no-untyped-def]
        if target_id == 2:
            raise ValueError("singular")
        return real_evaluate(mine, truth, step_of, target_id)

    monkeypatch.setattr(scoring, "_evaluate", failing)
    main, other = score_targets(station.estimates, record2)
    assert main.target_id == 1 and main.result is not None  # target 2 has more, but failed
    assert (other.target_id, other.result, other.error) == (2, None, "singular")
    with pytest.raises(ValueError, match="singular"):
        score_targets(station.estimates, record2, target_id=2)  # named: our failure


def test_the_truth_is_indexed_once_per_scoring(
    record2: TruthRecord, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mavtrack.sim.station.scoring as scoring

    station = Station()
    codec = Codec(1, 191)
    for tid in (1, 2, 3):
        for m in truth_estimates(record2, target_id=tid)[: 10 * tid]:
            station.receive(codec.encode(m), WALL_USEC)
    real_step_of = scoring._step_of
    calls: list[int] = []

    def counted(truth: TruthRecord) -> dict[int, int]:
        calls.append(1)
        return real_step_of(truth)

    monkeypatch.setattr(scoring, "_step_of", counted)
    scores = score_targets(station.estimates, record2)
    assert [s.target_id for s in scores] == [3, 2, 1] and len(calls) == 1
    score(station.estimates, record2)
    score(station.estimates, record2, target_id=1)
    assert len(calls) == 3


def test_nothing_scoreable_is_an_error(record2: TruthRecord) -> None:
    station = Station()
    station.receive(Codec(1, 191).encode(estimate(time_usec=1_500_000)), WALL_USEC)
    with pytest.raises(ValueError, match="right truth file"):
        score_targets(station.estimates, record2)
    with pytest.raises(ValueError, match="no estimates were received"):
        score_targets([], record2)
    with pytest.raises(ValueError, match="no estimates of target 9"):
        score_targets(station.estimates, record2, target_id=9)


def test_configured_trackers_and_a_fixed_address() -> None:
    station = Station(trackers={(1, 191): FixedAddress("127.0.0.1", 40000), (2, 191): None})
    wire = Wire(station)
    wire.send(Codec(7, 191), STRANGER, estimate())  # first heard, but not a tracker
    wire.send(Codec(1, 191), STRANGER, estimate())  # the tracker's ids, not its address
    wire.send(Codec(1, 191), TRACKER, estimate())
    wire.send(Codec(2, 191), STRANGER, estimate(target_id=2))  # bound where first heard
    wire.send(Codec(2, 191), TRACKER, estimate(target_id=2, time_usec=2_000_000))
    c = station.counters()
    assert c["refused_estimates"] == {"not_tracker": 1, "source_address_mismatch": 2}
    assert c["estimates_by_target"] == {"1": 1, "2": 1}
    assert c["tracker"] == {"sources": ["1/191", "2/191"], "chosen": "configured", "rebinds": 0}
    assert wire.from_tracker == [0, 0, 1, 1, 0]


def test_a_silent_tracker_may_come_back_from_another_port() -> None:
    wire = Wire(Station(rebind_after_s=10.0))
    codec = Codec(1, 191)
    wire.send(codec, TRACKER, estimate(time_usec=1_000_000))
    wire.send(codec, STRANGER, estimate(time_usec=2_000_000))  # 10 ms later: refused
    wire.now_s += 10.0  # the tracker restarted and is silent for more than 10 s
    wire.send(codec, STRANGER, estimate(time_usec=3_000_000))  # its new socket
    c = wire.station.counters()
    assert c["estimates"] == 2 and c["refused_estimates"] == {"source_address_mismatch": 1}
    assert c["tracker"]["rebinds"] == 1


def test_decisions_are_reported_and_an_address_needs_a_clock() -> None:
    station = Station()
    codec = Codec(1, 191)
    (frame,) = codec.decode(codec.encode(estimate())).frames
    first = station.handle(frame, WALL_USEC, TRACKER, 1.0)
    again = station.handle(frame, WALL_USEC, TRACKER, 1.0)
    elsewhere = station.handle(frame, WALL_USEC, STRANGER, 1.0)
    assert (first.outcome, first.from_tracker, first.estimate) == (
        "recorded",
        True,
        station.estimates[0],
    )
    assert (again.outcome, again.from_tracker) == ("duplicate", True)
    assert (elsewhere.outcome, elsewhere.from_tracker) == ("source_address_mismatch", False)
    with pytest.raises(ValueError, match="monotonic_s"):
        station.receive(codec.encode(estimate()), WALL_USEC, TRACKER)
    with pytest.raises(ValueError, match="max_targets"):
        Station(max_targets=0)
    with pytest.raises(ValueError, match="max_sources"):
        Station(max_sources=0)
    with pytest.raises(ValueError, match="max_gaps"):
        Station(max_gaps=-1)
