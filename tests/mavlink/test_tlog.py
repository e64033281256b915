"""tlog files: MAVProxy's byte layout, reading back, truncation, and pymavlink's mavlogdump."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pymavlink
import pytest

import mavtrack
from mavtrack.mavlink import (
    Codec,
    MeasurementFlags,
    RejectCounts,
    TlogDefect,
    TlogReader,
    TlogWriter,
    TrackStatus,
    dialect,
    target_measurement,
    track_estimate,
)
from mavtrack.mavlink.generate import GENERATED_DIR
from mavtrack.mavlink.install_dialect import DIALECT_NAME

T0_USEC = 1_765_000_000_000_000  # a plausible wall-clock epoch time in microseconds


def sample_messages() -> list[Any]:
    fields = {
        "alt_m": 512.25,
        "vel_east_mps": -3.5,
        "vel_north_mps": 12.0,
        "vel_up_mps": 0.25,
        "speed_mps": 12.5,
        "course_rad": 6.0,
        "nis": 2.75,
        "window_statistic": 31.5,
    }
    return [
        dialect.MAVLink_heartbeat_message(
            type=dialect.MAV_TYPE_FIXED_WING,
            autopilot=dialect.MAV_AUTOPILOT_GENERIC,
            base_mode=0,
            custom_mode=0,
            system_status=dialect.MAV_STATE_ACTIVE,
            mavlink_version=3,
        ),
        dialect.MAVLink_global_position_int_message(
            time_boot_ms=1500,
            lat=-353_632_610,
            lon=1_491_652_300,
            alt=584_000,
            relative_alt=20_000,
            vx=150,
            vy=-20,
            vz=0,
            hdg=9000,
        ),
        target_measurement(
            time_usec=1_500_000,
            target_id=7,
            range_m=4321.5,
            bearing_rad=0.75,
            elevation_rad=-0.125,
            range_sigma_m=10.0,
            bearing_sigma_rad=0.5,
            elevation_sigma_rad=0.25,
            flags=MeasurementFlags.SIMULATED,
        ),
        track_estimate(
            time_usec=1_500_000,
            target_id=7,
            lat=-353_600_000,
            lon=1_491_700_000,
            covariance=[float(i) for i in range(21)],
            maneuver=True,
            status=TrackStatus.COASTING,
            update_count=42,
            mode_probability=[0.75, 0.25, 0.0, 0.0],
            **fields,
        ),
    ]


def write_sample(path: Path) -> list[bytes]:
    codec = Codec(system_id=1, component_id=1)
    packets = [codec.encode(m) for m in sample_messages()]
    with TlogWriter(path) as log:
        for i, raw in enumerate(packets):
            log.write(T0_USEC + 100_000 * i, raw)
    assert log.closed
    return packets


def test_records_are_big_endian_microseconds_then_the_packet(tmp_path: Path) -> None:
    path = tmp_path / "x.tlog"
    packets = write_sample(path)
    data = path.read_bytes()
    offset = 0
    for i, raw in enumerate(packets):
        (stamp,) = struct.unpack(">Q", data[offset : offset + 8])
        assert stamp == T0_USEC + 100_000 * i
        assert data[offset + 8 : offset + 8 + len(raw)] == raw
        offset += 8 + len(raw)
    assert offset == len(data)


def test_reader_gives_back_timestamps_packets_and_messages(tmp_path: Path) -> None:
    path = tmp_path / "x.tlog"
    packets = write_sample(path)
    reader = TlogReader(path)
    records = list(reader)
    assert [r.timestamp_usec for r in records] == [T0_USEC + 100_000 * i for i in range(4)]
    assert [r.raw for r in records] == packets
    assert [r.message.get_type() for r in records] == [
        "HEARTBEAT",
        "GLOBAL_POSITION_INT",
        "MAVTRACK_TARGET_MEASUREMENT",
        "MAVTRACK_TRACK_ESTIMATE",
    ]
    assert records[2].message.range_m == 4321.5
    assert reader.defect is None and reader.rejected == RejectCounts()
    assert len(list(reader)) == 4  # iterating again re-reads the file


def test_every_cut_through_the_last_record_reports_truncation(tmp_path: Path) -> None:
    path = tmp_path / "x.tlog"
    packets = write_sample(path)
    whole = path.read_bytes()
    last_start = len(whole) - (8 + len(packets[-1]))
    for cut in range(last_start + 1, len(whole)):
        path.write_bytes(whole[:cut])
        reader = TlogReader(path)
        assert [r.raw for r in reader] == packets[:-1], cut
        assert reader.defect == TlogDefect(
            last_start, "truncated", f"only {cut - last_start} bytes of the last record"
        )


def test_garbage_after_a_timestamp_stops_with_not_mavlink(tmp_path: Path) -> None:
    path = tmp_path / "x.tlog"
    packets = write_sample(path)
    size = path.stat().st_size
    with path.open("ab") as f:
        f.write(struct.pack(">Q", T0_USEC) + b"\x00" * 20)
    reader = TlogReader(path)
    assert len(list(reader)) == len(packets)
    assert reader.defect is not None
    assert (reader.defect.offset, reader.defect.reason) == (size, "not_mavlink")


def test_a_corrupt_packet_is_skipped_and_counted(tmp_path: Path) -> None:
    codec = Codec(1, 1)
    good, bad = codec.encode(sample_messages()[0]), bytearray(codec.encode(sample_messages()[2]))
    bad[-2] ^= 0x55
    path = tmp_path / "x.tlog"
    with TlogWriter(path) as log:
        log.write(1, bytes(bad))
        log.write(2, good)
    reader = TlogReader(path)
    assert [r.timestamp_usec for r in reader] == [2]
    assert reader.rejected == RejectCounts(bad_crc=1) and reader.defect is None


def test_writer_flushes_each_record_and_appends(tmp_path: Path) -> None:
    path = tmp_path / "x.tlog"
    raw = Codec(1, 1).encode(sample_messages()[0])
    with TlogWriter(path) as log:
        log.write(5, raw)
        assert path.stat().st_size == 8 + len(raw)  # on disk before close
    with TlogWriter(path, append=True) as log:
        log.write(6, raw)
    assert [r.timestamp_usec for r in TlogReader(path)] == [5, 6]


def test_writer_rejects_what_is_not_one_packet(tmp_path: Path) -> None:
    raw = Codec(1, 1).encode(sample_messages()[0])
    with TlogWriter(tmp_path / "x.tlog") as log:
        for bad in (raw + raw, raw[:-1], b"", b"\x00" + raw[1:]):
            with pytest.raises(ValueError, match="not one MAVLink packet"):
                log.write(1, bad)
        with pytest.raises(ValueError, match="uint64"):
            log.write(-1, raw)
        assert log.records_written == 0


# --- interoperability with pymavlink's own tools --------------------------------------------


def mavlogdump() -> list[str]:
    """The command of pymavlink's mavlogdump: a module from pymavlink 2.4.50 on, before that
    only the ``mavlogdump.py`` script installed beside the interpreter."""
    if importlib.util.find_spec("pymavlink.tools") is not None:
        return [sys.executable, "-m", "pymavlink.tools.mavlogdump"]
    return [sys.executable, str(Path(sys.executable).parent / "mavlogdump.py")]


def pymavlink_overlay(root: Path) -> Path:
    """A pymavlink importable from ``root``: the installed one, file for file (symlinks), with
    real directories for pymavlink/ and dialects/v20/ so the documented install step can add
    our dialect there without touching the shared installation."""
    real = Path(pymavlink.__file__).parent
    levels = [(Path(), "dialects"), (Path("dialects"), "v20"), (Path("dialects", "v20"), None)]
    for rel, real_dir_below in levels:
        (root / "pymavlink" / rel).mkdir(parents=True)
        for entry in (real / rel).iterdir():
            # our own dialect may already be installed there (make venv does it): leave it
            # out, so that the install step below is what puts it in the overlay
            if entry.name != real_dir_below and entry.name != "mavtrack.py":
                (root / "pymavlink" / rel / entry.name).symlink_to(entry)
    return root / "pymavlink" / "dialects" / "v20"


def test_mavlogdump_lists_our_messages(tmp_path: Path) -> None:
    log = tmp_path / "flight.tlog"
    write_sample(log)
    overlay_v20 = pymavlink_overlay(tmp_path / "site")
    repo = Path(mavtrack.__file__).resolve().parents[1]
    env = os.environ | {
        "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), str(repo)]),
        "PYTHONDONTWRITEBYTECODE": "1",  # never write .pyc through the symlinks
        "MAVLINK_DIALECT": DIALECT_NAME,  # mavutil's import-time default (else it loads all.py)
    }
    # The documented install step, exactly as a user runs it.
    install = subprocess.run(
        [sys.executable, "-m", "mavtrack.mavlink.install_dialect"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    installed = overlay_v20 / "mavtrack.py"
    assert installed.is_file() and not installed.is_symlink()
    assert installed.read_bytes() == (GENERATED_DIR / "mavtrack.py").read_bytes()
    assert str(overlay_v20) in install.stdout
    dump = subprocess.run(
        [
            *mavlogdump(),
            *("--dialect", DIALECT_NAME, "--format", "json", str(log)),
        ],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    )
    rows = [json.loads(line) for line in dump.stdout.splitlines() if line.startswith("{")]
    assert [row["meta"]["type"] for row in rows] == [
        "HEARTBEAT",
        "GLOBAL_POSITION_INT",
        "MAVTRACK_TARGET_MEASUREMENT",
        "MAVTRACK_TRACK_ESTIMATE",
    ], dump.stdout + dump.stderr
    assert [row["meta"]["timestamp"] for row in rows] == pytest.approx(
        [(T0_USEC + 100_000 * i) / 1e6 for i in range(4)]
    )
    measurement, estimate = rows[2]["data"], rows[3]["data"]
    assert measurement == {
        "time_usec": 1_500_000,
        "target_id": 7,
        "range_m": 4321.5,
        "bearing_rad": 0.75,
        "elevation_rad": -0.125,
        "range_sigma_m": 10.0,
        "bearing_sigma_rad": 0.5,
        "elevation_sigma_rad": 0.25,
        "flags": 1,
    }
    assert estimate["covariance"] == [float(i) for i in range(21)]
    assert estimate["mode_probability"] == [0.75, 0.25, 0.0, 0.0]
    assert (estimate["lat"], estimate["lon"], estimate["alt_m"]) == (
        -353_600_000,
        1_491_700_000,
        512.25,
    )
    assert (estimate["status"], estimate["maneuver"], estimate["update_count"]) == (2, 1, 42)
    assert estimate["course_rad"] == pytest.approx(float(np.float32(6.0)))
    assert not any(math.isnan(v) for v in estimate["covariance"])
    assert rows[1]["data"]["lat"] == -353_632_610
