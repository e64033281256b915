"""ADSB_VEHICLE's flags: what a ground station may believe of each report.

Position, altitude and callsign are valid on every report; heading, horizontal and vertical
velocity only once the track's velocity is estimated (not while it is INITIATING, nor after a
single-point start's first measurement: both are at rest with a wide prior); SIMULATED when a
measurement flagged MAVTRACK_MEASUREMENT_FLAGS_SIMULATED went into the track, carried to its
coasting and lost reports.
"""

from __future__ import annotations

import numpy as np
import pytest

from mavtrack.config import FilterConfig, TrackerConfig
from mavtrack.mavlink import Codec, MeasurementFlags, dialect
from mavtrack.service.estimates import (
    ADSB_POSITION_FLAGS,
    ADSB_VELOCITY_FLAGS,
    Estimate,
    adsb_flags,
    velocity_estimated,
)
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.track_status import TrackStatus
from mavtrack.tracker import TrackOutput
from tests.service.conftest import frames, measurement_frame, ownship_frame

SIMULATED = dialect.ADSB_FLAGS_SIMULATED
ALL = ADSB_POSITION_FLAGS | ADSB_VELOCITY_FLAGS


def estimate(status: TrackStatus, update_count: int, simulated: bool = False) -> Estimate:
    nan = float("nan")
    out = TrackOutput(
        0.0, status, np.zeros(6), np.eye(6), nan, nan, False, True, False, update_count
    )
    return Estimate(1, 0, out, -35.0, 149.0, 100.0, np.zeros(3), simulated=simulated)


@pytest.mark.parametrize(
    ("status", "update_count", "flags"),
    [
        (TrackStatus.INITIATING, 1, ADSB_POSITION_FLAGS),
        (TrackStatus.TRACKING, 1, ADSB_POSITION_FLAGS),  # a single-point start: at rest
        (TrackStatus.TRACKING, 2, ALL),
        (TrackStatus.COASTING, 5, ALL),  # the last estimate's velocity, carried forward
        (TrackStatus.LOST, 5, ALL),
    ],
)
def test_flags_per_status(status: TrackStatus, update_count: int, flags: int) -> None:
    e = estimate(status, update_count)
    assert velocity_estimated(e.output) is bool(flags & ADSB_VELOCITY_FLAGS)
    assert adsb_flags(e) == flags
    assert adsb_flags(estimate(status, update_count, simulated=True)) == flags | SIMULATED


def reports(p: TrackerPipeline, flags_by_target: dict[int, int]) -> dict[int, list[tuple]]:
    """30 s of ownship at 5 Hz, each target measured at 1 Hz for the first 10 s with its
    flags; per target, (status, ADSB_VEHICLE flags) of every report."""
    uav = Codec(1, 1)
    out: dict[int, list[tuple]] = {t: [] for t in flags_by_target}
    for k in range(30 * 5 + 1):
        t = k / 5
        datagrams = [ownship_frame(uav, t)]
        if k % 5 == 0 and t <= 10.0:
            datagrams += [
                measurement_frame(uav, t, None, target_id=tid, flags=flags)
                for tid, flags in flags_by_target.items()
            ]
        for raw in datagrams:
            for f in frames(raw):
                d = p.handle(f)
                adsb = [m for m in d.messages if m.get_type() == "ADSB_VEHICLE"]
                for e, m in zip(d.estimates, adsb, strict=True):
                    out[e.target_id].append((e.output.status, int(m.flags)))
    return out


def test_the_simulated_flag_is_the_measurements_and_follows_the_track() -> None:
    """Two targets on one UAV: one measured by the sim (flagged), one by a real sensor."""
    got = reports(TrackerPipeline(TrackerConfig()), {1: MeasurementFlags.SIMULATED, 2: 0})
    for target_id, extra in ((1, SIMULATED), (2, 0)):
        rows = got[target_id]
        assert [s for s, _ in rows] == [
            TrackStatus.INITIATING, *[TrackStatus.TRACKING] * 10, TrackStatus.COASTING,
            TrackStatus.LOST,
        ]  # fmt: skip
        assert [f for _, f in rows] == [ADSB_POSITION_FLAGS | extra, *[ALL | extra] * 12]


def test_a_single_point_start_has_no_velocity_until_its_second_measurement() -> None:
    cfg = TrackerConfig(filter=FilterConfig(initiation="single_point"))
    rows = reports(TrackerPipeline(cfg), {1: 0})[1]
    assert rows[0] == (TrackStatus.TRACKING, ADSB_POSITION_FLAGS)
    assert rows[1] == (TrackStatus.TRACKING, ALL)
