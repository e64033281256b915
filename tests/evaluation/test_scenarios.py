"""Both of the paper's scenarios end to end through the Monte Carlo path."""

from __future__ import annotations

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.evaluation.montecarlo import detection_delays_s
from mavtrack.evaluation.report import format_table, to_json
from mavtrack.scenario_runs import run_scenario


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_detector_flags_the_turn_within_seconds(name: str, request: pytest.FixtureRequest) -> None:
    cfg: ScenarioConfig = request.getfixturevalue(name)
    result = run_scenario(cfg, runs=50, seed=3)
    delays = detection_delays_s(result)
    assert np.all(np.isfinite(delays)), "every run must declare the turn"
    assert np.percentile(delays, 90) <= 10.0, delays
    # and the declaration is about the turn: almost no flags on the straight leg
    assert result.estimates.maneuver[:, result.phases["before"]].mean() < 0.03
    assert result.estimates.maneuver[:, result.phases["during"]].mean() > 0.5


def test_report_shape_and_paper_column(scenario2: ScenarioConfig) -> None:
    result = run_scenario(scenario2, runs=10, seed=1)
    report = to_json(result)
    assert set(report) == {
        *("scenario", "runs", "seed", "convergence", "rmse", "maneuver_flags"),  # Table 2's
        *("tolerances", "maneuver_intervals_s", "within_tolerance", "error_percentiles"),
    }
    assert (report["scenario"], report["runs"], report["seed"]) == ("scenario2", 10, 1)
    assert set(report["convergence"]) == {"before", "after"}
    for seg in ("before", "after"):
        rows = report["convergence"][seg]
        assert set(rows) == {"course", "speed", "elevation", "total", "vertical_speed"}
        for row in rows.values():
            assert set(row) == {"median_s", "p10_s", "p90_s", "converged_fraction", "paper_s"}
    assert report["convergence"]["before"]["course"]["paper_s"] == 67.0
    assert report["convergence"]["after"]["total"]["paper_s"] == 460.0
    before = report["convergence"]["before"]["total"]
    assert before["converged_fraction"] == 1.0 and before["median_s"] < 300
    assert len(report["rmse"]["time_s"]) == len(report["rmse"]["position_m"]) == 601
    assert report["rmse"]["position_m"][0] is None  # no estimate before two measurements
    assert set(report["maneuver_flags"]) == {"before", "during", "after", "detection_delay_s"}
    table = format_table(report)
    assert "scenario2: 10 Monte Carlo runs, seed 1" in table
    assert "before   course" in table and "paper" in table
