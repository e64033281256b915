"""The batched Monte Carlo path equals the one-track path, and seeds are reproducible."""

from __future__ import annotations

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.filter import run
from mavtrack.scenario_runs import measurement_covariances, run_scenario
from mavtrack.tracker import Track, TrackStatus
from sim.scenario import monte_carlo


@pytest.mark.parametrize("initiation", ["two_point", "single_point"])
def test_batched_equals_one_track_path(scenario2: ScenarioConfig, initiation: str) -> None:
    cfg = scenario2.model_copy(
        update={"filter": scenario2.filter.model_copy(update={"initiation": initiation})}
    )
    params = cfg.filter.params()
    data = monte_carlo(cfg, runs=4, seed=5)
    r = measurement_covariances(data)
    batched = run(data.times_s, data.z, r, data.observer_enu_m, params)
    assert batched.p is not None
    for i in range(4):
        track = Track(params)
        maneuvers = 0
        for k, t in enumerate(data.times_s):
            out = track.process(float(t), data.z[i, k], r[i, k], data.observer_enu_m[i, k])
            if out.status is TrackStatus.INITIATING:  # the first of a two-point start
                assert k == 0 and initiation == "two_point"
                assert np.isnan(batched.x[i, k]).all()
                continue
            np.testing.assert_allclose(out.x, batched.x[i, k], rtol=0, atol=1e-9)
            np.testing.assert_allclose(out.p, batched.p[i, k], rtol=1e-9, atol=1e-9)
            assert out.maneuver == batched.maneuver[i, k]
            assert out.accepted == batched.accepted[i, k]
            maneuvers += out.maneuver
        assert maneuvers > 10  # the turn was declared on this path too


def test_same_seed_same_numbers_and_run_independent_of_count(scenario1: ScenarioConfig) -> None:
    a = run_scenario(scenario1, runs=3, seed=9)
    b = run_scenario(scenario1, runs=3, seed=9)
    np.testing.assert_array_equal(a.truth.state, b.truth.state)
    np.testing.assert_array_equal(a.estimates.x, b.estimates.x)
    c = run_scenario(scenario1, runs=5, seed=9)
    np.testing.assert_array_equal(a.estimates.x, c.estimates.x[:3])  # run i depends on (seed, i)
    d = run_scenario(scenario1, runs=3, seed=10)
    assert not np.array_equal(a.estimates.x, d.estimates.x, equal_nan=True)
