"""Shipped scenarios by name: the defaults of every command, from any working directory."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest

from mavtrack import shipped
from mavtrack.bench import filterstep
from mavtrack.cli import build_parser, main
from mavtrack.shipped import (
    DEFAULT_SCENARIO,
    ScenarioNotFound,
    resolve_scenario,
    scenario_names,
    shipped_scenario,
)
from tests.conftest import CONFIG_DIR


def test_the_names_are_the_shipped_files_but_the_trackers() -> None:
    files = {p.stem for p in CONFIG_DIR.glob("*.toml")} - {"tracker"}
    assert scenario_names() == sorted(files)
    assert DEFAULT_SCENARIO in scenario_names()
    for name in scenario_names():
        path = shipped_scenario(name)
        assert path.read_bytes() == (CONFIG_DIR / f"{name}.toml").read_bytes(), name


def test_a_name_or_an_existing_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # nothing of the tree here
    assert resolve_scenario("scenario2") == shipped_scenario("scenario2")
    assert resolve_scenario(CONFIG_DIR / "scenario1.toml") == CONFIG_DIR / "scenario1.toml"
    (tmp_path / "scenario2").write_text("a file of that name wins over the name")
    assert resolve_scenario("scenario2") == Path("scenario2")


@pytest.mark.parametrize("text", ["nosuch", "config/scenario2.toml", "tracker", "scenario2.toml"])
def test_neither_lists_the_shipped_names(
    text: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioNotFound) as caught:
        resolve_scenario(text)
    message = str(caught.value)
    assert message.startswith(f"{text}: no such file, and not the name of a shipped scenario")
    assert "shipped: " + ", ".join(scenario_names()) in message
    with pytest.raises(ScenarioNotFound, match="not a shipped scenario"):
        shipped_scenario(text)


def test_a_zipped_install_copies_the_file_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive = tmp_path / "mavtrack.zip"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("scenarios/scenario2.toml", (CONFIG_DIR / "scenario2.toml").read_text())
        z.writestr("scenarios/tracker.toml", "")
    monkeypatch.setattr(shipped, "_folder", lambda: zipfile.Path(archive, "scenarios/"))
    assert scenario_names() == ["scenario2"]
    path = shipped_scenario("scenario2")
    assert path.is_file() and path.read_bytes() == (CONFIG_DIR / "scenario2.toml").read_bytes()


def test_every_default_is_the_shipped_scenario2() -> None:
    parser = build_parser()
    for command in ("sim", "demo"):
        assert parser.parse_args([command]).scenario == shipped_scenario(DEFAULT_SCENARIO)
    assert parser.parse_args(["compare", "scenario1", "scenario2"]).files == [
        shipped_scenario("scenario1"),
        shipped_scenario("scenario2"),
    ]
    assert shipped_scenario(DEFAULT_SCENARIO) == filterstep.SCENARIO


def test_scenario_by_name_from_elsewhere(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["scenario", "scenario2", "--runs", "2", "--json", "r.json"]) == 0
    assert "scenario2: 2 Monte Carlo runs, seed 1" in capsys.readouterr().out
    assert json.loads((tmp_path / "r.json").read_text())["runs"] == 2


UNKNOWN = [
    ["scenario", "nosuch"],
    ["compare", "scenario1", "nosuch"],
    ["sim", "--scenario", "nosuch"],
    ["demo", "--scenario", "nosuch"],
]


@pytest.mark.parametrize("argv", UNKNOWN)
def test_an_unknown_scenario_exits_2_naming_the_shipped_ones(
    argv: list[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as caught:
        main(argv)
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert "nosuch: no such file, and not the name of a shipped scenario" in err
    assert ", ".join(scenario_names()) in err
