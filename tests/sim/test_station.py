"""The guidance station's sans-IO core: counting, duplicates, order, gaps, CSV, scoring."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.evaluation.report import to_json
from mavtrack.geodesy import enu_rotation, enu_to_geodetic
from mavtrack.mavlink import (
    Codec,
    Message,
    TrackStatus,
    covariance_to_upper_triangle,
    dialect,
    track_estimate,
)
from mavtrack.sim.scenario import target_mover, truth
from mavtrack.sim.station import (
    CSV_COLUMNS,
    EstimateCsvWriter,
    Station,
    csv_row,
    format_estimate,
    score,
)
from mavtrack.sim.truth_csv import TruthRecord

WALL_USEC = 1_765_000_000_000_000  # a plausible wall-clock time
COVARIANCE = np.diag([4.0, 9.0, 16.0, 25.0, 36.0, 49.0])  # sd 2, 3, 4, 5, 6, 7


def estimate(**overrides: Any) -> Message:
    fields: dict[str, Any] = {
        "time_usec": 1_000_000,
        "target_id": 1,
        "lat": -353632610,
        "lon": 1491652300,
        "alt_m": 1000.0,
        "vel_east_mps": 69.4592,
        "vel_north_mps": -393.9231,
        "vel_up_mps": 0.5,
        "speed_mps": 400.0,
        "course_rad": math.radians(170.0),
        "covariance": covariance_to_upper_triangle(COVARIANCE),
        "maneuver": False,
        "nis": 2.5,
        "window_statistic": 12.0,
        "status": TrackStatus.TRACKING,
        "update_count": 7,
    }
    fields.update(overrides)
    return track_estimate(**fields)


def heartbeat() -> Message:
    return dialect.MAVLink_heartbeat_message(
        type=dialect.MAV_TYPE_FIXED_WING,
        autopilot=dialect.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode=0,
        custom_mode=0,
        system_status=dialect.MAV_STATE_ACTIVE,
        mavlink_version=3,
    )


def adsb() -> Message:
    return dialect.MAVLink_adsb_vehicle_message(
        ICAO_address=0xC0FFEE,
        lat=-353632610,
        lon=1491652300,
        altitude_type=dialect.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        altitude=1_000_000,
        heading=17000,
        hor_velocity=40000,
        ver_velocity=0,
        callsign=b"TGT00001",
        emitter_type=dialect.ADSB_EMITTER_TYPE_UAV,
        tslc=0,
        flags=0,
        squawk=0,
    )


def feed(station: Station, codec: Codec, *messages: Message, wall_usec: int = WALL_USEC) -> None:
    for m in messages:
        station.receive(codec.encode(m), wall_usec)


# -- counting ---------------------------------------------------------------------------------


def test_counts_messages_by_type_and_source() -> None:
    station = Station()
    tracker, uav = Codec(1, 191), Codec(1, 1)
    feed(station, tracker, heartbeat(), estimate(), adsb(), estimate(time_usec=2_000_000))
    feed(station, uav, heartbeat(), estimate(target_id=9))
    c = station.counters()
    assert c["datagrams"] == 6 and c["frames"] == 6
    assert c["messages"] == {"ADSB_VEHICLE": 1, "HEARTBEAT": 2, "MAVTRACK_TRACK_ESTIMATE": 3}
    assert c["sources"] == {
        "1/1": {"HEARTBEAT": 1, "MAVTRACK_TRACK_ESTIMATE": 1},
        "1/191": {"ADSB_VEHICLE": 1, "HEARTBEAT": 1, "MAVTRACK_TRACK_ESTIMATE": 2},
    }
    # the tracker is the first source heard with a valid estimate: the UAV's is refused
    assert c["estimates"] == 2 and c["estimates_by_target"] == {"1": 2}
    assert c["refused_estimates"] == {"not_tracker": 1}
    assert c["tracker"] == {"sources": ["1/191"], "chosen": "first_heard", "rebinds": 0}
    assert c["targets"]["1"]["status"] == "TRACKING"
    assert c["targets"]["1"]["last_time_usec"] == 2_000_000
    assert [e.wall_time_usec for e in station.estimates] == [WALL_USEC] * 2
    assert (station.estimates[1].system_id, station.estimates[1].component_id) == (1, 191)


def test_decoded_fields_are_recorded() -> None:
    station = Station()
    feed(station, Codec(1, 191), estimate(maneuver=True, status=TrackStatus.COASTING))
    (e,) = station.estimates
    assert e.time_usec == 1_000_000 and e.target_id == 1
    assert e.lat_deg == pytest.approx(-35.363261, abs=1e-9)
    assert e.lon_deg == pytest.approx(149.16523, abs=1e-9)
    assert e.vel_north_mps == pytest.approx(-393.9231, rel=1e-6)  # float32 on the wire
    assert e.maneuver is True and e.status_name == "COASTING" and e.update_count == 7
    assert e.state_sd == pytest.approx((2.0, 3.0, 4.0, 5.0, 6.0, 7.0))
    assert all(math.isnan(p) for p in e.mode_probability)


def test_decode_rejections_are_summed_and_datagrams_counted() -> None:
    station = Station()
    codec = Codec(1, 191)
    good = codec.encode(estimate())
    bad_crc = bytearray(codec.encode(estimate(time_usec=2_000_000)))
    bad_crc[-1] ^= 0xFF
    station.receive(b"not mavlink at all", WALL_USEC)
    station.receive(bytes(bad_crc), WALL_USEC)
    station.receive(good + codec.encode(heartbeat()), WALL_USEC)  # two frames, one datagram
    c = station.counters()
    assert c["datagrams"] == 3 and c["frames"] == 2
    assert c["rejected"]["junk_bytes"] == len(b"not mavlink at all")
    assert c["rejected"]["bad_crc"] == 1 and c["rejected_frames"] == 1
    assert c["estimates"] == 1


def test_duplicates_keep_the_first() -> None:
    station = Station()
    codec = Codec(1, 191)
    feed(station, codec, estimate(lat=-350000000), estimate(lat=-351111111))
    feed(station, codec, estimate(lat=-352222222), estimate(target_id=2))  # other target: new
    c = station.counters()
    assert c["duplicates"] == 2 and c["targets"]["1"]["duplicates"] == 2
    assert c["estimates_by_target"] == {"1": 1, "2": 1}
    assert station.estimates[0].lat_deg_e7 == -350000000
    # every estimate frame is accounted for
    assert c["messages"]["MAVTRACK_TRACK_ESTIMATE"] == c["estimates"] + c["duplicates"]


def test_out_of_order_is_kept_counted_and_does_not_move_the_state() -> None:
    station = Station()
    times = [1_000_000, 3_000_000, 2_000_000, 4_000_000]
    statuses = [TrackStatus.TRACKING, TrackStatus.TRACKING, TrackStatus.LOST, TrackStatus.COASTING]
    feed(
        station,
        Codec(1, 191),
        *(estimate(time_usec=t, status=s) for t, s in zip(times, statuses, strict=True)),
    )
    c = station.counters()
    assert c["out_of_order"] == 1 and c["estimates"] == 4 and c["duplicates"] == 0
    assert [e.time_usec for e in station.estimates] == times
    assert c["targets"]["1"]["status"] == "COASTING"
    feed(station, Codec(1, 191), estimate(time_usec=2_500_000, status=TrackStatus.LOST))
    target = station.counters()["targets"]["1"]
    assert target["status"] == "COASTING" and target["last_time_usec"] == 4_000_000
    assert target["out_of_order"] == 2


def test_gap_is_marked_and_the_station_carries_on() -> None:
    station = Station()  # default gap: 5 s of UAV time
    codec = Codec(1, 191)
    feed(station, codec, estimate(time_usec=1_000_000), estimate(time_usec=6_000_000))  # 5 s: no
    assert station.gaps == []
    feed(
        station,
        codec,
        estimate(time_usec=12_000_001, status=TrackStatus.INITIATING, update_count=1),
        estimate(time_usec=13_000_001, update_count=2),
        estimate(target_id=2, time_usec=40_000_000),  # a new target's first estimate: no gap
    )
    (gap,) = station.gaps
    assert (gap.target_id, gap.start_time_usec, gap.end_time_usec) == (1, 6_000_000, 12_000_001)
    assert gap.duration_s == pytest.approx(6.000001)
    c = station.counters()
    assert c["gaps"] == 1 and c["estimates_by_target"] == {"1": 4, "2": 1}
    assert c["targets"]["1"]["gaps"][0]["end_time_usec"] == 12_000_001
    assert c["targets"]["1"]["status"] == "TRACKING" and c["targets"]["1"]["update_count"] == 2


def test_gap_threshold_is_configurable() -> None:
    station = Station(gap_s=0.5)
    feed(station, Codec(1, 191), estimate(time_usec=1_000_000), estimate(time_usec=2_000_000))
    assert len(station.gaps) == 1
    with pytest.raises(ValueError, match="gap_s"):
        Station(gap_s=0.0)


def test_invalid_estimates_are_counted_not_kept() -> None:
    station = Station()
    feed(
        station,
        Codec(1, 191),
        estimate(lat=910_000_000),
        estimate(alt_m=math.nan),
        estimate(time_usec=5_000_000),
    )
    c = station.counters()
    assert c["invalid_estimates"] == {"not_finite": 1, "position_out_of_range": 1}
    assert c["estimates"] == 1


def test_unknown_status_value_is_named_not_an_error() -> None:
    station = Station()
    feed(station, Codec(1, 191), estimate(status=9))
    assert station.counters()["targets"]["1"]["status"] == "UNKNOWN_9"


def test_heartbeat_is_a_gcs_with_the_station_ids() -> None:
    station = Station()
    (frame,) = Codec(1, 191).decode(station.heartbeat()).frames
    assert frame.name == "HEARTBEAT"
    assert (frame.system_id, frame.component_id) == (255, 190)
    assert frame.message.type == dialect.MAV_TYPE_GCS
    assert frame.message.autopilot == dialect.MAV_AUTOPILOT_INVALID
    assert Codec(1, 191).decode(station.heartbeat()).frames[0].sequence == 1


def test_live_line() -> None:
    station = Station()
    feed(station, Codec(1, 191), estimate(time_usec=123_000_000))
    assert format_estimate(station.estimates[0]) == (
        "target 1 TRACKING t=123.0s lat=-35.36326 lon=149.16523 speed=400.0m/s "
        "course=170.0deg maneuver=0 nis=2.5"
    )


# -- CSV --------------------------------------------------------------------------------------


def test_csv_rows_are_flushed_and_exact(tmp_path: Path) -> None:
    station = Station()
    codec = Codec(1, 191)
    feed(station, codec, estimate(), estimate(time_usec=2_000_000, maneuver=True, nis=math.nan))
    path = tmp_path / "sub" / "estimates.csv"
    writer = EstimateCsvWriter(path)
    for e in station.estimates:
        writer.write(e)
    # still open: a killed station leaves these rows behind
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    writer.close()
    assert tuple(rows[0]) == CSV_COLUMNS and len(rows) == 2 and writer.rows_written == 2
    first, second = rows
    assert first["wall_time_usec"] == str(WALL_USEC)
    assert first["time_usec"] == "1000000" and first["target_id"] == "1"
    assert first["status"] == "TRACKING"
    assert first["lat_deg"] == "-35.3632610" and first["lon_deg"] == "149.1652300"
    assert first["alt_m"] == "1000.0" and first["speed_mps"] == "400.0"
    assert first["vel_north_mps"] == "-393.9231"  # float32's shortest form
    assert float(first["course_deg"]) == pytest.approx(170.0, abs=1e-5)
    assert first["maneuver"] == "0" and second["maneuver"] == "1"
    assert float(first["nis"]) == 2.5 and math.isnan(float(second["nis"]))
    assert first["window_statistic"] == "12.0" and first["update_count"] == "7"
    sds = [float(first[c]) for c in CSV_COLUMNS[-6:]]
    assert sds == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    assert csv_row(station.estimates[0])[0] == str(WALL_USEC)


# -- scoring ----------------------------------------------------------------------------------


def truth_record(cfg: ScenarioConfig, seed: int = 3) -> TruthRecord:
    tr = truth(cfg)
    return TruthRecord(
        cfg,
        seed,
        tr.target.times_s,
        tr.observer.position_enu_m,
        tr.target.position_enu_m,
        tr.target.velocity_enu_mps,
    )


def truth_estimates(
    record: TruthRecord, *, course_offset_deg: float = 0.0, target_id: int = 1, first: int = 1
) -> list[Message]:
    """The truth as MAVTRACK_TRACK_ESTIMATEs, as a perfect tracker would send them (from the
    ``first`` measurement on, like the two-point start): the scorer's frame conversions
    inverted, and maneuver declared exactly over the true turn."""
    o = record.scenario.origin
    geo = enu_to_geodetic(record.target_enu_m, o.latitude_deg, o.longitude_deg, o.altitude_m)
    lat_e7 = np.round(geo.lat_deg * 1e7).astype(np.int64)
    lon_e7 = np.round(geo.lon_deg * 1e7).astype(np.int64)
    # v_local = R_local R_origin^T v_origin, at the position the wire carries
    r_local = enu_rotation(lat_e7 * 1e-7, lon_e7 * 1e-7)
    r_origin = enu_rotation(o.latitude_deg, o.longitude_deg)
    vel_ecef = np.einsum("ji,kj->ki", r_origin, record.target_vel_enu_mps)
    vel_local = np.einsum("kij,kj->ki", r_local, vel_ecef)
    d = math.radians(course_offset_deg)  # turn the horizontal velocity clockwise by d
    ve = vel_local[:, 0] * math.cos(d) + vel_local[:, 1] * math.sin(d)
    vn = -vel_local[:, 0] * math.sin(d) + vel_local[:, 1] * math.cos(d)
    turn = target_mover(record.scenario).turn_interval_s()
    messages = []
    for k in range(first, record.times_s.shape[0]):
        t = float(record.times_s[k])
        maneuver = turn is not None and turn[0] <= t < turn[1]
        messages.append(
            estimate(
                time_usec=round(t * 1e6),
                target_id=target_id,
                lat=int(lat_e7[k]),
                lon=int(lon_e7[k]),
                alt_m=float(geo.alt_m[k]),
                vel_east_mps=float(ve[k]),
                vel_north_mps=float(vn[k]),
                vel_up_mps=float(vel_local[k, 2]),
                speed_mps=float(math.hypot(ve[k], vn[k])),
                course_rad=math.atan2(ve[k], vn[k]) % (2.0 * math.pi),
                maneuver=maneuver,
                nis=3.0,
                window_statistic=15.0,
                update_count=k + 1,
            )
        )
    return messages


@pytest.fixture(scope="module")
def record2(scenario2: ScenarioConfig) -> TruthRecord:
    return truth_record(scenario2)


def received(*message_lists: list[Message]) -> Station:
    station = Station()
    codec = Codec(1, 191)
    for messages in message_lists:
        feed(station, codec, *messages)
    return station


def test_perfect_estimates_score_zero_and_converge_at_once(record2: TruthRecord) -> None:
    station = received(truth_estimates(record2))
    result = score(station.estimates, record2)
    assert result.runs == 1 and result.seed == 3
    err = result.errors
    assert math.isnan(err.course_deg[0, 0])  # no estimate at t = 0 (two-point start)
    # float32 velocity and degE7 (1 cm) position: far inside 0.01 deg and 0.01 m/s
    assert np.max(err.course_deg[0, 1:]) < 0.01
    assert np.max(err.speed_mps[0, 1:]) < 0.01
    assert np.max(err.elevation_deg[0, 1:]) < 0.001
    assert np.max(err.vertical_speed_mps[0, 1:]) < 0.01
    for q in ("course", "speed", "elevation", "total", "vertical_speed"):
        assert result.convergence["before"][q][0] == 1.0  # the first estimate
        assert result.convergence["after"][q][0] == 300.0  # the first step after the turn
    report = to_json(result)
    # scored with the same evaluation as the Monte Carlo runs: every step within tolerance
    assert report["within_tolerance"]["before"] == dict.fromkeys(report["tolerances"], 1.0)
    assert report["error_percentiles"]["maneuver_1"]["course"]["p99"] < 0.01
    assert result.estimates.p is None  # the station never sees a covariance
    assert report["maneuver_flags"]["during"] == 1.0
    assert report["maneuver_flags"]["before"] == 0.0 and report["maneuver_flags"]["after"] == 0.0
    assert report["rmse"]["mean"]["before"]["position_m"] < 0.05
    np.testing.assert_array_equal(result.estimates.accepted[0, 1:], True)
    assert not result.estimates.accepted[0, 0]
    assert result.estimates.nis[0, 5] == 3.0 and result.estimates.statistic[0, 5] == 15.0


def test_estimates_a_little_after_the_truth_times_are_scored_there(record2: TruthRecord) -> None:
    """The standard inputs' estimates are placed by the receiver's clock, milliseconds after
    the reading: 3 ms late, 3 ms further along, they score as the perfect ones; 0.2 s late
    (an ownship fix's time, where coasting estimates are) they are not taken for readings."""
    dt_s = 0.003
    late = record2.__class__(
        **{**record2.__dict__, "times_s": record2.times_s + dt_s,
           "target_enu_m": record2.target_enu_m + record2.target_vel_enu_mps * dt_s}
    )  # fmt: skip
    result = score(received(truth_estimates(late)).estimates, record2)
    assert result.convergence["before"]["total"][0] == 1.0
    assert to_json(result)["rmse"]["mean"]["before"]["position_m"] < 0.05
    off = record2.__class__(**{**record2.__dict__, "times_s": record2.times_s + 0.2})
    with pytest.raises(ValueError, match="right truth file"):
        score(received(truth_estimates(off)).estimates, record2)


def test_a_course_10_deg_off_never_converges_on_course(record2: TruthRecord) -> None:
    station = received(truth_estimates(record2, course_offset_deg=10.0))
    result = score(station.estimates, record2)
    assert np.min(result.errors.course_deg[0, 1:]) > 9.9
    for seg in ("before", "after"):
        assert math.isinf(result.convergence[seg]["course"][0])
        assert math.isinf(result.convergence[seg]["total"][0])
        # the speed is untouched by the turn of the vector: the test tells course apart
        assert math.isfinite(result.convergence[seg]["speed"][0])


def test_scores_the_lowest_target_by_default(record2: TruthRecord) -> None:
    station = received(
        truth_estimates(record2, course_offset_deg=10.0, target_id=7),
        truth_estimates(record2, target_id=4),
    )
    assert score(station.estimates, record2).convergence["before"]["course"][0] == 1.0
    wrong = score(station.estimates, record2, target_id=7)
    assert math.isinf(wrong.convergence["before"]["course"][0])


def test_missing_estimates_are_nan_and_do_not_break_convergence(record2: TruthRecord) -> None:
    messages = truth_estimates(record2)
    del messages[250]  # t = 251 s, inside the straight leg: lost on the way
    result = score(received(messages).estimates, record2)
    assert np.isnan(result.estimates.x[0, 251]).all()
    assert result.convergence["before"]["course"][0] == 1.0  # a gap says nothing either way


def test_nothing_to_score(record2: TruthRecord) -> None:
    with pytest.raises(ValueError, match="no estimates were received"):
        score([], record2)
    station = received(truth_estimates(record2)[:3])
    with pytest.raises(ValueError, match="no estimates of target 5"):
        score(station.estimates, record2, target_id=5)
    off_grid = received([estimate(time_usec=1_500_000), estimate(time_usec=2_500_000)])
    with pytest.raises(ValueError, match="right truth file"):
        score(off_grid.estimates, record2)
