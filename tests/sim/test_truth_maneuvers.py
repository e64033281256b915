"""Several turns and pitch changes per mover, an observer that turns, and their config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtrack.config import ConfigError, load_scenario
from mavtrack.sim.scenario import observer_mover, target_mover, truth
from mavtrack.sim.truth import Mover, PitchChange, Turn, course_rad, fly, pitch_rad
from tests.conftest import CONFIG_DIR


def assert_integral_of_velocity(m: Mover, t_end: float, atol: float) -> None:
    t = np.linspace(0.0, t_end, int(t_end * 40) + 1)
    tr = fly(m, t)
    dt = np.diff(t)[:, None]
    integral = np.cumsum(0.5 * (tr.velocity_enu_mps[1:] + tr.velocity_enu_mps[:-1]) * dt, axis=0)
    np.testing.assert_allclose(tr.position_enu_m[1:] - tr.position_enu_m[0], integral, atol=atol)
    np.testing.assert_allclose(np.linalg.norm(tr.velocity_enu_mps, axis=1), m.speed_mps)
    np.testing.assert_allclose(tr.position_enu_m[0], m.position_enu_m, atol=1e-9)


def test_several_turns_in_sequence_each_the_shorter_way() -> None:
    m = Mover(
        (0.0, 0.0, 0.0),
        300.0,
        160.0,
        turns=(Turn(60.0, 240.0, 2.0), Turn(160.0, 160.0, 4.0), Turn(260.0, 230.0, 3.0)),
    )
    t = np.array([0.0, 80.0, 100.0, 170.0, 200.0, 270.0, 400.0])
    np.testing.assert_allclose(np.degrees(course_rad(m, t)), [160, 200, 240, 200, 160, 190, 230])
    assert m.maneuver_intervals_s() == ((60.0, 100.0), (160.0, 180.0), (260.0, 260.0 + 70 / 3))
    assert m.turn_interval_s() == (60.0, 260.0 + 70 / 3)
    assert_integral_of_velocity(m, 400.0, atol=0.05)


def test_pitch_changes_climb_and_descend_with_a_turn_among_them() -> None:
    m = Mover(
        (10.0, 20.0, 30.0),
        250.0,
        240.0,
        80.0,
        Turn(50.0, 300.0, 1.5),
        pitch_changes=(PitchChange(30.0, 100.0, 1.0), PitchChange(120.0, 90.0, 0.5)),
    )
    t = np.array([0.0, 40.0, 60.0, 130.0, 200.0])
    np.testing.assert_allclose(np.degrees(pitch_rad(m, t)), [80, 90, 100, 95, 90])
    vz = fly(m, t).velocity_enu_mps[:, 2]
    np.testing.assert_allclose(vz, 250.0 * np.cos(np.radians([80, 90, 100, 95, 90])), atol=1e-9)
    assert_integral_of_velocity(m, 200.0, atol=0.05)


@settings(max_examples=25, deadline=None)
@given(
    courses=st.lists(st.floats(0, 360), min_size=1, max_size=4),
    pitches=st.lists(st.floats(45, 135), min_size=0, max_size=3),
    rate=st.floats(3.0, 8.0),
)
def test_any_sequence_integrates_its_velocity(
    courses: list[float], pitches: list[float], rate: float
) -> None:
    # each maneuver starts 70 s after the last: at >= 3 deg/s none overlaps the next
    turns = tuple(Turn(10.0 + 70.0 * i, c, rate) for i, c in enumerate(courses))
    changes = tuple(PitchChange(5.0 + 70.0 * i, p, rate) for i, p in enumerate(pitches))
    m = Mover((0.0, 0.0, 0.0), 200.0, 90.0, 90.0, turns=turns, pitch_changes=changes)
    assert_integral_of_velocity(m, 300.0, atol=0.05)


def test_overlapping_turns_are_refused() -> None:
    with pytest.raises(ValueError, match="begins before the previous one ends"):
        Mover((0.0, 0.0, 0.0), 100.0, 0.0, turns=(Turn(10.0, 90.0, 1.0), Turn(50.0, 0.0, 1.0)))


def test_config_refuses_overlapping_maneuvers(tmp_path: Path) -> None:
    text = (CONFIG_DIR / "scenario4_weave.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("start_s = 160.0", "start_s = 90.0", 1))
    with pytest.raises(ConfigError, match=r"target turns: the one at 90\.0 s begins before"):
        load_scenario(bad)


def test_the_observer_turns_and_the_weave_has_its_five_turns() -> None:
    cfg = load_scenario(CONFIG_DIR / "scenario6_observer_turn.toml")
    assert target_mover(cfg).turn_interval_s() is None
    own = observer_mover(cfg)
    assert len(own.turns) == 2
    v = truth(cfg).observer.velocity_enu_mps
    course = np.mod(np.degrees(np.arctan2(v[:, 0], v[:, 1])), 360.0)
    np.testing.assert_allclose(course[[0, 300, 600]], [90.0, 260.0, 100.0], atol=1e-9)
    weave = load_scenario(CONFIG_DIR / "scenario4_weave.toml")
    assert len(target_mover(weave).maneuver_intervals_s()) == 5
    climb = truth(load_scenario(CONFIG_DIR / "scenario3_climb.toml"))
    rel = climb.relative_enu_m
    elevation = np.degrees(np.arctan2(rel[:, 2], np.hypot(rel[:, 0], rel[:, 1])))
    assert elevation.max() > 15.0  # elevation matters
