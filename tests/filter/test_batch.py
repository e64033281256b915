"""The Monte Carlo driver on a stack equals one-track tracks, for every estimator, and seeds are
reproducible."""

from __future__ import annotations

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig, load_scenario
from mavtrack.filter import range_bearing_elevation, run
from mavtrack.scenario_runs import measurement_covariances
from mavtrack.sim.scenario import monte_carlo
from mavtrack.tracker import Track, TrackStatus
from tests.conftest import CONFIG_DIR


@pytest.mark.parametrize("initiation", ["two_point", "single_point"])
def test_batched_equals_one_track_path(scenario2: ScenarioConfig, initiation: str) -> None:
    cfg = scenario2.model_copy(
        update={"filter": scenario2.filter.model_copy(update={"initiation": initiation})}
    )
    estimator = cfg.filter.estimator()
    data = monte_carlo(cfg, runs=4, seed=5)
    r = measurement_covariances(data)
    batched = run(estimator, data.times_s, data.z, r, data.observer_enu_m)
    assert batched.p is not None
    for i in range(4):
        track = Track(estimator)
        maneuvers = 0
        for k, t in enumerate(data.times_s):
            m = range_bearing_elevation(data.z[i, k], r[i, k])
            out = track.process(float(t), m, data.observer_enu_m[i, k])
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


@pytest.mark.parametrize("method", ["paper", "imm", "vsimm"])
def test_the_driver_is_a_loop_of_track_process_for_every_estimator(method: str) -> None:
    """One driver for every estimator: ``run`` on a stack gives, run by run and step by step,
    what a live track (:meth:`Track.process`, one measurement at a time) gives."""
    cfg = load_scenario(
        CONFIG_DIR / "scenario1.toml", ["run.duration_s=400", f"filter.method={method}"]
    )
    estimator = cfg.filter.estimator()
    data = monte_carlo(cfg, runs=3, seed=2)
    r = measurement_covariances(data)
    out = run(estimator, data.times_s, data.z, r, data.observer_enu_m)
    assert out.p is not None and out.mode_names == estimator.mode_names
    n_modes = len(estimator.mode_names)
    assert out.mode_probabilities.shape == (3, data.times_s.size, n_modes)
    for i in range(3):
        track = Track(estimator)
        for k, t in enumerate(data.times_s):
            m = range_bearing_elevation(data.z[i, k], r[i, k])
            o = track.process(float(t), m, data.observer_enu_m[i, k])
            if k == 0:
                assert o.status is TrackStatus.INITIATING
                continue
            np.testing.assert_allclose(o.x, out.x[i, k], rtol=1e-9, atol=1e-6)
            np.testing.assert_allclose(o.p, out.p[i, k], rtol=1e-8, atol=1e-6)
            np.testing.assert_allclose(o.mode_probabilities, out.mode_probabilities[i, k],
                                       atol=1e-9)  # fmt: skip
            if k == 1:  # the two-point initiation: no update, no report
                assert np.isnan(o.nis) and np.isnan(out.nis[i, k]) and out.accepted[i, k]
                continue
            assert o.nis == pytest.approx(out.nis[i, k], rel=1e-7, abs=1e-9)
            assert o.statistic == pytest.approx(out.statistic[i, k], rel=1e-7, abs=1e-9)
            assert (o.maneuver, o.accepted, o.gated, o.structure_changed) == (
                out.maneuver[i, k],
                out.accepted[i, k],
                out.gated[i, k],
                out.structure_changed[i, k],
            ), (i, k)
    # the turn at 300 s was seen by every estimator, on both paths
    turn = (data.times_s > 305) & (data.times_s < 335)
    assert np.all(out.maneuver[:, turn].mean(axis=1) > 0.5)


def test_same_seed_same_numbers_and_run_independent_of_count(scenario1: ScenarioConfig) -> None:
    estimator = scenario1.filter.estimator()

    def filtered(runs: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        d = monte_carlo(scenario1, runs, seed)
        out = run(estimator, d.times_s, d.z, measurement_covariances(d), d.observer_enu_m,
                  store_covariance=False)  # fmt: skip
        return d.z, out.x

    za, xa = filtered(3, 9)
    zb, xb = filtered(3, 9)
    np.testing.assert_array_equal(za, zb)
    np.testing.assert_array_equal(xa, xb)
    _, xc = filtered(5, 9)
    np.testing.assert_array_equal(xa, xc[:3])  # run i depends on (seed, i)
    zd, _ = filtered(3, 10)
    assert not np.array_equal(za, zd)
