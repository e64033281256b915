"""The information limit, the consistency statistics and `mavtrack compare`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mavtrack.cli import main
from mavtrack.config import ScenarioConfig, load_scenario
from mavtrack.evaluation.compare import (
    Comparison,
    comparison_json,
    efficiency,
    format_comparison,
    method_json,
)
from mavtrack.evaluation.consistency import band, consistency
from mavtrack.evaluation.crb import true_transition
from mavtrack.evaluation.report import format_table, to_json
from mavtrack.filter import range_bearing_elevation
from mavtrack.filter.initiation import two_point
from mavtrack.filter.turn import turn_transition
from mavtrack.scenario_runs import bound, compare, run_scenario
from mavtrack.sim.scenario import truth
from mavtrack.sim.sensor import measure_truth
from tests.conftest import CONFIG_DIR, without_maneuver


def short(cfg: ScenarioConfig, duration_s: float) -> ScenarioConfig:
    return cfg.model_copy(update={"run": cfg.run.model_copy(update={"duration_s": duration_s})})


def test_band_is_the_chi_square_band_of_the_average() -> None:
    lo, hi = band(6, 100)
    assert (round(lo, 2), round(hi, 2)) == (5.34, 6.70)
    lo, hi = band(3, 100)
    assert (round(lo, 2), round(hi, 2)) == (2.54, 3.50)


def test_true_transition_of_a_level_turn_is_the_coordinated_turn() -> None:
    w, dt = np.radians(3.0), 1.0
    v0 = np.array([100.0, 380.0, 0.0])
    v1 = turn_transition(dt, w)[:3, :3] @ v0
    np.testing.assert_allclose(true_transition(v0, v1, dt), turn_transition(dt, w), atol=1e-12)
    straight = true_transition(v0, v0, 2.0)
    np.testing.assert_allclose(straight, turn_transition(2.0, 0.0))


def test_bound_starts_at_the_two_point_information(scenario2: ScenarioConfig) -> None:
    """With no plant noise, J_1^-1 is the covariance of two-point differencing at the truth."""
    cfg = short(scenario2, 50.0)
    b = bound(cfg)
    assert np.isnan(b.position_m[0]) and b.sigma_w_mps2 == 0.0
    tr = truth(cfg)
    z = measure_truth(tr.relative_enu_m)
    r = np.diag([10.0, np.radians(0.33), np.radians(0.33)]) ** 2
    obs = tr.observer.position_enu_m
    first, second = (range_bearing_elevation(z[k], r) for k in (0, 1))
    _, p = two_point(first, second, 1.0, obs[1] - obs[0])
    np.testing.assert_allclose(b.covariance[1], p, rtol=1e-6, atol=1e-9)
    # information only grows without plant noise; with it, the bound is larger
    assert np.all(np.diff(b.velocity_mps[1:]) < 0)
    noisy = bound(cfg, 0.1)
    assert np.all(noisy.velocity_mps[2:] > b.velocity_mps[2:])


def test_matched_straight_target_the_paper_filter_is_efficient_and_consistent(
    scenario2: ScenarioConfig,
) -> None:
    """Truth with the filter's own plant noise, no turn: RMSE at the bound, NEES in its band."""
    cfg = short(without_maneuver(scenario2, 0.1), 150.0)
    cfg = cfg.model_copy(
        update={"filter": cfg.filter.model_copy(update={"confidence": 0.999999})}
    )  # no false maneuver declarations: the plain EKF
    result = run_scenario(cfg, 60, 5, store_covariance=True)
    eff = efficiency(result, bound(cfg))["before"]
    assert eff["position"] is not None and eff["velocity"] is not None
    assert 0.85 < eff["position"] < 1.15 and 0.85 < eff["velocity"] < 1.15
    c = consistency(result)
    assert c.nees.inside["all"] is not None and c.nees.inside["all"] > 0.75
    assert c.nis.inside["all"] is not None and c.nis.inside["all"] > 0.75
    assert np.isnan(c.nees.values[0]) and np.isfinite(c.nees.values[1])


def test_an_overconfident_filter_is_above_the_band(scenario2: ScenarioConfig) -> None:
    cfg = short(without_maneuver(scenario2, 1.0), 150.0)  # the truth wanders 10x the model
    c = consistency(run_scenario(cfg, 30, 2, store_covariance=True))
    assert c.nees.summary()["median"] > c.nees.band[1]  # type: ignore[operator]


def test_compare_runs_every_method_on_the_same_measurements(scenario1: ScenarioConfig) -> None:
    cfg = short(scenario1, 360.0)
    comp = compare(cfg, 4, 7)
    assert list(comp.methods) == ["paper", "imm", "vsimm"]
    paper, imm = comp.methods["paper"].result, comp.methods["imm"].result
    assert paper.truth is imm.truth  # drawn once: the same runs, so the same measurements
    assert comp.methods["paper"].mode_probabilities is None
    reports = comparison_json(comp)
    assert [r["method"] for r in reports] == ["paper", "imm", "vsimm"]
    for rep, m in zip(reports, comp.methods.values(), strict=True):
        base = to_json(m.result)
        assert set(base) < set(rep) and rep["scenario"] == "scenario1"
        assert rep["convergence"] == base["convergence"]
        assert len(rep["bound"]["velocity_mps"]) == len(rep["rmse"]["time_s"])
        assert set(rep["consistency"]) == {"nees", "nis"}
    for r in reports[1:]:
        assert set(r["mode_probabilities"]) == {"cv", "right", "left"}
    # the VSIMM runs the straight model alone until the turn (at 300 s): all on "cv"
    vsimm_cv = np.array(reports[2]["mode_probabilities"]["cv"][2:250], dtype=float)
    assert (vsimm_cv == 1.0).all()
    text = format_comparison(comp)
    assert "--- method: paper" in text and "--- method: imm" in text and "summary" in text
    assert "--- method: vsimm" in text
    with pytest.raises(ValueError, match="unknown method"):
        compare(cfg, 2, 1, ("kalman",))


def test_every_new_scenario_runs_through_compare() -> None:
    for name in ("scenario3_climb", "scenario4_weave", "scenario5_slow_far"):
        cfg = short(load_scenario(CONFIG_DIR / f"{name}.toml"), 200.0)
        comp = compare(cfg, 2, 1)
        for m in comp.methods.values():
            assert np.isfinite(m.result.estimates.x[:, 1:]).all()


def test_cli_compare_writes_a_list_per_scenario_and_method(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "c.json"
    files = [str(CONFIG_DIR / "scenario2.toml"), str(CONFIG_DIR / "scenario6_observer_turn.toml")]
    code = main(
        ["compare", *files, "--runs", "2", "--json", str(out), "--set", "run.duration_s=420"]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "summary: scenario2" in printed and "summary: scenario6_observer_turn" in printed
    data = json.loads(out.read_text())
    assert [(d["scenario"], d["method"]) for d in data] == [
        ("scenario2", "paper"),
        ("scenario2", "imm"),
        ("scenario2", "vsimm"),
        ("scenario6_observer_turn", "paper"),
        ("scenario6_observer_turn", "imm"),
        ("scenario6_observer_turn", "vsimm"),
    ]
    assert all(d["runs"] == 2 for d in data)


def test_a_run_that_ends_in_the_turn_gives_strict_json(scenario2: ScenarioConfig) -> None:
    """No step after the turn: that phase's numbers are null, never NaN (which is not JSON)."""
    result = run_scenario(short(scenario2, 320.0), 2, 1)
    report = to_json(result)
    assert report["maneuver_flags"]["after"] is None
    assert report["maneuver_flags"]["during"] is not None
    json.dumps(report, allow_nan=False)
    assert "flagged      -" in format_table(report)


def test_imm_follows_the_turn_and_its_straight_leg_price_is_the_switching_prior(
    scenario2: ScenarioConfig,
) -> None:
    """After the turn the IMM is far closer than the paper's Q x 10; before it, what it pays for
    being ready to turn falls with the prior time between turns, while detection barely slows
    (the sweep of docs/compare.md, on 20 runs)."""

    def run(sojourn_s: float) -> Comparison:
        imm = scenario2.filter.imm.model_copy(update={"sojourn_cv_s": sojourn_s})
        cfg = short(scenario2, 420.0)
        return compare(
            cfg.model_copy(update={"filter": cfg.filter.model_copy(update={"imm": imm})}), 20, 1
        )

    textbook, rare = run(120.0), run(12000.0)
    reports = {name: method_json(textbook, name) for name in ("paper", "imm")}
    after = {name: r["rmse"]["mean"]["after"]["velocity_mps"] for name, r in reports.items()}
    assert after["imm"] < after["paper"] / 5
    before = [
        method_json(c, "imm")["rmse"]["mean"]["before"]["velocity_mps"] for c in (textbook, rare)
    ]
    assert before[1] < 0.7 * before[0]
    delays = [
        method_json(c, "imm")["maneuver_flags"]["detection_delay_s"]["median_s"]
        for c in (textbook, rare)
    ]
    assert delays[0] <= delays[1] <= delays[0] + 2.0
