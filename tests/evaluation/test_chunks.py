"""A study a chunk of runs at a time: the same runs, the same numbers, bit for bit."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from mavtrack.cli import main
from mavtrack.config import ScenarioConfig
from mavtrack.evaluation.chunks import chunk_bounds, chunk_runs
from mavtrack.evaluation.compare import comparison_json
from mavtrack.evaluation.histogram import HIGH, LOW, Histogram, bin_index, rounded
from mavtrack.evaluation.montecarlo import rmse_over_time
from mavtrack.evaluation.report import to_json
from mavtrack.evaluation.stats import stats_of
from mavtrack.evaluation.tally import BLOCK_RUNS, merged, tally_of
from mavtrack.scenario_runs import compare, run_chunk, run_scenario, scenario_stats
from mavtrack.sim.scenario import monte_carlo, run_rngs, sensor_noise, truth
from mavtrack.sim.sensor import noisy_measurements
from tests.evaluation.test_compare import short


@pytest.fixture(scope="module")
def cfg(scenario2: ScenarioConfig) -> ScenarioConfig:
    return short(scenario2, 330.0)  # the turn starts at 300 s


def test_a_chunk_draws_its_runs_as_the_whole_study_does(cfg: ScenarioConfig) -> None:
    whole = monte_carlo(cfg, 7, seed=11)
    part = monte_carlo(cfg, 3, seed=11, first=4)
    for name in ("z", "observer_enu_m", "target_enu_m", "target_vel_enu_mps"):
        assert np.array_equal(getattr(part, name), getattr(whole, name)[4:]), name
    assert not np.array_equal(part.z, whole.z[:3])  # each run its own numbers


@pytest.mark.slow
@pytest.mark.parametrize("chunk", [100, 200])
def test_scenario_in_chunks_is_the_whole_run_bit_for_bit(cfg: ScenarioConfig, chunk: int) -> None:
    runs = 250  # the last chunk partial, blocks summed across chunks
    whole = json.dumps(to_json(run_scenario(cfg, runs, 5)))
    assert json.dumps(to_json(scenario_stats(cfg, runs, 5, chunk=chunk))) == whole


@pytest.mark.slow
def test_compare_in_chunks_is_the_whole_run_bit_for_bit(cfg: ScenarioConfig) -> None:
    kept = compare(cfg, 230, 3)
    chunked = compare(cfg, 230, 3, keep_runs=False, chunk=100)
    assert json.dumps(comparison_json(chunked)) == json.dumps(comparison_json(kept))
    assert chunked.methods["imm"].result is None and chunked.methods["imm"].mode_means is not None
    with pytest.raises(ValueError, match="not kept"):
        chunked.methods["imm"].whole()


def test_up_to_one_block_the_statistics_are_numpys_over_all_runs(cfg: ScenarioConfig) -> None:
    """One block of runs: the sums are numpy's means over the runs, as before chunking."""
    result = compare(cfg, 30, 2).methods["imm"].result
    assert result is not None and result.estimates.p is not None
    stats = stats_of(result)
    pos, vel = rmse_over_time(result)
    assert np.array_equal(stats.rmse_position_m, pos, equal_nan=True)
    assert np.array_equal(stats.rmse_velocity_mps, vel, equal_nan=True)
    mu = result.estimates.mode_probabilities
    assert mu is not None and stats.mode_means is not None
    assert np.array_equal(stats.mode_means, np.mean(mu, axis=0), equal_nan=True)
    e = result.estimates.x - result.truth.state
    nees = np.einsum("nti,nti->nt", e, np.linalg.solve(result.estimates.p, e[..., None])[..., 0])
    defined = np.isfinite(nees).all(axis=0)
    assert stats.nees is not None
    np.testing.assert_allclose(stats.nees.values[defined], np.mean(nees, axis=0)[defined], 1e-12)
    assert np.isnan(stats.nees.values[~defined]).all()


def test_tallies_merge_only_on_a_block_boundary(cfg: ScenarioConfig) -> None:
    (a,) = run_chunk(cfg, 1, 0, 3, None)
    (b,) = run_chunk(cfg, 1, 3, 2, None)
    with pytest.raises(ValueError, match="inside a block"):
        merged([a, b])
    (c,) = run_chunk(cfg, 1, 0, 2 * BLOCK_RUNS, None)
    with pytest.raises(ValueError, match="a sum per block"):
        merged([c, merged([c])])  # a study's tally, its blocks added up, is not a chunk's
    with pytest.raises(ValueError, match="whole blocks"):
        chunk_bounds(250, 150)
    assert list(chunk_bounds(250, 100)) == [(0, 100), (100, 100), (200, 50)]
    assert next(chunk_bounds(10**15, 100)) == (0, 100)  # made as taken, no list up front
    assert pickle.loads(pickle.dumps(a)).histograms == a.histograms


def test_the_chunk_size_is_the_memory_budget_in_whole_blocks() -> None:
    assert chunk_runs(601) == 200  # mavtrack scenario on scenario 2: 52 floats a run-step
    assert chunk_runs(601, modes=3, covariance=True) == 100  # compare keeps P for NEES
    assert chunk_runs(1_000_000, covariance=True) == BLOCK_RUNS  # at least one block
    assert chunk_runs(10) % BLOCK_RUNS == 0


def test_histogram_percentiles_are_numpys_of_the_rounded_values() -> None:
    rng = np.random.default_rng(4)
    values = np.concatenate([rng.lognormal(0.0, 3.0, 5000), [0.0, 1e-300, 3.0, 1e30]])
    r = rounded(values)
    inside = values < HIGH
    assert np.all(r[inside] <= values[inside])
    assert np.all(values[inside] - r[inside] <= values[inside] * 2.0**-10 + LOW)
    assert r[-4:].tolist() == [0.0, 0.0, 3.0, HIGH]  # exact, tiny, a short mantissa, clipped
    h = Histogram.of(values)
    got = h.percentiles([50, 90, 99, 0, 100])
    assert got is not None
    np.testing.assert_allclose(np.array(got), np.percentile(r, [50, 90, 99, 0, 100]), rtol=1e-12)
    parts = [Histogram.of(values[i::3]) for i in range(3)]  # merged in any order
    assert parts[2] + parts[0] + parts[1] == h and (parts[0] + parts[1]) + parts[2] == h
    assert pickle.loads(pickle.dumps(h)) == h and Histogram().percentiles([50]) is None
    with pytest.raises(ValueError, match=">= 0"):
        bin_index(np.array([-1.0]))


def test_a_tally_of_a_whole_result_is_the_sum_of_its_halves(cfg: ScenarioConfig) -> None:
    whole = run_scenario(cfg, 2 * BLOCK_RUNS, 8)
    halves = [run_chunk(cfg, 8, first, BLOCK_RUNS, None)[0] for first in (0, BLOCK_RUNS)]
    both, direct = merged(halves), tally_of(whole)
    assert both.histograms == direct.histograms
    for name in direct.counts:
        assert np.array_equal(both.counts[name], direct.counts[name]), name
    for name in direct.per_run:
        assert np.array_equal(both.per_run[name], direct.per_run[name]), name
    ours, theirs = both.total("sq_position"), direct.total("sq_position")
    assert ours is not None and theirs is not None
    assert np.array_equal(ours, theirs, equal_nan=True)


@pytest.mark.slow
def test_cli_scenario_runs_in_chunks_with_the_whole_runs_numbers(
    cfg: ScenarioConfig, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.json"
    args = ["scenario", "scenario2", "--runs", "120", "--seed", "4", "--set", "run.duration_s=330"]
    assert main([*args, "--json", str(out)]) == 0
    assert json.loads(out.read_text()) == json.loads(json.dumps(to_json(run_scenario(cfg, 120, 4))))
    capsys.readouterr()
    assert main([*args, "--plots", str(tmp_path / "f"), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "leave out --scheduler" in err or "not installed" in err


def test_the_drawn_runs_are_each_runs_own_truth_and_noise(scenario2: ScenarioConfig) -> None:
    """monte_carlo draws the noise-free paths once: the same as drawing each run whole."""
    cfg = scenario2.model_copy(
        update={"target": scenario2.target.model_copy(update={"velocity_noise_mps2": 0.05})}
    )
    data = monte_carlo(cfg, 3, seed=2, first=5)
    noise = sensor_noise(cfg)
    for k, rng in enumerate(run_rngs(2, 3, first=5)):
        tr = truth(cfg, rng)
        assert np.array_equal(data.target_enu_m[k], tr.target.position_enu_m)
        assert np.array_equal(data.target_vel_enu_mps[k], tr.target.velocity_enu_mps)
        assert np.array_equal(data.observer_enu_m[k], tr.observer.position_enu_m)
        assert np.array_equal(data.z[k], noisy_measurements(tr.relative_enu_m, noise, rng))
