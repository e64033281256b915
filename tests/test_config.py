from __future__ import annotations

import re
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
    # a key whose default is None (unset) has no TOML value: it is shown commented out
    commented: set[str] = set()
    current = ""
    for line in text.splitlines():
        header = re.match(r"^\[(\w+)\]", line)
        if header:
            current = header.group(1)
        unset = re.match(r"^# (\w+) = ", line)
        if unset and current:
            commented.add(f"{current}.{unset.group(1)}")
    missing = keys(TrackerConfig) - present(tomllib.loads(text)) - commented - {"frame.origin"}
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


# --- speed changes, observer climbs, recorded targets ------------------------------------------

SCENARIO7 = CONFIG_DIR / "scenario7_speed_climb.toml"


def test_the_speed_climb_scenario_has_its_new_keys() -> None:
    cfg = load_scenario(SCENARIO7)
    assert [(c.start_s, c.speed_mps, c.acceleration_mps2) for c in cfg.target.speed_changes] == [
        (150.0, 250.0, 2.0),
        (350.0, 150.0, 2.5),
    ]
    assert [(c.start_s, c.pitch_deg) for c in cfg.observer.pitch_changes] == [(100, 80), (300, 90)]
    assert cfg.observer.speed_changes[0].speed_mps == 40.0
    assert cfg.target.recording is None and cfg.target.recording_start_s == 0.0
    # a dumped scenario (the truth file's JSON) holds every key, and validates again
    assert ScenarioConfig.model_validate_json(cfg.model_dump_json()) == cfg


SPEED = "target.speed_changes=[{start_s=1.0, "
OBSERVER_PITCH = "observer.pitch_changes=[{start_s="


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            SPEED + "speed_mps=10.0, acceleration_mps2=0.0}]",
            r"target\.speed_changes\.0\.acceleration_mps2: Input should be greater than 0 "
            r"\(got 0\.0\)",
        ),
        (
            SPEED + "speed_mps=10.0, acceleration_mps2=inf}]",
            r"target\.speed_changes\.0\.acceleration_mps2: Input should be a finite number",
        ),
        (
            SPEED + "speed_mps=10.0, acceleration_mps2=2000.0}]",
            r"acceleration_mps2: Input should be less than or equal to 1000",
        ),
        (
            SPEED + "speed_mps=-5.0, acceleration_mps2=1.0}]",
            r"target\.speed_changes\.0\.speed_mps: Input should be greater than or equal to 0",
        ),
        (
            SPEED + "speed_mps=nan, acceleration_mps2=1.0}]",
            r"target\.speed_changes\.0\.speed_mps: Input should be a finite number",
        ),
        (SPEED + "speed_mps=5.0, accel_mps2=1.0}]", r"speed_changes\.0\.accel_mps2: unknown key"),
        (SPEED + "speed_mps=5.0}]", r"speed_changes\.0\.acceleration_mps2: Field required"),
        (
            "target.speed_changes=[{start_s=700.0, speed_mps=5.0, acceleration_mps2=1.0}]",
            r"must start before run\.duration_s \(600\.0\): not so in target\.speed_changes",
        ),
        (
            "observer.speed_changes=[{start_s=10.0, speed_mps=50.0, acceleration_mps2=1.0},"
            " {start_s=20.0, speed_mps=30.0, acceleration_mps2=1.0}]",
            r"observer\.speed_changes: the one at 20\.0 s begins before the last ends \(30 s\)",
        ),
        (
            OBSERVER_PITCH + "10.0, pitch_deg=60.0, pitch_rate_dps=1.0},"
            " {start_s=20.0, pitch_deg=90.0, pitch_rate_dps=1.0}]",
            r"observer\.pitch_changes: the one at 20\.0 s begins before the last ends \(40 s\)",
        ),
        (
            OBSERVER_PITCH + "10.0, pitch_deg=190.0, pitch_rate_dps=1.0}]",
            r"observer\.pitch_changes\.0\.pitch_deg: Input should be less than or equal to 180",
        ),
        (
            OBSERVER_PITCH + "601.0, pitch_deg=80.0, pitch_rate_dps=1.0}]",
            r"not so in observer\.pitch_changes",
        ),
    ],
)
def test_speed_and_pitch_changes_are_validated(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario(SCENARIO7, [override])
    assert str(SCENARIO7) in str(info.value)


TINY = "1e-310"  # 90 deg / 1e-310 deg/s overflows: the ramp would end at infinity


@pytest.mark.parametrize(
    ("override", "key"),
    [
        (
            f"target.maneuver={{start_s=10.0, course_deg=300.0, turn_rate_dps={TINY}}}",
            "target.maneuver.turn_rate_dps",
        ),
        (
            "target.maneuvers=[{start_s=10.0, course_deg=240.0, turn_rate_dps=1.0}, "
            f"{{start_s=400.0, course_deg=200.0, turn_rate_dps={TINY}}}]",
            "target.maneuvers.1.turn_rate_dps",
        ),
        (
            f"target.pitch_changes=[{{start_s=10.0, pitch_deg=80.0, pitch_rate_dps={TINY}}}]",
            "target.pitch_changes.0.pitch_rate_dps",
        ),
        (
            f"target.speed_changes=[{{start_s=10.0, speed_mps=200.0, acceleration_mps2={TINY}}}]",
            "target.speed_changes.0.acceleration_mps2",
        ),
        (
            f"observer.maneuvers=[{{start_s=10.0, course_deg=0.0, turn_rate_dps={TINY}}}]",
            "observer.maneuvers.0.turn_rate_dps",
        ),
        (
            f"observer.pitch_changes=[{{start_s=10.0, pitch_deg=80.0, pitch_rate_dps={TINY}}}]",
            "observer.pitch_changes.0.pitch_rate_dps",
        ),
        (
            # not infinite, but 10 m/s at 1e-6 m/s^2 takes 1e7 s ... and 1e-7, 1e8 s: > a year
            "observer.speed_changes=[{start_s=10.0, speed_mps=40.0, acceleration_mps2=1e-7}]",
            "observer.speed_changes.0.acceleration_mps2",
        ),
    ],
)
def test_a_ramp_must_end_within_a_year_of_its_start(override: str, key: str) -> None:
    """A slower ramp would end at infinity (or past any run): its maneuver interval would be
    [start, inf], written as Infinity in the JSON; refused naming the key."""
    with pytest.raises(ConfigError, match=re.escape(key) + r" \(1e-[0-9]+\): the change of .* "
                       r"would take .* s, longer than 3\.1536e\+07 s \(a year\)"):  # fmt: skip
        load_scenario(SCENARIO7, [override])


def test_the_slowest_ramp_within_a_year_is_taken() -> None:
    cfg = load_scenario(
        SCENARIO7,
        ["observer.speed_changes=[{start_s=10.0, speed_mps=40.0, acceleration_mps2=1e-6}]"],
    )
    assert cfg.observer.speed_changes[0].acceleration_mps2 == 1e-6  # 1e7 s: within a year


_PLACEMENT_KEYS = {
    "initial_range_m",
    "initial_bearing_deg",
    "initial_elevation_deg",
    "velocity_noise_mps2",
}


def recorded(tmp_path: Path, target_extra: str) -> Path:
    """scenario2 in tmp_path/rec/ with its target's synthetic motion replaced by
    ``target_extra`` (its placement kept)."""
    text = (CONFIG_DIR / "scenario2.toml").read_text()
    head, rest = text.split("[target]\n", 1)
    target, tail = rest.split("\n[", 1)
    tail = tail.split("[sensor]", 1)[1]  # [target.maneuver] goes with the synthetic motion
    keep = [ln for ln in target.splitlines() if ln.split("=")[0].strip() in _PLACEMENT_KEYS]
    path = tmp_path / "rec" / "s.toml"
    path.parent.mkdir(exist_ok=True)
    body = "\n".join(keep)
    path.write_text(f"{head}[target]\n{body}\n{target_extra}\n\n[sensor]{tail}")
    return path


def test_a_recorded_target_validates_and_its_path_is_made_absolute(tmp_path: Path) -> None:
    cfg = load_scenario(recorded(tmp_path, 'recording = "logs/flight.tlog"'))
    t = cfg.target
    assert t.recording == str((tmp_path / "rec" / "logs" / "flight.tlog").resolve())
    assert (t.speed_mps, t.course_deg, t.maneuver, t.recording_system_id) == (None,) * 4
    assert (t.recording_start_s, t.recording_maneuver_window_s) == (0.0, 3.0)
    assert (t.recording_maneuver_turn_rate_dps, t.recording_maneuver_acceleration_mps2) == (1, 1)
    absolute = load_scenario(recorded(tmp_path, 'recording = "/x/y.tlog"'))
    assert absolute.target.recording == "/x/y.tlog"
    # an override's relative path is taken from the file's directory too
    path = recorded(tmp_path, 'recording = "a.tlog"')
    over = load_scenario(path, ['target.recording="b.tlog"'])
    assert over.target.recording == str((tmp_path / "rec" / "b.tlog").resolve())
    # a dumped scenario (the truth file's JSON) holds every key, and validates again
    assert ScenarioConfig.model_validate_json(cfg.model_dump_json()) == cfg


REC = 'recording = "f.tlog"\n'


@pytest.mark.parametrize(
    ("target_extra", "message"),
    [
        (
            REC + "speed_mps = 100.0\ncourse_deg = 3.0",
            r"target: Value error, target\.speed_mps, target\.course_deg: not used with "
            r"target\.recording",
        ),
        (REC + "pitch_deg = 80.0", r"target\.pitch_deg: not used with target\.recording"),
        (
            REC + "[[target.speed_changes]]\nstart_s = 1.0\nspeed_mps = 1.0\n"
            "acceleration_mps2 = 1.0",
            r"target\.speed_changes: not used with target\.recording",
        ),
        (
            "speed_mps = 100.0\ncourse_deg = 3.0\nrecording_start_s = 5.0",
            r"target\.recording_start_s: only used with target\.recording",
        ),
        (
            "speed_mps = 100.0\ncourse_deg = 3.0\nrecording_maneuver_window_s = 5.0",
            r"target\.recording_maneuver_window_s: only used with target\.recording",
        ),
        ("", r"target\.speed_mps, target\.course_deg: required \(unless target\.recording"),
        ("speed_mps = 100.0", r"target\.course_deg: required \(unless target\.recording"),
        ('recording = ""', r"target\.recording: String should have at least 1 character"),
        ('recording = "  "', r"target\.recording: Value error, must be a file's path"),
        ("recording = 5", r"target\.recording: Input should be a valid string"),
        (REC + "recording_system_id = 0", r"recording_system_id: Input should be greater than or"),
        (REC + "recording_system_id = 256", r"recording_system_id: Input should be less than or"),
        (REC + "recording_start_s = -1.0", r"recording_start_s: Input should be greater than or"),
        (REC + "recording_start_s = inf", r"recording_start_s: Input should be a finite number"),
        (
            REC + "recording_maneuver_turn_rate_dps = 0.0",
            r"target\.recording_maneuver_turn_rate_dps: Input should be greater than 0",
        ),
        (
            REC + "recording_maneuver_acceleration_mps2 = nan",
            r"target\.recording_maneuver_acceleration_mps2: Input should be a finite number",
        ),
        (
            REC + "recording_maneuver_window_s = 7200.0",
            r"target\.recording_maneuver_window_s: Input should be less than or equal to 3600",
        ),
        (REC + "recording_id = 1", r"target\.recording_id: unknown key"),
        (
            REC + "recording_maneuver_window_s = 1e-9",  # 1.8e11 window centres: a MemoryError
            r"target\.recording_maneuver_window_s: Input should be greater than or equal to 0\.5",
        ),
    ],
)
def test_recorded_target_keys_are_validated(
    tmp_path: Path, target_extra: str, message: str
) -> None:
    path = recorded(tmp_path, target_extra)
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_a_recorded_target_s_window_centres_are_capped(tmp_path: Path) -> None:
    """Its maneuvers are looked for every W/10 s: at most 1,000,000 centres (a memory bound)."""
    path = recorded(tmp_path, REC + "recording_maneuver_window_s = 0.5")
    assert load_scenario(path, ["run.duration_s=50000.0"]).run.duration_s == 50000.0
    with pytest.raises(ConfigError, match=(
        r"target\.recording_maneuver_window_s \(0\.5 s\) over run\.duration_s \(60000 s\): "
        r"more than 1,000,000 window centres \(one every W/10 s\); take a window of at least "
        r"0\.6 s"
    )):  # fmt: skip
        load_scenario(path, ["run.duration_s=60000.0"])
