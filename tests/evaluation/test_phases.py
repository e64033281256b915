"""The phases' one rule for maneuver intervals (the simulator's and a caller's alike)."""

from __future__ import annotations

import numpy as np

from mavtrack.evaluation.phases import maneuver_phases, merged


def test_touching_maneuvers_are_one_and_a_change_to_the_value_held_is_none() -> None:
    assert merged(((5.0, 8.0), (2.0, 5.0), (4.0, 4.0))) == ((2.0, 8.0),)
    assert merged(((-3.0, 1.0), (9.0, 12.0)), end_s=9.0) == ((0.0, 1.0),)  # clipped, dropped
    assert merged(((8.0, 12.0),), end_s=10.0) == ((8.0, 12.0),)  # under way at the end
    t = np.arange(0.0, 10.0)
    phases = maneuver_phases(((2.0, 5.0), (5.0, 8.0), (4.0, 4.0)), t)
    assert set(phases) == {"maneuver_1", "after_1"}  # one maneuver, not an empty after_1
    assert phases["maneuver_1"].tolist() == [t_ >= 2 and t_ < 8 for t_ in t]


def test_the_bound_survives_a_velocity_reversed_within_a_step() -> None:
    """A hover's quantized velocity can reverse between two steps: the true transition is a
    half turn, finite (it was 0/0), and turns the velocity into its reverse."""
    from mavtrack.evaluation.crb import true_transition

    for v in (np.array([0.01, 0.0, 0.0]), np.array([0.0, 0.0, -0.02])):
        f = true_transition(v, -v, 1.0)
        assert np.isfinite(f).all()
        np.testing.assert_allclose(f[:3, :3] @ v, -v, atol=1e-15)


def test_the_course_of_a_target_at_rest_is_not_scored() -> None:
    """No horizontal speed, no course: its error is not a number (not 96 deg of arctan2(0, 0)),
    and a segment without any course to score leaves the total to speed and elevation."""
    from mavtrack.evaluation.convergence import errors, segment_convergence

    t = np.arange(6.0)
    true_v = np.zeros((1, 6, 3))
    true_v[0, :3] = [100.0, 0.0, 0.0]  # east at 100 m/s, then at rest
    est_v = true_v + np.array([0.0, 0.3, 0.0])  # 0.3 m/s off: within 1 m/s
    rel = np.tile([1000.0, 0.0, 0.0], (1, 6, 1))
    err = errors(est_v, rel, true_v, rel, min_course_speed_mps=19.1)
    assert np.isfinite(err.course_deg[0, :3]).all() and np.isnan(err.course_deg[0, 3:]).all()
    tol = {"course": 3.0, "speed": 1.0, "elevation": 0.33}
    at_rest = t >= 3
    conv = segment_convergence(err, tol, t, at_rest)
    assert conv["course"][0] == np.inf and conv["total"][0] == 3.0  # speed and elevation hold
