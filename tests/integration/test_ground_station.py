"""Seen by a stock ground station: the estimate as ADSB_VEHICLE, decoded with plain common.xml.

QGroundControl (ADSBVehicleManager::_handleADSBVehicle) and Mission Planner (MAVLinkInterface)
draw ADSB_VEHICLE as traffic on the map. QGroundControl drops a report with ``tslc`` over 15 s,
creates the traffic only once ADSB_FLAGS_VALID_COORDS is set and then reads ``lat``/``lon``
degE7, ``altitude`` mm, ``heading`` cdeg, ``hor_velocity`` cm/s and ``ver_velocity`` cm/s, each
only with its valid flag, and ``callsign`` as 9 Latin-1 bytes; it keys the traffic by
``ICAO_address``. Mission Planner keys it by ``ICAO_address`` too and takes it from any system.
This test reads the tracker's output the same way with pymavlink's generated ``common`` dialect,
which knows nothing of mavtrack's messages, and gets the estimate back.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common

from mavtrack.config import ScenarioConfig, TrackerConfig
from mavtrack.geodesy import enu_to_geodetic, geodetic_to_ecef
from mavtrack.mavlink import TRACK_ESTIMATE, TRACK_ESTIMATE_ID, Codec
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.sim.uav_plan import UavPlan, plan
from mavtrack.track_status import TrackStatus
from tests.conftest import without_maneuver
from tests.service.conftest import measurement_frame, ownship_frame

QGC_MAX_TIME_SINCE_LAST_SEEN_S = 15  # ADSBVehicleManager's kMaxTimeSinceLastSeen
POSITION = (  # every report
    common.ADSB_FLAGS_VALID_COORDS
    | common.ADSB_FLAGS_VALID_ALTITUDE
    | common.ADSB_FLAGS_VALID_CALLSIGN
)
VELOCITY = (  # once the track's velocity is estimated: not while it is initiating
    common.ADSB_FLAGS_VALID_HEADING
    | common.ADSB_FLAGS_VALID_VELOCITY
    | common.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
)
VALID = POSITION | VELOCITY


def stock_decoder() -> Any:
    """A MAVLink 2 parser of plain common.xml, as a stock client builds it."""
    assert TRACK_ESTIMATE_ID not in common.mavlink_map  # no mavtrack dialect here
    mav = common.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    return mav


@pytest.fixture(scope="module")
def flight(scenario2: ScenarioConfig) -> UavPlan:
    cfg = without_maneuver(scenario2, 0.0)
    run = cfg.run.model_copy(update={"duration_s": 120.0})
    return plan(cfg.model_copy(update={"run": run}), seed=5)


@pytest.fixture(scope="module")
def tracked(flight: UavPlan) -> list[dict[str, Any]]:
    """Per estimate: the tracker's own numbers, its wire estimate, and what `common` decodes."""
    uav, tracker, ours = Codec(1, 1), Codec(1, 191), Codec(0, 0)
    pipeline = TrackerPipeline(TrackerConfig())
    stock = stock_decoder()
    out: list[dict[str, Any]] = []
    for _, message in flight.events:
        (frame,) = uav.decode(uav.encode(message)).frames
        decision = pipeline.handle(frame)
        sent = decision.messages
        if not sent:
            continue
        (estimate,) = decision.estimates
        datagrams = [tracker.encode(m) for m in sent]  # one datagram per message, as serve
        decoded = [stock.parse_buffer(d) or [] for d in datagrams]
        wire = [f.message for d in datagrams for f in ours.decode(d).frames]
        out.append(
            {
                "estimate": estimate,
                "wire": next(m for m in wire if m.get_type() == TRACK_ESTIMATE),
                "stock": [m for msgs in decoded for m in msgs],
            }
        )
    return out


def test_common_alone_decodes_the_traffic_and_skips_our_message(tracked) -> None:
    assert len(tracked) == 121  # one estimate for every measurement
    for row in tracked:
        types = [m.get_type() for m in row["stock"]]
        assert types == [f"UNKNOWN_{TRACK_ESTIMATE_ID}", "ADSB_VEHICLE"]
        adsb = row["stock"][1]
        assert (adsb.get_srcSystem(), adsb.get_srcComponent()) == (1, 191)  # the UAV's system


def test_adsb_vehicle_is_filled_as_qgroundcontrol_reads_it(tracked) -> None:
    for row in tracked:
        adsb = row["stock"][1]
        assert adsb.ICAO_address == TrackerConfig().service.adsb_icao_base + 1
        assert adsb.callsign == "TGT00001"  # 8 characters and the NUL of char[9]
        assert adsb.tslc <= QGC_MAX_TIME_SINCE_LAST_SEEN_S  # else QGC drops the report
        assert adsb.flags & POSITION == POSITION  # QGC creates no traffic without coordinates
        assert adsb.altitude_type == common.ADSB_ALTITUDE_TYPE_GEOMETRIC
        assert adsb.emitter_type == common.ADSB_EMITTER_TYPE_UAV
        assert 0 <= adsb.heading < 36000


def test_the_estimate_comes_back_from_common_alone(tracked) -> None:
    """Position to about a centimetre (degE7 and mm rounding), heading, speed, climb rate."""
    for row in tracked:
        e, wire, adsb = row["estimate"], row["wire"], row["stock"][1]
        # QGroundControl: lat / 1e7, lon / 1e7, altitude / 1e3 (m)
        got = geodetic_to_ecef(adsb.lat / 1e7, adsb.lon / 1e7, adsb.altitude / 1e3)
        exact = geodetic_to_ecef(e.lat_deg, e.lon_deg, e.alt_m)
        assert np.linalg.norm(got - exact) < 0.012
        assert (adsb.lat, adsb.lon) == (wire.lat, wire.lon)
        ve, vn, vu = (float(v) for v in e.vel_local_enu_mps)
        course_deg = math.degrees(math.atan2(ve, vn)) % 360.0
        heading_err = (adsb.heading / 100.0 - course_deg + 180.0) % 360.0 - 180.0
        assert abs(heading_err) <= 0.005 + 1e-9  # cdeg rounding
        assert abs(adsb.hor_velocity / 100.0 - math.hypot(ve, vn)) <= 0.005 + 1e-9
        assert abs(adsb.ver_velocity / 100.0 - vu) <= 0.005 + 1e-9
        assert adsb.hor_velocity / 100.0 == pytest.approx(wire.speed_mps, abs=0.006)


def test_the_traffic_is_where_the_target_is(tracked, flight: UavPlan) -> None:
    """Once converged, what a ground station draws is the target: the estimate of it, not the
    observer or the relative position."""
    truth = flight.truth
    o = truth.scenario.origin
    geo = enu_to_geodetic(truth.target_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    true_ecef = geodetic_to_ecef(geo.lat_deg, geo.lon_deg, geo.alt_m)
    v = truth.target_vel_enu_mps
    for k, row in enumerate(tracked):
        if truth.times_s[k] < 30.0:
            continue
        adsb = row["stock"][1]
        got = geodetic_to_ecef(adsb.lat / 1e7, adsb.lon / 1e7, adsb.altitude / 1e3)
        assert np.linalg.norm(got - true_ecef[k]) < 60.0, k  # 3 km away, 10 m range noise
        course = math.degrees(math.atan2(v[k, 0], v[k, 1])) % 360.0
        assert abs((adsb.heading / 100.0 - course + 180.0) % 360.0 - 180.0) < 3.0, k
        assert abs(adsb.hor_velocity / 100.0 - math.hypot(v[k, 0], v[k, 1])) < 3.0, k


def test_the_flags_say_what_is_known_and_that_it_is_simulated(tracked) -> None:
    """The first estimate of a two-point start is INITIATING (at rest, its velocity a prior):
    position only. From the second on, heading and both speeds are valid. The sim's
    measurements carry MAVTRACK_MEASUREMENT_FLAGS_SIMULATED: every report of the track is
    ADSB_FLAGS_SIMULATED, as common.xml reads it."""
    statuses = [TrackStatus(row["wire"].status) for row in tracked]
    assert statuses[0] is TrackStatus.INITIATING
    assert set(statuses[1:]) == {TrackStatus.TRACKING}
    flags = [row["stock"][1].flags for row in tracked]
    assert flags[0] == POSITION | common.ADSB_FLAGS_SIMULATED
    assert set(flags[1:]) == {VALID | common.ADSB_FLAGS_SIMULATED}


def test_a_real_sensor_s_track_is_not_simulated() -> None:
    """The same measurements without the flag (a real sensor's): no ADSB_FLAGS_SIMULATED, on
    any report, coasting and lost ones included; the velocity flags as for the sim's."""
    uav, tracker = Codec(1, 1), Codec(1, 191)
    pipeline, stock = TrackerPipeline(TrackerConfig()), stock_decoder()
    reports: list[tuple[TrackStatus, int]] = []
    for k in range(30 * 5 + 1):  # ownship at 5 Hz for 30 s, measured at 1 Hz for the first 10
        t = k / 5
        datagrams = [ownship_frame(uav, t)]
        if k % 5 == 0 and t <= 10.0:
            datagrams.append(measurement_frame(uav, t, None))
        for raw in datagrams:
            for f in Codec(0, 0).decode(raw).frames:
                decision = pipeline.handle(f)
                for e, m in zip(decision.estimates, decision.messages[1::2], strict=True):
                    (adsb,) = stock.parse_buffer(tracker.encode(m)) or []
                    reports.append((e.output.status, adsb.flags))
    statuses = [s for s, _ in reports]
    assert statuses == [
        TrackStatus.INITIATING, *[TrackStatus.TRACKING] * 10, TrackStatus.COASTING,
        TrackStatus.LOST,
    ]  # fmt: skip
    assert [f for _, f in reports] == [POSITION, *[VALID] * 12]
