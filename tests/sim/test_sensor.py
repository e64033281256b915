from __future__ import annotations

import numpy as np

from mavtrack.config import ScenarioConfig
from mavtrack.sim.scenario import monte_carlo
from mavtrack.sim.sensor import SensorNoise, measure_truth, noisy_measurements


def test_truth_measurements_all_quadrants() -> None:
    rel = np.array(
        [[0, 100.0, 0], [100.0, 0, 0], [0, -100.0, 0], [-100.0, 0, 0], [0, 100.0, 100.0]]
    )
    z = measure_truth(rel)
    np.testing.assert_allclose(np.degrees(z[:, 1]), [0, 90, 180, -90, 0])
    np.testing.assert_allclose(np.degrees(z[:, 2]), [0, 0, 0, 0, 45])
    np.testing.assert_allclose(z[:, 0], [100, 100, 100, 100, 100 * np.sqrt(2)])


def test_noise_statistics_and_seeding() -> None:
    noise = SensorNoise(10.0, np.radians(0.33), np.radians(0.33))
    rel = np.tile([1000.0, 20_000.0, 500.0], (20_000, 1))
    a = noisy_measurements(rel, noise, np.random.default_rng(4))
    b = noisy_measurements(rel, noise, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    err = a - measure_truth(rel)
    np.testing.assert_allclose(err.std(axis=0), noise.sigmas(), rtol=0.03)
    assert np.all(np.abs(err.mean(axis=0)) < 3 * noise.sigmas() / np.sqrt(len(rel)) * 1.5)


def test_bearing_noise_wraps_near_north() -> None:
    noise = SensorNoise(1.0, 0.05, 0.01)
    rel = np.tile([0.0, 1000.0, 0.0], (1000, 1))  # due north: noise crosses +-0
    z = noisy_measurements(rel, noise, np.random.default_rng(0))
    assert np.all((z[:, 1] > -np.pi) & (z[:, 1] <= np.pi))
    rel_south = np.tile([0.0, -1000.0, 0.0], (1000, 1))  # due south: noise crosses +-pi
    z = noisy_measurements(rel_south, noise, np.random.default_rng(0))
    assert np.all((z[:, 1] > -np.pi) & (z[:, 1] <= np.pi)) and (z[:, 1] < 0).any()


def test_monte_carlo_shapes(scenario1: ScenarioConfig) -> None:
    d = monte_carlo(scenario1, runs=3, seed=2)
    assert d.z.shape == (3, 601, 3) and d.observer_enu_m.shape == (3, 601, 3)
    assert not np.array_equal(d.z[0], d.z[1])
