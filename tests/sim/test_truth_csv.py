from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.sim.scenario import maneuver_intervals_s, truth
from mavtrack.sim.truth_csv import TruthRecord, read_truth_csv, write_truth_csv


def test_round_trip_is_exact(tmp_path: Path, scenario2: ScenarioConfig) -> None:
    tr = truth(scenario2)
    rec = TruthRecord(
        scenario2,
        7,
        tr.target.times_s,
        tr.observer.position_enu_m,
        tr.target.position_enu_m,
        tr.target.velocity_enu_mps,
    )
    path = tmp_path / "t.csv"
    write_truth_csv(path, rec)
    back = read_truth_csv(path)
    assert back.scenario == scenario2 and back.seed == 7
    np.testing.assert_array_equal(back.target_enu_m, rec.target_enu_m)
    np.testing.assert_array_equal(back.times_s, rec.times_s)
    lines = path.read_text().splitlines()
    intervals = [list(i) for i in maneuver_intervals_s(scenario2)]  # the sim's, as JSON
    assert lines[3] == f"# maneuver_intervals_s={json.dumps(intervals)}"
    header = lines[4]
    assert header.startswith("time_s,observer_e_m")
    first = lines[5].split(",")
    assert np.isclose(float(first[10]), scenario2.origin.latitude_deg)  # observer at the origin


def test_not_a_truth_file(tmp_path: Path) -> None:
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a mavtrack truth file"):
        read_truth_csv(p)
    p.write_text("# mavtrack truth v1\n# seed=1\n")
    with pytest.raises(ValueError, match="bad truth file"):
        read_truth_csv(p)


def test_the_maneuver_intervals_are_carried_exactly(
    tmp_path: Path, scenario2: ScenarioConfig
) -> None:
    """Those the record gives are written (to the last bit) and read back; without any, the
    scenario's are written; a file without the line reads as None (the scorer finds them)."""
    tr = truth(scenario2)
    paths = (tr.target.times_s, tr.observer.position_enu_m, tr.target.position_enu_m,
             tr.target.velocity_enu_mps)  # fmt: skip
    given = ((10.0 / 3.0, 65.1), (100.0, 700.5))  # an end past the run's is kept
    path = tmp_path / "t.csv"
    write_truth_csv(path, TruthRecord(scenario2, 1, *paths, given))
    assert read_truth_csv(path).maneuver_intervals_s == given
    write_truth_csv(path, TruthRecord(scenario2, 1, *paths))
    assert read_truth_csv(path).maneuver_intervals_s == maneuver_intervals_s(scenario2)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(ln for ln in lines if "maneuver_intervals_s=" not in ln) + "\n")
    assert read_truth_csv(path).maneuver_intervals_s is None


@pytest.mark.parametrize(
    "value",
    [
        "[[1.0, 2.0]",
        "[[1.0]]",
        "[[2.0, 1.0]]",
        "[[1.0, Infinity]]",
        '[["a", 2.0]]',
        "{}",
        "[[1, true]]",
    ],
)
def test_bad_maneuver_intervals_are_a_bad_truth_file(
    tmp_path: Path, scenario2: ScenarioConfig, value: str
) -> None:
    tr = truth(scenario2)
    path = tmp_path / "t.csv"
    paths = (tr.target.times_s, tr.observer.position_enu_m, tr.target.position_enu_m,
             tr.target.velocity_enu_mps)  # fmt: skip
    write_truth_csv(path, TruthRecord(scenario2, 1, *paths))
    lines = [
        f"# maneuver_intervals_s={value}" if ln.startswith("# maneuver_intervals_s=") else ln
        for ln in path.read_text().splitlines()
    ]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="bad truth file: maneuver_intervals_s"):
        read_truth_csv(path)
