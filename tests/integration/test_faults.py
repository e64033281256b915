"""Scenario 2 through faulty links: the UAV, the tracker and the station as real processes, a
fault relay between the UAV and the tracker and another between the tracker and the station.

Both relays drop 20% of the datagrams, duplicate 5%, hold back 10% by up to 10 datagrams and
flip one bit in 1%, in both directions (the HEARTBEATs coming back too). Nothing may crash; no
measurement may be fused twice; the tracker's counters must reconcile exactly with what the
relay says it delivered; the track must converge before the maneuver; the station must
survive its own faulty link (duplicates, reordering, corruption) and still score.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from mavtrack.mavlink import TARGET_MEASUREMENT, TRACK_ESTIMATE, TlogReader
from mavtrack.ownship import FixRejection
from tests.integration.procs import (
    SHORT_DURATION_S,
    SHORT_MANEUVER_S,
    TRACKER_IDS,
    Group,
    before,
    read_truth,
    report,
    table,
    tlog_estimates,
    truth_at,
)
from tests.integration.relay import FORWARD, REVERSE, Faults, RelayThread

SPEED = 25.0
FAULTS = Faults(drop=0.20, duplicate=0.05, reorder=0.10, reorder_window=10, corrupt=0.01)
UAV = (1, 1)
# rejections that only an ownship fix can get; every other reason is a measurement's
OWNSHIP_REASONS = {"ownship_position_invalid", *(r.value for r in FixRejection)}


def run_chain(outdir: Path) -> dict[str, Any]:
    """sim -> relay 1 -> serve -> relay 2 -> station; everything each one counted."""
    with Group(outdir) as group, contextlib.ExitStack() as relays:
        station = group.station("station", 0, "--truth", str(outdir / "truth.csv"))
        to_station = relays.enter_context(
            RelayThread(("127.0.0.1", station.wait_for_port()), FAULTS, seed=2)
        )
        serve = group.serve("serve", 0, to_station.port)
        to_serve = relays.enter_context(
            RelayThread(("127.0.0.1", serve.wait_for_port()), FAULTS, seed=1)
        )
        sim = group.sim("uav", to_serve.port, SPEED)
        assert sim.wait(SHORT_DURATION_S / SPEED + 60.0) == 0, sim.stderr()
        time.sleep(0.5)  # what is in flight
        up = to_serve.stop()  # sends on what it still holds, then stops
        time.sleep(0.5)  # the tracker processes it
        assert serve.stop() == 0, serve.stderr()
        down = to_station.stop()
        time.sleep(0.3)
        assert station.stop(timeout_s=60.0) == 0, station.stderr()
        for p in (sim, serve, station):
            assert "Traceback" not in p.stderr(), p.stderr()
        return {
            "uav": sim.counters(),
            "serve": serve.counters(),
            "station": station.counters(),
            "up": up,
            "down": down,
        }


def received_by_tracker(tlog: Path) -> Counter[str]:
    """The frames the tracker decoded from the UAV, by type, from its own tlog."""
    return Counter(
        r.message.get_type()
        for r in TlogReader(tlog)
        if (r.message.get_srcSystem(), r.message.get_srcComponent()) == UAV
    )


@dataclass
class Fates:
    """What became of each measurement frame the tracker received, read from its tlog: an
    estimate right after the frame means the track processed it."""

    frames: int = 0
    distinct: set[int] = field(default_factory=set)
    processed: list[int] = field(default_factory=list)  # time_usec, in order
    at_last: int = 0  # frames at the time of the last processed one: must be "duplicate"
    before_last: int = 0  # frames before it: "out_of_order" if the ownship allows the check
    late_copies: int = 0  # of those, copies of a processed measurement: "out_of_order"


def measurement_fates(tlog: Path) -> Fates:
    fates = Fates()
    records = list(TlogReader(tlog))
    last: int | None = None
    for k, rec in enumerate(records):
        m = rec.message
        if m.get_type() != TARGET_MEASUREMENT or (m.get_srcSystem(), m.get_srcComponent()) != UAV:
            continue
        t = int(m.time_usec)
        fates.frames += 1
        fates.distinct.add(t)
        nxt = records[k + 1].message if k + 1 < len(records) else None
        if (
            nxt is not None
            and nxt.get_type() == TRACK_ESTIMATE
            and (nxt.get_srcSystem(), nxt.get_srcComponent()) == TRACKER_IDS
            and nxt.time_usec == t
        ):
            assert last is None or t > last, "a measurement processed after a later one"
            fates.processed.append(t)
            last = t
        elif last is not None and t == last:
            fates.at_last += 1
        elif last is not None and t < last:
            fates.before_last += 1
            fates.late_copies += t in fates.processed
    return fates


@pytest.mark.slow
def test_scenario2_through_faulty_links(tmp_path: Path) -> None:
    c = run_chain(tmp_path)
    uav, serve, station, up, down = c["uav"], c["serve"], c["station"], c["up"], c["down"]
    fw, back = up[FORWARD], up[REVERSE]
    print(f"relay UAV->tracker: {fw}\nrelay tracker->UAV: {back}")
    print(f"relay tracker->station: {down[FORWARD]}\nrelay station->tracker: {down[REVERSE]}")
    print(f"serve counters: {serve}")

    # -- the relay between the UAV and the tracker did what it was told, both ways ----------
    assert fw["received"] == uav["datagrams_sent"]  # nothing lost before the relay
    assert fw["dropped"] > 0 and fw["duplicated"] > 0 and fw["reordered"] > 0
    assert fw["corrupted"] > 0
    assert back["received"] > 0 and back["delivered"] > 0  # the tracker's HEARTBEATs came back

    # -- the tracker's counters reconcile exactly with what the relay delivered ------------
    link_in = serve["links"]["in"]
    assert link_in["datagrams_received"] == fw["delivered"]
    assert link_in["datagrams_dropped_overflow"] == 0
    assert serve["datagrams"] == fw["delivered"]  # every datagram received was processed
    # one frame per datagram: the intact ones decode, each corrupted one is rejected
    assert serve["frames"] == fw["delivered"] - fw["delivered_corrupted"]
    assert serve["datagrams"] - serve["frames"] == fw["delivered_corrupted"]
    rejected_frames = sum(n for k, n in serve["decode_rejected"].items() if k != "junk_bytes")
    assert 0 < rejected_frames <= fw["delivered_corrupted"]
    assert set(serve["sources"]) == {"1/1"}
    src = serve["sources"]["1/1"]
    rejected, ignored = src["rejected"], src["ignored"]
    assert src["received"] == serve["frames"]
    assert src["received"] == src["fused"] + sum(rejected.values()) + sum(ignored.values())

    # -- frame by frame, from the tracker's own tlog: nothing fused twice --------------------
    tlog = tmp_path / "serve.tlog"
    got = received_by_tracker(tlog)
    assert sum(got.values()) == serve["frames"]
    assert sum(ignored.values()) == got["HEARTBEAT"] + got["GPS_RAW_INT"]
    sent_estimates = tlog_estimates(tlog, TRACKER_IDS)
    assert len(sent_estimates) == serve["estimates_sent"]
    assert all(e.status != 3 for e in sent_estimates)  # never LOST: one track throughout
    from_measurements = [e for e in sent_estimates if e.status in (0, 1)]  # not COASTING
    fates = measurement_fates(tlog)
    print(
        f"measurements: {uav['messages_sent'][TARGET_MEASUREMENT]} sent, {fates.frames} frames "
        f"received ({len(fates.distinct)} distinct), {len(fates.processed)} processed; "
        f"{fates.at_last} repeats of the latest, {fates.before_last} older than the latest "
        f"({fates.late_copies} copies of processed ones)"
    )
    assert fates.frames == got[TARGET_MEASUREMENT]
    assert fates.frames > len(fates.distinct)  # duplicates did reach the tracker
    assert [e.time_usec for e in from_measurements] == fates.processed
    assert len(set(fates.processed)) == len(fates.processed)  # none processed twice
    # every repeat of the latest processed measurement is rejected as a duplicate, every
    # older copy of a processed one as out of order: that is what stops double fusion
    assert rejected.get("duplicate", 0) == fates.at_last > 0
    assert fates.late_copies <= rejected.get("out_of_order", 0) <= fates.before_last
    # every measurement frame made one estimate or was rejected for a named reason
    measurement_rejections = sum(n for k, n in rejected.items() if k not in OWNSHIP_REASONS)
    outliers = rejected.get("outlier", 0)
    assert fates.frames == len(fates.processed) + measurement_rejections - outliers
    # fused = ownship fixes accepted + measurements accepted (not outliers), each once
    fixes_fused = got["GLOBAL_POSITION_INT"] - sum(rejected.get(k, 0) for k in OWNSHIP_REASONS)
    measurements_fused = len(fates.processed) - outliers
    assert src["fused"] == fixes_fused + measurements_fused
    assert measurements_fused <= len(fates.distinct) <= uav["messages_sent"][TARGET_MEASUREMENT]
    counts = [e.update_count for e in from_measurements]
    assert all(b >= a for a, b in itertools.pairwise(counts))
    assert counts[-1] == measurements_fused  # the track fused each of them exactly once

    # -- the track converges before the maneuver --------------------------------------------
    truth = read_truth(tmp_path)
    sent = report(sent_estimates, truth)  # what a station on a clean link would score
    judged = report(sent_estimates, truth_at(truth, sent_estimates))  # where there is one
    print(f"tracker's estimates, all truth steps: {table(sent)}")
    print(f"tracker's estimates, steps with an estimate: {table(judged)}")
    assert before(judged)["converged_fraction"] == 1.0
    assert before(judged)["median_s"] < SHORT_MANEUVER_S - 30.0
    # the full scoring (missing estimates say nothing either way) agrees
    assert before(sent)["converged_fraction"] == 1.0

    # -- the station survived its own faulty link, and scored -------------------------------
    dn = down[FORWARD]
    print(f"station counters: {station}")
    assert dn["received"] == serve["links"]["out"]["datagrams_sent"]
    assert dn["duplicated"] > 0 and dn["corrupted"] > 0 and dn["reordered"] > 0
    assert station["datagrams"] == dn["delivered"]
    assert station["frames"] == dn["delivered"] - dn["delivered_corrupted"]
    assert station["duplicates"] > 0 and station["out_of_order"] > 0
    assert station["messages"]["MAVTRACK_TRACK_ESTIMATE"] == (
        station["estimates"] + station["duplicates"] + sum(station["invalid_estimates"].values())
    )
    assert serve["links"]["out"]["datagrams_received"] <= down[REVERSE]["delivered"]
    assert serve["links"]["out"]["datagrams_received"] > 0  # the station's HEARTBEATs
    scored = json.loads((tmp_path / "station.json").read_text())
    print(f"station's own table: {table(scored)}; scored {scored['station']['scored']}")
    assert scored["station"]["scored"]["estimates_scored"] > 0.6 * len(fates.processed)
    assert before(scored)["converged_fraction"] == 1.0  # the station's own table
    station_estimates = tlog_estimates(tmp_path / "station.tlog", TRACKER_IDS)
    at_station = report(station_estimates, truth_at(truth, station_estimates))
    print(f"station's estimates, steps with an estimate: {table(at_station)}")
    assert before(at_station)["converged_fraction"] == 1.0
