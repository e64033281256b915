"""Figure 4: ``mavtrack replay`` over a long recording, against a bare pymavlink parse of it.

The recording is what ``mavtrack sim`` sends for scenario 2 run long and fast (by default one
hour of measurements at 10 Hz, ownship at 5 Hz: GLOBAL_POSITION_INT and GPS_RAW_INT), written
as a tlog with the sim's clock as the record timestamps. ``replay`` (the function behind the
command, in this process) decodes every record and runs the tracker's pipeline over it, wire
round-trip of each estimate included. The bare parse reads the same file's records and hands
each packet to the generated pymavlink parser, nothing else. Both are measurements per second:
the recording's measurement count over the time to get through the whole file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mavtrack.config import ScenarioConfig, TrackerConfig
from mavtrack.mavlink import Codec, TlogWriter, dialect
from mavtrack.mavlink.codec import packet_length
from mavtrack.mavlink.tlog import TIMESTAMP

from .timing import Timing, measure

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

    timing = measure(one_replay, repeats, warmup=0)
    if estimates[0] != recording.measurements:
        raise AssertionError(f"replay gave {estimates[0]} estimates for {recording.measurements}")
    if bare_parse(recording.path) != recording.records:
        raise AssertionError("the bare parse did not parse every record")
    bare = measure(lambda: bare_parse(recording.path), repeats, warmup=0)
    return ReplayFigure(recording, timing, bare, estimates[0])
