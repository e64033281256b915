"""The filter is consistent on a non-maneuvering target and the detector's false alarms are near
nominal: Bar-Shalom's Monte Carlo NIS test (Estimation with Applications to Tracking, 5.4)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from mavtrack.config import ScenarioConfig
from mavtrack.scenario_runs import run_scenario
from tests.conftest import without_maneuver

RUNS = 100


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_average_nis_inside_two_sided_95_percent_band(
    name: str, request: pytest.FixtureRequest
) -> None:
    cfg: ScenarioConfig = request.getfixturevalue(name)
    straight = without_maneuver(cfg, velocity_noise_mps2=cfg.filter.sigma_w_mps2)
    result = run_scenario(straight, RUNS, seed=11)
    nis = result.estimates.nis[:, 2:]  # the first update follows the two-point initiation
    assert np.isfinite(nis).all()
    lo, hi = chi2.ppf([0.025, 0.975], 3 * RUNS) / RUNS
    average = nis.mean(axis=0)
    inside = np.mean((average >= lo) & (average <= hi))
    assert inside >= 0.90, f"average NIS inside the 95% band on {inside:.1%} of steps"
    # over all steps together the mean is 3 within 5% (a 20% error in a sigma moves it ~40%)
    assert abs(nis.mean() - 3.0) < 0.15


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_false_alarm_rate_near_nominal(name: str, request: pytest.FixtureRequest) -> None:
    cfg: ScenarioConfig = request.getfixturevalue(name)
    straight = without_maneuver(cfg, velocity_noise_mps2=cfg.filter.sigma_w_mps2)
    result = run_scenario(straight, RUNS, seed=12)
    window = cfg.filter.window
    flagged = result.estimates.maneuver[:, 2 + window :]  # once the window is full
    nominal = 1.0 - cfg.filter.confidence
    rate = flagged.mean()
    assert 0.4 * nominal <= rate <= 2.0 * nominal, f"false-alarm rate {rate:.2%} vs {nominal:.0%}"
    assert result.estimates.gated.mean() < 10 * (1 - cfg.filter.gate_confidence)
