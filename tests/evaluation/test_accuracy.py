"""The vertical speed, the share within tolerance, the error percentiles and the per-maneuver
phases, on constructed cases with known answers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.evaluation import Estimates, ScenarioTruth, evaluate, format_table, to_json
from mavtrack.evaluation.accuracy import error_percentiles, within_share
from mavtrack.evaluation.convergence import errors, segment_convergence
from mavtrack.evaluation.phases import maneuver_phases, masks, merged

TOLERANCES = {"course": 3.0, "speed": 1.0, "elevation": 0.33, "vertical_speed": 1.0}


def test_a_climb_the_speed_hides_is_the_vertical_speed_error() -> None:
    """5 m/s of climb on a 100 m/s level target moves the speed by 0.125 m/s only."""
    t = np.arange(8.0)
    seg = np.ones(8, dtype=bool)
    true_v = np.tile([0.0, 100.0, 0.0], (1, 8, 1))
    true_r = np.tile([0.0, 1000.0, 0.0], (1, 8, 1))
    est_v = true_v.copy()
    est_v[0, :4, 2] = 5.0  # climbing at 5 m/s for the first 4 steps
    est_v[0, 4:, 2] = -0.5  # then within 1 m/s
    err = errors(est_v, true_r, true_v, true_r)
    np.testing.assert_allclose(err.vertical_speed_mps[0], [5, 5, 5, 5, 0.5, 0.5, 0.5, 0.5])
    assert np.max(err.speed_mps) < 0.13
    conv = segment_convergence(err, TOLERANCES, t, seg)
    assert conv["vertical_speed"][0] == 4.0
    assert conv["speed"][0] == 0.0 and conv["course"][0] == 0.0
    assert conv["total"][0] == 0.0  # Table 2's total: course, speed, elevation only


def test_share_within_and_percentiles_pool_runs_and_steps() -> None:
    error = np.array([[0.0, 1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0, np.nan]])
    everything = np.ones(5, dtype=bool)
    assert within_share(error, 2.5, everything) == pytest.approx(3 / 9)  # NaN left out
    assert error_percentiles(error, everything) == pytest.approx(
        {"p50": 4.0, "p90": 7.2, "p99": 7.92}  # linear between order statistics 0..8
    )
    first_two = np.array([True, True, False, False, False])
    assert within_share(error, 2.5, first_two) == 0.5  # 0, 1 in; 5, 6 out
    assert error_percentiles(error, first_two)["p50"] == 3.0
    last = np.array([False, False, False, False, True])
    assert within_share(error, 2.5, last) == 0.0  # 4 out; the NaN says nothing
    none = np.zeros(5, dtype=bool)
    assert within_share(error, 2.5, none) is None
    assert error_percentiles(error, none) == {"p50": None, "p90": None, "p99": None}


def test_two_maneuvers_have_their_own_phases() -> None:
    t = np.arange(50.0)
    intervals = ((30.0, 35.0), (10.0, 20.0))  # any order
    phases = maneuver_phases(intervals, t)
    assert list(phases) == ["maneuver_1", "after_1", "maneuver_2", "after_2"]
    expect = {
        "maneuver_1": (10, 20),
        "after_1": (20, 30),
        "maneuver_2": (30, 35),
        "after_2": (35, 50),  # to the run's end
    }
    for name, (a, b) in expect.items():
        np.testing.assert_array_equal(np.flatnonzero(phases[name]), np.arange(a, b), name)
    segments, before_during_after = masks(intervals, t)
    # the existing phases: during spans both maneuvers and the leg between them
    np.testing.assert_array_equal(np.flatnonzero(before_during_after["during"]), np.arange(10, 35))
    np.testing.assert_array_equal(np.flatnonzero(segments["after"]), np.arange(10, 50))
    assert merged(((10.0, 20.0), (15.0, 25.0), (30.0, 31.0))) == ((10.0, 25.0), (30.0, 31.0))
    assert maneuver_phases((), t) == {}


def _truth_and_estimates(runs: int = 2) -> tuple[ScenarioTruth, Estimates]:
    """Level flight north at 100 m/s, 1 km ahead; maneuvers at 10-20 s and 30-35 s."""
    t = np.arange(50.0)
    vel = np.tile([0.0, 100.0, 0.0], (runs, t.size, 1))
    observer = np.zeros((runs, t.size, 3))
    target = np.tile([0.0, 1000.0, 0.0], (runs, t.size, 1))
    truth = ScenarioTruth(t, observer, target, vel, ((10.0, 20.0), (30.0, 35.0)))
    x = np.concatenate([vel, target - observer], axis=-1)
    x[:, 0] = np.nan  # no estimate at the first step (a two-point start)
    x[:, 30:35, 2] = 3.0  # 3 m/s off in the vertical during the second maneuver only
    flags = np.zeros((runs, t.size), dtype=bool)
    est = Estimates(
        x=x,
        p=None,
        nis=np.full((runs, t.size), 3.0),
        statistic=np.full((runs, t.size), 15.0),
        maneuver=flags,
        accepted=~flags,
        gated=flags,
    )
    return truth, est


def test_the_report_has_every_phase_and_quantity(scenario2: ScenarioConfig) -> None:
    truth, est = _truth_and_estimates()
    report = to_json(evaluate(scenario2, 1, truth, est))
    json.dumps(report, allow_nan=False)
    phases = ["before", "during", "after", "maneuver_1", "after_1", "maneuver_2", "after_2"]
    quantities = ["course", "speed", "elevation", "vertical_speed"]
    assert list(report["within_tolerance"]) == phases
    assert list(report["error_percentiles"]) == phases
    assert report["maneuver_intervals_s"] == [[10.0, 20.0], [30.0, 35.0]]
    assert list(report["tolerances"]) == quantities
    assert report["tolerances"]["vertical_speed"] == 1.0
    within = report["within_tolerance"]
    assert within["maneuver_2"]["vertical_speed"] == 0.0
    assert within["after_1"]["vertical_speed"] == 1.0
    assert within["during"]["vertical_speed"] == pytest.approx(20 / 25)  # 5 of its 25 steps out
    assert within["maneuver_2"]["speed"] == 1.0  # sqrt(100^2 + 9) - 100 = 0.045 m/s
    assert report["error_percentiles"]["maneuver_2"]["vertical_speed"]["p50"] == 3.0
    assert report["error_percentiles"]["before"]["vertical_speed"]["p99"] == 0.0
    conv = report["convergence"]
    assert conv["after"]["vertical_speed"]["median_s"] == 35.0  # within again from 35 s
    assert conv["after"]["vertical_speed"]["paper_s"] is None  # the paper has no vertical
    assert conv["after"]["total"]["median_s"] == 10.0  # Table 2's total is not moved by it
    table = format_table(report)
    assert "vertical_speed (1 m/s)" in table
    assert [line.split()[0] for line in table.splitlines()[-7:]] == phases
    assert "0% 3.00/3.00/3.00" in table.splitlines()[-2]  # maneuver_2's vertical speed


def test_estimates_and_truth_must_be_the_same_runs(scenario2: ScenarioConfig) -> None:
    truth, _ = _truth_and_estimates(2)
    _, est = _truth_and_estimates(3)
    with pytest.raises(ValueError, match="against a truth of"):
        evaluate(scenario2, 1, truth, est)
