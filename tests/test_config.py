from __future__ import annotations

from pathlib import Path

import pytest

from mavtrack.config import ConfigError, ScenarioConfig, load, load_scenario
from tests.conftest import CONFIG_DIR

SCENARIO_FILES = sorted(CONFIG_DIR.glob("scenario*.toml"))


def test_config_dir_has_the_paper_scenarios() -> None:
    names = {p.name for p in SCENARIO_FILES}
    assert {"scenario1.toml", "scenario2.toml"} <= names


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.name)
def test_every_scenario_file_validates(path: Path) -> None:
    cfg = load_scenario(path)
    assert cfg.name == path.stem
    assert cfg.filter.params().window == cfg.filter.window


def test_table_1_values(scenario1: ScenarioConfig, scenario2: ScenarioConfig) -> None:
    for cfg, rng_m, c0, c1 in ((scenario1, 2000, 135, 235), (scenario2, 3000, 170, 295)):
        t = cfg.target
        assert (t.initial_range_m, t.initial_bearing_deg, t.initial_elevation_deg) == (rng_m, 0, 0)
        assert (t.speed_mps, t.course_deg) == (400, c0)
        assert t.maneuver is not None
        assert (t.maneuver.course_deg, t.maneuver.start_s, t.maneuver.turn_rate_dps) == (c1, 300, 3)
        assert (cfg.observer.speed_mps, cfg.observer.course_deg) == (20, 90)
        s = cfg.sensor
        assert (s.range_sigma_m, s.bearing_sigma_deg, s.elevation_sigma_deg) == (10, 0.33, 0.33)
        assert cfg.run.measurement_interval_s == 1.0


def write_variant(tmp_path: Path, old: str, new: str) -> Path:
    text = (CONFIG_DIR / "scenario2.toml").read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_wrong_unit_names_file_field_and_suggests(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "initial_range_m = 3000.0", "initial_range_km = 3.0")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert str(path) in msg
    assert "target.initial_range_km: unknown key; did you mean 'initial_range_m'?" in msg
    assert "target.initial_range_m: Field required" in msg


def test_unknown_key_is_rejected(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "[sensor]\n", "[sensor]\ncolour = 'red'\n")
    with pytest.raises(ConfigError, match=r"sensor\.colour: unknown key; expected one of"):
        load_scenario(path)


def test_bad_value_names_field_and_value(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "range_sigma_m = 10.0", "range_sigma_m = -1.0")
    with pytest.raises(
        ConfigError, match=r"sensor\.range_sigma_m: Input should be greater than 0 \(got -1\.0\)"
    ):
        load_scenario(path)


def test_maneuver_after_run_end_is_rejected(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "start_s = 300.0", "start_s = 900.0")
    with pytest.raises(ConfigError, match=r"must be before run\.duration_s"):
        load_scenario(path)


def test_unreadable_and_invalid_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "x.toml"
    bad.write_text("name = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load(bad, ScenarioConfig)


def test_imm_modes_are_checked_and_reach_the_filter() -> None:
    path = CONFIG_DIR / "scenario2.toml"
    cfg = load_scenario(path, ['filter.imm.modes=["cv", "maneuver"]'])
    assert cfg.filter.imm_params().modes == ("cv", "maneuver")
    assert load_scenario(path).filter.imm_params().modes == ("cv", "right", "left")
    with pytest.raises(ConfigError, match=r"filter\.imm\.modes: Value error, 'cv' first"):
        load_scenario(path, ['filter.imm.modes=["left", "cv"]'])
    with pytest.raises(ConfigError, match=r"filter\.imm\.modes\.1: Input should be 'cv'"):
        load_scenario(path, ['filter.imm.modes=["cv", "up"]'])


def test_the_config_knows_every_imm_mode_and_the_wire_has_room_for_them() -> None:
    from typing import get_args

    from mavtrack.config import ImmConfig
    from mavtrack.filter.imm_params import MAX_MODES, MODE_KINDS
    from mavtrack.mavlink.messages import MODE_PROBABILITY_LEN

    (literal, _) = get_args(ImmConfig.model_fields["modes"].annotation)
    assert get_args(literal) == MODE_KINDS
    assert MAX_MODES == len(MODE_KINDS) <= MODE_PROBABILITY_LEN


def test_a_table_level_error_does_not_repeat_the_table(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "start_s = 300.0", "start_s = 900.0")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.endswith(
        "bad.toml: (top level): Value error, target.maneuver.start_s (900.0) must be before "
        "run.duration_s (600.0)"
    )
    assert "(got" not in message and "sensor" not in message


def test_models_are_frozen(scenario2: ScenarioConfig) -> None:
    with pytest.raises(Exception, match="frozen"):
        scenario2.sensor.range_sigma_m = 5.0  # type: ignore[misc]


def test_overrides_apply_before_validation() -> None:
    cfg = load_scenario(
        CONFIG_DIR / "scenario2.toml",
        ["filter.sigma_w_mps2=1.5", "run.duration_s=900", 'filter.initiation="single_point"'],
    )
    assert cfg.filter.sigma_w_mps2 == 1.5 and cfg.run.duration_s == 900.0
    assert cfg.filter.initiation == "single_point"
    with pytest.raises(
        ConfigError, match=r"filter\.window: Input should be greater than or equal to 1"
    ):
        load_scenario(CONFIG_DIR / "scenario2.toml", ["filter.window=0"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        load_scenario(CONFIG_DIR / "scenario2.toml", ["filter.window"])
    with pytest.raises(ConfigError, match="unknown key"):
        load_scenario(CONFIG_DIR / "scenario2.toml", ["filter.windw=3"])


def test_tracker_config_validates_and_defaults_match_file() -> None:
    from mavtrack.config import TrackerConfig, load_tracker

    cfg = load_tracker(CONFIG_DIR / "tracker.toml")
    assert cfg == TrackerConfig()  # every default is written out in the file, unchanged
    assert cfg.service.component_id == 191 and cfg.frame.origin is None


def test_tracker_toml_writes_out_every_default() -> None:
    """config/tracker.toml shows every key of the tracker's configuration (the defaults are
    written once, in the code; the file is their visible copy, checked equal above)."""
    import tomllib

    from pydantic import BaseModel

    from mavtrack.config import TrackerConfig

    def keys(model: type[BaseModel], prefix: str = "") -> set[str]:
        out: set[str] = set()
        for name, field in model.model_fields.items():
            kind = field.annotation
            if isinstance(kind, type) and issubclass(kind, BaseModel):
                out |= keys(kind, f"{prefix}{name}.")
            else:
                out.add(prefix + name)
        return out

    def present(table: dict[str, object], prefix: str = "") -> set[str]:
        out: set[str] = set()
        for k, v in table.items():
            out |= present(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k}
        return out

    text = (CONFIG_DIR / "tracker.toml").read_text()
    missing = keys(TrackerConfig) - present(tomllib.loads(text)) - {"frame.origin"}
    assert not missing, f"config/tracker.toml does not show {sorted(missing)}"


def test_scenarios_do_not_repeat_the_estimators_defaults() -> None:
    """A scenario's [filter] says only what differs from the defaults (written once)."""
    import tomllib

    from mavtrack.config import FilterConfig

    defaults = FilterConfig().model_dump()
    for path in sorted(CONFIG_DIR.glob("scenario*.toml")):
        table = tomllib.loads(path.read_text()).get("filter", {})
        repeated = [k for k, v in table.items() if k != "imm" and defaults.get(k) == v]
        repeated += [
            f"imm.{k}" for k, v in table.get("imm", {}).items() if defaults["imm"].get(k) == v
        ]
        assert not repeated, f"{path.name} repeats defaults {repeated}"
