"""The bench's peers give mavtrack's estimates (to 1e-6), and the harness's JSON has its shape.

Correctness only: nothing here asserts a time. Skipped without the ``bench`` extra.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("filterpy")
pytest.importorskip("stonesoup")

from mavtrack.bench import FIGURES, BenchSizes, format_table, run_bench
from mavtrack.bench.filterstep import (
    AGREEMENT_RTOL,
    agreement,
    run_filter_step,
    scenario_inputs,
)
from mavtrack.bench.footprint import FootprintSizes
from mavtrack.bench.montecarlo import run_monte_carlo
from mavtrack.bench.peers import StoneSoupRunner
from mavtrack.bench.scale import ScaleSizes
from mavtrack.bench.service import ServiceSizes
from mavtrack.config import ScenarioConfig


def shortened(cfg: ScenarioConfig, duration_s: float) -> ScenarioConfig:
    return cfg.model_copy(update={"run": cfg.run.model_copy(update={"duration_s": duration_s})})


def test_filterpy_and_stonesoup_give_mavtracks_estimates(scenario2: ScenarioConfig) -> None:
    cfg = shortened(scenario2, 340.0)  # through the start of the turn at 300 s
    fig = run_filter_step(scenario_inputs(cfg), repeats=1, turn_s=300.0, stonesoup_steps=10)
    for name in ("mavtrack_core", "filterpy", "stonesoup"):
        a = fig.agreements[name]
        assert a.ok and a.steps == 339, (name, a)
        assert a.max_rel_x < AGREEMENT_RTOL and a.max_rel_p < AGREEMENT_RTOL
    # Stone Soup's own finite-difference Jacobian is reported, and it is not the same filter
    assert not fig.agreements["stonesoup_finite_difference_before_turn"].ok
    assert fig.steps_of["stonesoup"] == 10 and fig.per_step_us("stonesoup") > 0


def test_the_agreement_check_catches_a_wrong_convention(scenario2: ScenarioConfig) -> None:
    """Stone Soup with its axes as they come (x east): its bearing is not ours."""
    inputs = scenario_inputs(shortened(scenario2, 30.0))
    right = StoneSoupRunner(inputs)
    ref = right.run()
    wrong = StoneSoupRunner(inputs)
    wrong.measurement_model.mapping = (3, 4, 5)  # counter-clockwise from east
    assert agreement(ref, right.run()).ok
    assert not agreement(ref, wrong.run()).ok
    x, p = ref
    assert not agreement(ref, (x * (1 + 1e-5), p)).ok


def test_monte_carlo_peers_match_the_batch(scenario2: ScenarioConfig) -> None:
    cfg = shortened(scenario2, 60.0)
    fig = run_monte_carlo(cfg, runs=4, repeats=1, filterpy_runs=4, stonesoup_runs=1)
    assert fig.agreements["filterpy"].ok and fig.agreements["filterpy"].steps == 4 * 59
    assert fig.agreements["stonesoup"].ok and fig.agreements["stonesoup"].steps == 59
    assert fig.filterpy_runs == 4 and fig.stonesoup_runs == 1
    # a peer's time is scaled to the full count from the runs it made
    assert fig.scaled_s("stonesoup") == pytest.approx(fig.stonesoup.median_s * 4)


TINY = BenchSizes(
    step_repeats=1,
    stonesoup_steps=5,
    mc_runs=2,
    mc_repeats=1,
    mc_filterpy_runs=2,
    mc_stonesoup_runs=1,
    mc_peer_repeats=1,
    mc_imm_peer_runs=1,
    service=ServiceSizes(
        targets=4,
        rounds=10,
        repeats=1,
        sustained_s=0.5,
        latency_measurements=40,
        memory_short=40,
        memory_long=80,
    ),
    replay_duration_s=30.0,
    replay_rate_hz=5.0,
    replay_repeats=1,
    junk_datagrams=20,
    junk_repeats=1,
    scale=ScaleSizes(
        tracks=(1, 2),
        vehicles=(1, 2),
        vehicle_tracks=2,
        block_measurements=4,
        repeats=1,
        over_bound=None,
        loopback_tracks=(),
    ),
    footprint=FootprintSizes(repeats=1, idle_heartbeats=1),
    mc_memory_runs=(2, 4),  # mavtrack scenario --runs 2, then 4
)


@pytest.mark.slow
def test_report_shape_on_a_tiny_run() -> None:
    report = run_bench(quick=True, sizes=TINY)
    report = json.loads(json.dumps(report))  # JSON-ready
    assert report["schema"] == "mavtrack-bench/1" and report["quick"] is True
    assert set(report["figures"]) == set(FIGURES)
    for name, fig in report["figures"].items():
        assert isinstance(fig["unit"], str) and fig["median"], name
        assert all(isinstance(v, float) and v > 0 for v in fig["median"].values()), name
    for name in ("filter_step", "monte_carlo"):
        ratio = report["figures"][name]["ratio"]
        median = report["figures"][name]["median"]
        assert set(ratio) == {"filterpy", "stonesoup"}
        assert ratio["filterpy"] == pytest.approx(median["mavtrack"] / median["filterpy"])
    svc = report["figures"]["service"]
    assert svc["capacity_lost"] == 0
    assert svc["ratio"]["bare_pymavlink"] == pytest.approx(
        svc["median"]["serve"] / svc["median"]["bare_pymavlink"]
    )
    assert svc["latency_ms"]["count"] == 40 and svc["latency_ms"]["lost"] == 0
    assert 0 < svc["latency_ms"]["p50"] <= svc["latency_ms"]["p99"] <= svc["latency_ms"]["max"]
    rep = report["figures"]["replay"]
    assert rep["estimates"] == rep["recording"]["measurements"] == 151
    foreign = report["figures"]["replay_foreign"]
    assert foreign["tlog"]["source"] in ("shared", "generated")
    assert 0 < foreign["unpacked_share"] < 0.5  # most records counted from their header
    junk = report["figures"]["junk"]
    assert set(junk["by_kind"]) == {"random", "text", "magic"}
    assert junk["lowest_ratio"] == min(k["ratio"]["pymavlink"] for k in junk["by_kind"].values())
    mem = report["figures"]["memory"]
    assert mem["growth_mb"] == pytest.approx(mem["median"]["long"] - mem["median"]["short"])
    whats = [t["figure"] for t in report["targets"]]
    assert set(whats) == set(FIGURES)  # every figure has a target (the IMM step's: <= 0.3)
    assert all(isinstance(t["met"], bool) for t in report["targets"])
    imm = report["figures"]["imm_step"]
    assert imm["agreement"]["ok"] and imm["agreement"]["max_abs_mode_probability"] < 1e-6
    assert imm["ratio_vsimm"]["filterpy"] == pytest.approx(
        imm["median"]["mavtrack_vsimm"] / imm["median"]["filterpy"]
    )
    estimators = report["figures"]["monte_carlo"]["estimators"]
    assert set(estimators) == {"paper", "imm", "vsimm"}
    assert estimators["imm"]["agreement"]["ok"] and estimators["vsimm"]["agreement"] is None
    mc_targets = [t["what"] for t in report["targets"] if t["figure"] == "monte_carlo"]
    assert [w.split(":")[0] for w in mc_targets if ":" in w] == ["imm", "vsimm"]
    assert imm["ratio"]["filterpy"] == pytest.approx(
        imm["median"]["mavtrack"] / imm["median"]["filterpy"]
    )
    table = format_table(report)
    for words in ("filter step", "IMM step", "Monte Carlo 2 x 601", "service capacity", "RSS"):
        assert words in table
    # figure rows + monte_carlo_memory's (+ the foreign replay's and 3 junk kinds'), target
    # rows + its flatness (+ the foreign replay's and junk's)
    assert len([line for line in table.splitlines() if line.startswith("| ")]) == 1 + 26 + 1 + 18
    assert np.isfinite(report["elapsed_s"])
