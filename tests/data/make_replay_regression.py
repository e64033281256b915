"""Regenerate the replay regression (PX4's change indicator): a small UAV recording and the
estimates the tracker must give for it, checked exactly by tests/test_replay_regression.py.

    python -m tests.data.make_replay_regression

Run it only when a change of the estimates is intended, and say so in the commit.
"""

from __future__ import annotations

import json
from pathlib import Path

from mavtrack.config import TrackerConfig, load_scenario
from mavtrack.mavlink import Codec, TlogWriter
from mavtrack.replay import replay
from mavtrack.sim.uav_plan import plan

HERE = Path(__file__).resolve().parent
TLOG = HERE / "replay_regression.tlog"
EXPECTED = HERE / "replay_regression.json"
T0_USEC = 1_765_584_000_000_000  # 2025-12-13 00:00 UTC: the recording's wall clock


def write_recording(path: Path) -> int:
    cfg = load_scenario(
        HERE.parents[1] / "config" / "scenario2.toml",
        ["run.duration_s=60", "target.maneuver.start_s=30"],  # the turn is inside it
    )
    uav = Codec(1, 1)
    with TlogWriter(path) as log:
        for t_s, message in plan(cfg, seed=1).events:
            log.write(T0_USEC + round(t_s * 1e6), uav.encode(message))
    return log.records_written


def main() -> None:
    records = write_recording(TLOG)
    estimates = replay(TLOG, TrackerConfig()).estimates
    EXPECTED.write_text(json.dumps(estimates, indent=0) + "\n", encoding="utf-8")
    print(f"wrote {TLOG.name} ({records} records) and {EXPECTED.name} ({len(estimates)} estimates)")


if __name__ == "__main__":
    main()
