"""Chunks of runs on a Dask cluster (two worker processes here): the single process's numbers."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from mavtrack.cli import main
from mavtrack.config import ScenarioConfig
from mavtrack.evaluation.compare import comparison_json
from mavtrack.evaluation.report import to_json
from mavtrack.scenario_runs import compare, scenario_stats
from tests.conftest import CONFIG_DIR
from tests.evaluation.test_compare import short

distributed = pytest.importorskip(
    "distributed", reason="Dask's distributed is not installed (the extra mavtrack[dask])"
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster.scheduler_address


def test_scenario_on_the_cluster_is_the_single_process_run(
    scenario2: ScenarioConfig, scheduler: str
) -> None:
    cfg = short(scenario2, 330.0)
    here = to_json(scenario_stats(cfg, 350, 6))
    there = to_json(scenario_stats(cfg, 350, 6, scheduler=scheduler))
    assert json.dumps(there) == json.dumps(here)


def test_compare_on_the_cluster_is_the_whole_run(scenario2: ScenarioConfig, scheduler: str) -> None:
    cfg = short(scenario2, 330.0)
    kept = comparison_json(compare(cfg, 120, 2))
    there = comparison_json(compare(cfg, 120, 2, keep_runs=False, scheduler=scheduler))
    assert json.dumps(there) == json.dumps(kept)


def test_cli_sweep_on_the_cluster_writes_the_same_file(tmp_path: Path, scheduler: str) -> None:
    args = [
        "compare", str(CONFIG_DIR / "scenario2.toml"), "--runs", "3",
        "--set", "run.duration_s=320", "--sweep", "filter.imm.sojourn_cv_s=60,600",
    ]  # fmt: skip
    here, there = tmp_path / "here.json", tmp_path / "there.json"
    assert main([*args, "--json", str(here)]) == 0
    assert main([*args, "--json", str(there), "--scheduler", scheduler]) == 0
    assert there.read_text() == here.read_text()
