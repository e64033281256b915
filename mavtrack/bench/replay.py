"""Figure 4: ``mavtrack replay`` over a long recording, against a bare pymavlink parse of it.

The recording is what ``mavtrack sim`` sends for scenario 2 run long and fast (by default one
hour of measurements at 10 Hz, ownship at 5 Hz: GLOBAL_POSITION_INT and GPS_RAW_INT), written
as a tlog with the sim's clock as the record timestamps. ``replay`` (the function behind the
command, in this process) decodes every record and runs the tracker's pipeline over it, wire
round-trip of each estimate included. The bare parse reads the same file's records and hands
each packet to the generated pymavlink parser, nothing else. Both are measurements per second:
the recording's measurement count over the time to get through the whole file.

The foreign figure does the same over a log another autopilot wrote, most of whose records
are of types the tracker does not use (it counts them from their header and never unpacks
them): the ArduPilot SITL tlog of the shared test data when it is there, else a log of the
same make-up generated here (:func:`write_foreign_like`); records per second. The two are
timed in turn, repeat by repeat, so that both see the same load.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavtrack.config import ScenarioConfig, TrackerConfig
from mavtrack.mavlink import Codec, TlogWriter, dialect
from mavtrack.mavlink.codec import packet_length
from mavtrack.mavlink.tlog import TIMESTAMP

from .interleave import measure_in_turn
from .timing import Timing

EPOCH_USEC = 1_700_000_000_000_000  # the recording's wall clock at the sim's t = 0


@dataclass(frozen=True)
class Recording:
    path: Path
    records: int
    measurements: int
    duration_s: float


def write_recording(
    cfg: ScenarioConfig, path: Path, duration_s: float, rate_hz: float, seed: int = 1
) -> Recording:
    """Scenario ``cfg`` for ``duration_s`` with measurements at ``rate_hz``, as a tlog."""
    from mavtrack.sim.uav_plan import plan

    run = cfg.run.model_copy(
        update={"duration_s": duration_s, "measurement_interval_s": 1.0 / rate_hz}
    )
    uav = plan(cfg.model_copy(update={"run": run}), seed)
    codec = Codec(1, 1)
    measurements = 0
    with TlogWriter(path, flush_each_record=False) as tlog:
        for t, message in uav.events:
            tlog.write(EPOCH_USEC + round(t * 1e6), codec.encode(message))
            measurements += message.get_msgId() == (
                dialect.MAVLINK_MSG_ID_MAVTRACK_TARGET_MEASUREMENT
            )
    return Recording(path, len(uav.events), measurements, uav.duration_s)


def bare_parse(path: Path) -> int:
    """Parse every packet of a tlog with the generated pymavlink parser; messages parsed."""
    data = Path(path).read_bytes()
    mav = dialect.MAVLink(None, srcSystem=0, srcComponent=0)
    mav.robust_parsing = True
    parsed, offset, end = 0, 0, len(data)
    skip = TIMESTAMP.size
    while offset < end:
        start = offset + skip
        length = packet_length(data[start : start + 3])
        if length is None:
            break
        parsed += len(mav.parse_buffer(data[start : start + length]) or ())
        offset = start + length
    return parsed


@dataclass(frozen=True)
class ReplayFigure:
    recording: Recording
    replay: Timing
    bare: Timing
    estimates: int

    def rate_mps(self, name: str) -> float:
        timing = self.replay if name == "replay" else self.bare
        return self.recording.measurements / timing.median_s


def run_replay_figure(recording: Recording, repeats: int) -> ReplayFigure:
    """Time ``repeats`` replays (the first one's estimates checked) and bare parses."""
    from mavtrack.replay import replay

    estimates: list[int] = []

    def one_replay() -> None:
        estimates.append(len(replay(recording.path, TrackerConfig()).estimates))

    if bare_parse(recording.path) != recording.records:
        raise AssertionError("the bare parse did not parse every record")
    timings = measure_in_turn(
        {"replay": one_replay, "bare": lambda: bare_parse(recording.path)}, repeats
    )
    if estimates[0] != recording.measurements:
        raise AssertionError(f"replay gave {estimates[0]} estimates for {recording.measurements}")
    return ReplayFigure(recording, timings["replay"], timings["bare"], estimates[0])


# the shared test data, beside the repository (../shared/data), when it is there
SHARED_FOREIGN_TLOG = Path(__file__).resolve().parents[3] / "shared/data/arduplane-sitl-vtol.tlog"

# The make-up of the shared ArduPilot log, per second of flight: the types of common.xml the
# tracker ignores, the two it uses, and ArduPilot's own (ids our dialect does not know).
_FOREIGN_TYPES = (
    "PARAM_VALUE", "VFR_HUD", "TERRAIN_REPORT", "VIBRATION", "SYSTEM_TIME", "LOCAL_POSITION_NED",
    "GPS_RAW_INT", "MISSION_CURRENT", "RC_CHANNELS_RAW", "RC_CHANNELS", "POWER_STATUS",
    "NAV_CONTROLLER_OUTPUT", "SERVO_OUTPUT_RAW", "SCALED_IMU2", "SYS_STATUS", "RAW_IMU",
    "POSITION_TARGET_GLOBAL_INT", "SCALED_PRESSURE", "ATTITUDE", "GLOBAL_POSITION_INT",
)  # fmt: skip
# ArduPilot's: (id, payload length, CRC_EXTRA) of SIMSTATE, AHRS2, AHRS3, EKF_STATUS_REPORT,
# AHRS, HWSTATUS, WIND, MEMINFO (ardupilotmega.xml)
_ARDUPILOT_ONLY = (
    (164, 44, 154), (178, 24, 47), (182, 40, 229), (193, 26, 71), (163, 28, 127), (165, 3, 21),
    (168, 12, 1), (152, 8, 208),
)  # fmt: skip


@dataclass(frozen=True)
class ForeignLog:
    path: Path
    source: str  # "shared" (the ArduPilot SITL log) or "generated"
    records: int  # packets in the file


def foreign_log(tmp: Path, seconds: int = 850, seed: int = 1) -> ForeignLog:
    """The shared ArduPilot log if it is there, else one like it written to ``tmp`` (850 s:
    as long as the shared log's flight)."""
    if SHARED_FOREIGN_TLOG.is_file():
        path, source = SHARED_FOREIGN_TLOG, "shared"
    else:
        path, source = write_foreign_like(tmp / "foreign.tlog", seconds, seed), "generated"
    return ForeignLog(path, source, bare_parse(path))


def write_foreign_like(path: Path, seconds: int, seed: int = 1) -> Path:
    """An ArduPilot-like log (MAVLink 2): each second one record of every type of
    :data:`_FOREIGN_TYPES` and of :data:`_ARDUPILOT_ONLY` (random payloads), the ownship
    moving north along a line."""
    rng = random.Random(seed)
    codec = Codec(1, 1)
    with TlogWriter(path, flush_each_record=False) as tlog:
        for t in range(seconds):
            stamp = EPOCH_USEC + t * 1_000_000
            for k, name in enumerate(_FOREIGN_TYPES):
                cls = dialect.mavlink_map[getattr(dialect, f"MAVLINK_MSG_ID_{name}")]
                fields = _some_fields(cls, rng)
                if name == "GLOBAL_POSITION_INT":  # 10 m/s north
                    fields |= {"time_boot_ms": 1000 * t, "lat": -353_632_610 + 900 * t,
                               "lon": 1_491_652_300, "alt": 584_000, "vx": 1000}  # fmt: skip
                elif name == "ATTITUDE":
                    fields |= {"time_boot_ms": 1000 * t + 500, "roll": 0.0, "pitch": 0.0}
                tlog.write(stamp + 1000 * k, codec.encode(cls(**fields)))
            for k, (msg_id, length, crc_extra) in enumerate(_ARDUPILOT_ONLY):
                packet = _packet(msg_id, rng.randbytes(length), crc_extra, codec)
                tlog.write(stamp + 500_000 + 1000 * k, packet)
    return path


def _packet(msg_id: int, payload: bytes, crc_extra: int, codec: Codec) -> bytes:
    """A MAVLink 2 frame of a message our dialect does not define, with its sender's CRC."""
    from mavtrack.mavlink.fastpath import crc16

    seq = codec.next_sequence
    codec.encode(dialect.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3))  # to advance it
    head = bytes([0xFD, len(payload), 0, 0, seq, codec.system_id, codec.component_id])
    body = head + msg_id.to_bytes(3, "little") + payload
    return body + crc16(body[1:] + bytes([crc_extra]), 0xFFFF).to_bytes(2, "little")


def _some_fields(cls: Any, rng: random.Random) -> dict[str, Any]:
    """Plausible non-zero values for every field of a generated message class."""
    out: dict[str, Any] = {}
    for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if kind == "char":
            value: Any = b"SIM_PARAM"[: n or 1]
        elif kind in ("float", "double"):
            value = rng.uniform(-100.0, 100.0)
        else:
            value = rng.randint(1, 100)
        out[name] = [value] * n if n and kind != "char" else value
    return out


@dataclass(frozen=True)
class ForeignFigure:
    log: ForeignLog
    replay: Timing
    bare: Timing
    unpacked_share: float  # of the records, the share the replay unpacked

    def rate_rps(self, name: str) -> float:
        timing = self.replay if name == "replay" else self.bare
        return self.log.records / timing.median_s


def run_foreign_figure(log: ForeignLog, repeats: int) -> ForeignFigure:
    """``replay`` and the bare parse of the foreign log, timed in turn ``repeats`` times."""
    from mavtrack.mavlink import fastpath
    from mavtrack.replay import replay

    unpacked = 0
    unpack = fastpath.unpack

    def counting(spec: fastpath.MessageSpec, raw: bytes) -> Any:
        nonlocal unpacked
        unpacked += 1
        return unpack(spec, raw)

    fastpath.unpack = counting  # one untimed replay, counting what it unpacks
    try:
        records = replay(log.path, TrackerConfig()).records
    finally:
        fastpath.unpack = unpack
    timings = measure_in_turn(
        {
            "replay": lambda: replay(log.path, TrackerConfig()),
            "bare": lambda: bare_parse(log.path),
        },
        repeats,
    )
    share = unpacked / log.records if records else 0.0
    return ForeignFigure(log, timings["replay"], timings["bare"], share)


def foreign_json(f: ForeignFigure) -> dict[str, Any]:
    """The foreign figure for ``mavtrack bench --json``: records/s, ratio above 1 faster."""
    rep, bare = f.rate_rps("replay"), f.rate_rps("bare")
    return {
        "unit": "records/s",
        "tlog": {"source": f.log.source, "path": str(f.log.path), "records": f.log.records},
        "unpacked_share": f.unpacked_share,
        "repeats": {"replay": f.replay.repeats, "bare_pymavlink": f.bare.repeats},
        "median": {"replay": rep, "bare_pymavlink": bare},
        "ratio": {"bare_pymavlink": rep / bare},
    }
