"""Regenerate the truth regression: the true paths of the scenarios that existed before speed
changes, observer climbs and recorded targets, checked exactly by
tests/sim/test_truth_regression.py.

    python -m tests.data.make_truth_regression

Run it only when a change of these scenarios' truth is intended, and say so in the commit.
(The file was first written from the truth of the code before those features, and this script
reproduced it exactly afterwards.)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from mavtrack.config import load_scenario
from mavtrack.sim.scenario import truth

HERE = Path(__file__).resolve().parent
EXPECTED = HERE / "truth_regression.json"
CONFIG_DIR = HERE.parents[1] / "config"
SCENARIOS = (
    "scenario1.toml",
    "scenario2.toml",
    "scenario3_climb.toml",
    "scenario4_weave.toml",
    "scenario5_slow_far.toml",
    "scenario6_observer_turn.toml",
)
EVERY = 20  # every 20th measurement time: 31 of a 600 s run at 1 Hz
NOISE_SEED = 5  # the noisy truth: truth(cfg, default_rng(NOISE_SEED))


def record(name: str) -> dict[str, Any]:
    """The scenario's truth arrays at every EVERY-th time, as nested lists of floats."""
    cfg = load_scenario(CONFIG_DIR / name)
    tr, noisy = truth(cfg), truth(cfg, np.random.default_rng(NOISE_SEED))
    arrays = {
        "times_s": tr.target.times_s,
        "target_enu_m": tr.target.position_enu_m,
        "target_vel_enu_mps": tr.target.velocity_enu_mps,
        "observer_enu_m": tr.observer.position_enu_m,
        "observer_vel_enu_mps": tr.observer.velocity_enu_mps,
        "noisy_target_enu_m": noisy.target.position_enu_m,
        "noisy_target_vel_enu_mps": noisy.target.velocity_enu_mps,
    }
    return {k: np.asarray(v)[::EVERY].tolist() for k, v in arrays.items()}


def main() -> None:
    data = {name: record(name) for name in SCENARIOS}
    EXPECTED.write_text(json.dumps(data) + "\n", encoding="utf-8")
    print(f"wrote {EXPECTED.name} ({len(data)} scenarios)")


if __name__ == "__main__":
    main()
