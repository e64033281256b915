"""`mavtrack compare --sweep`: one setting over several values, on the same runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mavtrack.cli import main
from mavtrack.config import load_scenario
from mavtrack.evaluation.sweep import format_sweep, parse_sweep, sweep_json
from mavtrack.scenario_runs import compare
from tests.conftest import CONFIG_DIR

SHORT = "run.duration_s=330"  # through the turn's start at 300 s, so detection is measured


def test_parse_sweep_reads_toml_values() -> None:
    sweep = parse_sweep("filter.imm.sojourn_cv_s=120, 1200.5,12000")
    assert sweep.key == "filter.imm.sojourn_cv_s" and sweep.values == (120, 1200.5, 12000)
    assert [sweep.override(v) for v in sweep.values][1] == "filter.imm.sojourn_cv_s=1200.5"
    named = parse_sweep('filter.initiation="two_point","single_point"')
    assert named.override("single_point") == 'filter.initiation="single_point"'
    assert parse_sweep("a.b=true,false").override(False) == "a.b=false"
    lists = parse_sweep('filter.imm.modes=["cv","right"],["cv","maneuver"]')
    assert lists.values == (["cv", "right"], ["cv", "maneuver"])
    assert lists.override(lists.values[1]) == 'filter.imm.modes=["cv", "maneuver"]'


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("filter.sigma_w_mps2", "KEY=V1,V2"),
        ("=1,2", "KEY=V1,V2"),
        ("filter.sigma_w_mps2=", "KEY=V1,V2"),
        ("filter.initiation=two_point", "strings go in quotes"),
        ('filter.method="imm"', "compare runs every method"),
        ("filter.window=[[1]],[2]", "a list of them"),
        ("filter.window={a=1}", "a list of them"),
        ("filter.window=1,,2", "not TOML values"),
    ],
)
def test_parse_sweep_says_what_is_wrong(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_sweep(text)


def test_each_value_reaches_the_filter_and_the_runs_are_the_same() -> None:
    sweep = parse_sweep("filter.imm.sojourn_cv_s=60,6000")
    path = CONFIG_DIR / "scenario2.toml"
    comps = [compare(load_scenario(path, [SHORT, sweep.override(v)]), 3, 1) for v in sweep.values]
    assert [c.cfg.filter.imm.sojourn_cv_s for c in comps] == [60, 6000]
    paper = [c.methods["paper"].result.estimates.x for c in comps]
    imm = [c.methods["imm"].result.estimates.x for c in comps]
    # an IMM setting leaves the paper's filter alone: the same measurements at each value
    assert np.array_equal(paper[0], paper[1], equal_nan=True)
    assert not np.array_equal(imm[0], imm[1], equal_nan=True)
    reports = sweep_json(sweep, comps)
    assert [(r["sweep"]["value"], r["method"]) for r in reports] == [
        (60, "paper"),
        (60, "imm"),
        (60, "vsimm"),
        (6000, "paper"),
        (6000, "imm"),
        (6000, "vsimm"),
    ]
    text = format_sweep(sweep, comps).splitlines()
    assert text[0].startswith("=== sweep of filter.imm.sojourn_cv_s on scenario2 (3 runs")
    assert text[1].split()[:3] == ["value", "method", "total"]
    assert [line.split()[:2] for line in text[2:]] == [
        ["60", "paper"],
        ["60", "imm"],
        ["60", "vsimm"],
        ["6000", "paper"],
        ["6000", "imm"],
        ["6000", "vsimm"],
    ]


def test_cli_sweep_writes_every_value_and_its_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.json"
    args = ["compare", str(CONFIG_DIR / "scenario2.toml"), "--runs", "2", "--set", SHORT]
    code = main([*args, "--sweep", "filter.imm.turn_rate_dps=2.0,4.0", "--json", str(out)])
    assert code == 0
    assert "=== sweep of filter.imm.turn_rate_dps on scenario2" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert [d["sweep"] for d in data][::3] == [
        {"key": "filter.imm.turn_rate_dps", "value": 2.0},
        {"key": "filter.imm.turn_rate_dps", "value": 4.0},
    ]
    figures = tmp_path / "figures"
    assert main([*args, "--sweep", "filter.sigma_w_mps2=0.1,1.0", "--plots", str(figures)]) == 0
    assert (figures / "scenario2" / "sweep_filter.sigma_w_mps2.png").stat().st_size > 10_000
    # a setting of the run: every value on its own time grid, with its own bound
    assert main([*args, "--sweep", "run.duration_s=320,330", "--plots", str(figures)]) == 0
    assert (figures / "scenario2" / "sweep_run.duration_s.png").stat().st_size > 10_000
    assert main([*args, "--sweep", "filter.initiation=single_point"]) == 2
    assert "strings go in quotes" in capsys.readouterr().err
