"""The IMM: its turning model, its Markov chain, mixing, and what it reduces to."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig, load_scenario
from mavtrack.filter import (
    FilterParams,
    Imm,
    ImmParams,
    ImmState,
    Measurement,
    PaperFilter,
    range_bearing_elevation,
    run,
    transition_matrix,
)
from mavtrack.filter.initiation import two_point
from mavtrack.filter.linalg import moments
from mavtrack.filter.turn import turn_transition
from mavtrack.scenario_runs import measurement_covariances
from mavtrack.sim.scenario import MonteCarloData, monte_carlo
from mavtrack.sim.truth import Array
from tests.conftest import CONFIG_DIR


def test_turn_transition_is_the_exact_integral_and_cv_at_zero_rate() -> None:
    np.testing.assert_array_equal(turn_transition(1.5, 0.0), transition_matrix(1.5))
    np.testing.assert_allclose(turn_transition(1.5, 1e-9), transition_matrix(1.5), atol=1e-8)
    w, dt = np.radians(3.0), 2.0
    f = turn_transition(dt, w)
    v0 = np.array([0.0, 400.0, 5.0])  # north, climbing slowly
    x = f @ np.concatenate([v0, np.zeros(3)])
    # clockwise: the course grows from 0 to 6 deg, speed and climb held
    assert np.isclose(np.degrees(np.arctan2(x[0], x[1])), 6.0)
    assert np.isclose(np.hypot(x[0], x[1]), 400.0) and x[2] == 5.0
    u = np.linspace(0.0, dt, 20001)
    course = w * u
    integral = [np.trapezoid(400.0 * np.sin(course), u), np.trapezoid(400.0 * np.cos(course), u)]
    np.testing.assert_allclose(x[3:5], integral, rtol=1e-8)
    assert np.isclose(x[5], 10.0)


def test_switching_matrix_and_stationary_probabilities() -> None:
    p = ImmParams()
    pi = p.switching(1.0)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0)
    # leave the straight mode at 1/120 per s, evenly to the turns; a turn at 1/30 per s
    assert np.isclose(pi[0, 0], np.exp(-1 / 120), atol=1e-4)
    assert np.isclose(pi[1, 1], np.exp(-1 / 30), atol=2e-4)
    assert np.isclose(pi[0, 1], pi[0, 2])
    np.testing.assert_allclose(p.stationary @ p.switching(7.3), p.stationary, atol=1e-12)
    np.testing.assert_allclose(p.switching(0.5) @ p.switching(0.5), pi, atol=1e-12)
    np.testing.assert_allclose(p.turn_rates_rps, np.radians([0.0, 3.0, -3.0]))
    with pytest.raises(ValueError, match="sojourn_turn_s"):
        ImmParams(sojourn_turn_s=0.0)
    with pytest.raises(ValueError, match="turn_sigma_w_mps2"):
        ImmParams(turn_sigma_w_mps2=-1.0)


def test_moments_of_a_two_component_mixture() -> None:
    xs = np.array([[0.0, 0.0], [2.0, 0.0]])
    ps = np.array([np.eye(2), 3.0 * np.eye(2)])
    x, p = moments(np.array([0.75, 0.25]), xs, ps)
    np.testing.assert_allclose(x, [0.5, 0.0])
    # sum w (P_i + d d^T): 0.75 (1 + 0.25) + 0.25 (3 + 2.25) in x; 0.75 + 0.75 in y
    np.testing.assert_allclose(p, np.diag([0.9375 + 1.3125, 1.5]))


def mixed_start(state: ImmState, pi: Array) -> tuple[Array, Array, Array]:
    """Steps 1-2 written out for one track: c, and each mode's mixed x0_j and P0_j."""
    mu = state.mode_probabilities
    c = mu @ pi
    w = mu[:, None] * pi / c[None, :]  # w[i, j] = mu_i|j
    x0 = w.T @ state.mode_x
    p0 = np.zeros_like(state.mode_p)
    for j in range(mu.size):
        for i in range(mu.size):
            d = state.mode_x[i] - x0[j]
            p0[j] += w[i, j] * (state.mode_p[i] + np.outer(d, d))
    return c, x0, p0


@pytest.mark.parametrize("stacked", [False, True])
def test_mixing_weights_follow_the_chain(stacked: bool) -> None:
    """The prior's probabilities are c = mu Pi and each mode predicts from its mixed start."""
    params = ImmParams()
    imm = Imm(params)
    mu = np.array([0.7, 0.2, 0.1])
    xs = np.stack([np.full(6, float(i)) for i in range(3)])
    ps = np.stack([np.eye(6) * (i + 1.0) for i in range(3)])
    one = imm.start(np.zeros(6), np.eye(6))._replace(mode_x=xs, mode_p=ps, mode_probabilities=mu)
    pi = params.switching(1.0)
    c, x0, p0 = mixed_start(one, pi)
    np.testing.assert_allclose(c, mu @ pi)
    w = mu[:, None] * pi / c[None, :]
    np.testing.assert_allclose(x0[:, 0], w.T @ np.arange(3.0))
    disp = np.array([5.0, -2.0, 1.0])
    if stacked:
        many = imm.start(np.zeros((1, 6)), np.eye(6)[None])
        state = many._replace(mode_x=xs[None], mode_p=ps[None], mode_probabilities=mu[None])
        prior = imm.predict(state, 1.0, disp[None])
    else:
        prior = imm.predict(one, 1.0, disp)
    f, q = params.transitions(1.0)
    lead = (0,) if stacked else ()
    np.testing.assert_allclose(prior.mode_probabilities[lead], c, rtol=1e-12)
    for j in range(3):
        np.testing.assert_allclose(
            prior.mode_x[lead][j], f[j] @ x0[j] - np.r_[0, 0, 0, 5.0, -2.0, 1.0], atol=1e-12
        )
        np.testing.assert_allclose(prior.mode_p[lead][j], f[j] @ p0[j] @ f[j].T + q[j],
                                   rtol=1e-12, atol=1e-12)  # fmt: skip
    # the prior's estimate is the predicted modes' combination
    x, p = moments(c, prior.mode_x[lead], prior.mode_p[lead])
    np.testing.assert_allclose(prior.x[lead], x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(prior.p[lead], p, rtol=1e-12, atol=1e-12)


def _data(cfg: ScenarioConfig, runs: int, duration_s: float) -> tuple[MonteCarloData, Array]:
    cfg = cfg.model_copy(update={"run": cfg.run.model_copy(update={"duration_s": duration_s})})
    d = monte_carlo(cfg, runs, 3)
    return d, measurement_covariances(d)


def _m(d: MonteCarloData, r: Array, k: int, i: int | None = None) -> Measurement:
    """Step k's measurement, of run i or (i None) of every run."""
    if i is None:
        return range_bearing_elevation(d.z[:, k], r[:, k])
    return range_bearing_elevation(d.z[i, k], r[i, k])


def test_without_turning_modes_it_is_the_papers_filter(scenario1: ScenarioConfig) -> None:
    """Turns never entered (and left at once): the IMM is the paper's EKF without Q inflation."""
    d, r = _data(scenario1, 4, 200.0)
    base = FilterParams(fudge_factor=1.0)
    paper = run(PaperFilter(base), d.times_s, d.z, r, d.observer_enu_m)
    off = ImmParams(base=base, sojourn_cv_s=1e15, sojourn_turn_s=1e-6)
    imm = run(Imm(off), d.times_s, d.z, r, d.observer_enu_m)
    np.testing.assert_allclose(imm.x[:, 1:], paper.x[:, 1:], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(imm.nis[:, 2:], paper.nis[:, 2:], rtol=1e-7)
    assert paper.p is not None and imm.p is not None
    np.testing.assert_allclose(imm.p[:, 1:], paper.p[:, 1:], rtol=1e-6, atol=1e-9)


def test_one_track_equals_the_stack_and_probabilities_follow_the_turn(
    scenario2: ScenarioConfig,
) -> None:
    """Clockwise turn from 300 s to 342 s: the right-turn mode takes over, then CV again."""
    d, r = _data(scenario2, 3, 380.0)
    params = ImmParams()
    imm = Imm(params)
    out = run(imm, d.times_s, d.z, r, d.observer_enu_m)
    mu = out.mode_probabilities
    assert out.mode_names == ("cv", "right", "left")
    np.testing.assert_allclose(mu[:, 1:].sum(axis=-1), 1.0)
    assert np.all((mu[:, 1:] >= 0) & (mu[:, 1:] <= 1))
    t = d.times_s
    assert np.all(mu[:, (t > 100) & (t < 300), 0].mean(axis=1) > 0.9)
    in_turn = (t > 315) & (t < 340)
    assert np.all(mu[:, in_turn, 1].mean(axis=1) > 0.8)  # right: clockwise
    assert np.all(out.maneuver[:, in_turn].mean(axis=1) > 0.8)
    assert np.all(mu[:, t > 370, 0].mean(axis=1) > 0.8)

    # run 1 alone, one measurement at a time, gives the stack's numbers
    i = 1
    x, p = two_point(
        _m(d, r, 0, i), _m(d, r, 1, i), 1.0, d.observer_enu_m[i, 1] - d.observer_enu_m[i, 0]
    )
    state = imm.start(x, p)
    for k in range(2, t.size):
        disp = d.observer_enu_m[i, k] - d.observer_enu_m[i, k - 1]
        m = range_bearing_elevation(d.z[i, k], r[i, k], np.eye(3))
        state, rep = imm.update(imm.predict(state, 1.0, disp), m)
        assert rep.mode_probabilities.shape == (3,)
    np.testing.assert_allclose(state.x, out.x[i, -1], rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(state.mode_probabilities, mu[i, -1], atol=1e-8)
    np.linalg.cholesky(state.p)


def test_an_outlier_is_gated_and_leaves_the_prediction(scenario2: ScenarioConfig) -> None:
    d, r = _data(scenario2, 1, 60.0)
    params = ImmParams()
    imm = Imm(params)
    x, p = two_point(_m(d, r, 0, 0), _m(d, r, 1, 0), 1.0, d.observer_enu_m[0, 1])
    state = imm.start(x, p)
    for k in range(2, 40):
        disp = d.observer_enu_m[0, k] - d.observer_enu_m[0, k - 1]
        state, _ = imm.update(imm.predict(state, 1.0, disp), _m(d, r, k, 0))
    bad = d.z[0, 40] + np.array([500.0, 0.0, 0.0])  # 50 sigma in range
    disp = d.observer_enu_m[0, 40] - d.observer_enu_m[0, 39]
    prior = imm.predict(state, 1.0, disp)
    after, rep = imm.update(prior, range_bearing_elevation(bad, r[0, 40]))
    assert rep.gated and not rep.accepted and rep.nis > params.base.gate_nis
    np.testing.assert_allclose(
        rep.mode_probabilities, state.mode_probabilities @ params.switching(1)
    )
    # each mode is left at its own prediction from its mixed start
    _, x0, p0 = mixed_start(state, params.switching(1.0))
    f, q = params.transitions(1.0)
    for j in range(3):
        np.testing.assert_allclose(after.mode_x[j], f[j] @ x0[j] - np.r_[0, 0, 0, disp])
    # no Q inflation: each mode's prior is F P0 F^T + its own nominal Q (no fudge factor, even
    # with the window fired), and the gated posterior is the prior, the mixed prediction
    for j in range(3):
        np.testing.assert_allclose(prior.mode_p[j], f[j] @ p0[j] @ f[j].T + q[j], rtol=1e-9)
    np.testing.assert_array_equal(after.x, prior.x)
    np.testing.assert_array_equal(after.p, prior.p)
    x_mix, p_mix = moments(prior.mode_probabilities, prior.mode_x, prior.mode_p)
    np.testing.assert_allclose(prior.x, x_mix, rtol=1e-12)
    np.testing.assert_allclose(prior.p, p_mix, rtol=1e-12)
    opened = imm.predict(state._replace(gate_open=np.array(True)), 1.0, disp)
    np.testing.assert_array_equal(opened.mode_p, prior.mode_p)
    # the combined prediction moved by the velocity, not towards the outlier
    assert np.linalg.norm(after.x[3:] - (state.x[3:] + state.x[:3] - disp)) < 50.0


def test_coasting_prediction_is_the_step_without_the_update(scenario2: ScenarioConfig) -> None:
    d, r = _data(scenario2, 2, 30.0)
    imm = Imm(ImmParams())
    x, p = two_point(_m(d, r, 0), _m(d, r, 1), 1.0, d.observer_enu_m[:, 1])
    state = imm.start(x, p)
    for k in range(2, 20):
        disp = d.observer_enu_m[:, k] - d.observer_enu_m[:, k - 1]
        state, _ = imm.update(imm.predict(state, 1.0, disp), _m(d, r, k))
    disp = d.observer_enu_m[:, 22] - d.observer_enu_m[:, 19]
    prior = imm.predict(state, 3.0, disp)
    x_pred, p_pred = prior.x, prior.p
    # an outlier is gated: the step's estimate is then exactly the coasting prediction
    bad = d.z[:, 22] + np.array([1000.0, 0.0, 0.0])
    gated, rep = imm.update(prior, range_bearing_elevation(bad, r[:, 22]))
    assert rep.gated.all()
    np.testing.assert_allclose(gated.x, x_pred, rtol=1e-12)
    np.testing.assert_allclose(gated.p, p_pred, rtol=1e-12)
    # mostly straight: close to the CV prediction, with the turns' spread on top
    np.testing.assert_allclose(x_pred[:, 3:], state.x[:, 3:] + 3.0 * state.x[:, :3] - disp, atol=30)
    assert np.all(
        np.trace(p_pred[:, :3, :3], axis1=1, axis2=2)
        > np.trace(state.p[:, :3, :3], axis1=1, axis2=2)
    )


def test_the_mode_set_is_configurable_and_checked() -> None:
    four = ImmParams(modes=("cv", "right", "left", "maneuver"))
    assert four.n_modes == 4
    np.testing.assert_allclose(four.turn_rates_rps, np.radians([0.0, 3.0, -3.0, 0.0]))
    np.testing.assert_allclose(four.sigmas_w_mps2, [0.1, 1.0, 1.0, 10.0])
    np.testing.assert_allclose(four.stationary, np.array([120.0, 30, 30, 30]) / 210)
    np.testing.assert_allclose(four.switching(1.0).sum(axis=1), 1.0)
    np.testing.assert_allclose(four.stationary @ four.switching(3.0), four.stationary, atol=1e-12)
    two = ImmParams(modes=("cv", "maneuver"))  # the classic two-model IMM
    f, q = two.transitions(1.0)
    np.testing.assert_array_equal(f[1], transition_matrix(1.0))
    np.testing.assert_allclose(q[1], q[0] * (10.0 / 0.1) ** 2)
    for bad in (("right", "cv"), ("cv",), ("cv", "left", "left"), ("cv", "up")):
        with pytest.raises(ValueError, match="modes must be 'cv' then"):
            ImmParams(modes=bad)


def test_the_maneuver_mode_follows_a_push_over_no_turning_mode_models() -> None:
    """Climb at 10 deg pushed over into a 10 deg dive at 200 s (1 deg/s, 4.4 m/s^2 down): the
    horizontal turning modes cannot follow it; the any-direction maneuver mode can."""
    cfg = load_scenario(CONFIG_DIR / "scenario3_climb.toml", ["run.duration_s=430"])
    d = monte_carlo(cfg, 5, 1)
    r = measurement_covariances(d)
    t = d.times_s
    three = cfg.filter.imm_params()
    four = replace(three, modes=(*three.modes, "maneuver"))
    vz_rmse, mu = {}, {}
    for p in (three, four):
        out = run(Imm(p), t, d.z, r, d.observer_enu_m)
        err = out.x[..., 2] - d.target_vel_enu_mps[..., 2]
        vz_rmse[p.n_modes] = float(np.sqrt(np.mean(err[:, (t >= 225) & (t < 300)] ** 2)))
        mu[p.n_modes] = out.mode_probabilities
    assert vz_rmse[4] < 0.5 * vz_rmse[3]
    push_over = (t >= 200) & (t < 225)
    mean = mu[4][:, push_over].mean(axis=(0, 1))
    assert mean[3] > mean[1] + mean[2]  # maneuver rather than a turn
    assert mu[4][:, (t > 50) & (t < 190), 3].mean() < 0.05  # and not on the straight climb


def test_the_one_track_path_is_the_stack_with_a_sensor_rotation_and_four_modes() -> None:
    """The IMM's one-track path (a loop over the modes) against its stacked cycle: a sensor
    frame turned from the state's (as the service has it, 30 km from the frame's origin), every
    mode, a gated outlier."""
    from mavtrack.geodesy import enu_rotation

    rng = np.random.default_rng(0)
    params = ImmParams(modes=("cv", "right", "left", "maneuver"))
    imm = Imm(params)
    x = np.array([100.0, -380.0, 5.0, 2000.0, 30000.0, 500.0])
    p0 = np.diag([100.0, 100.0, 100.0, 1e4, 1e4, 1e4])
    rotation = enu_rotation(-35.2, 149.4) @ enu_rotation(-35.36, 149.16).T
    one, stack = imm.start(x, p0), imm.start(x[None], p0[None])
    r = np.diag([100.0, 0.005**2, 0.005**2])
    gated = []
    for k in range(60):
        x[3:] += x[:3]
        e, n, u = rotation @ x[3:]
        z = np.array([math.hypot(e, n, u), math.atan2(e, n), math.atan2(u, math.hypot(e, n))])
        z += rng.normal(0.0, [10.0, 0.005, 0.005])
        if k == 40:
            z[0] += 5000.0  # an outlier: gated by both
        d = np.zeros(3)
        one_prior, stack_prior = imm.predict(one, 1.0, d), imm.predict(stack, 1.0, d[None])
        np.testing.assert_allclose(one_prior.x, stack_prior.x[0], rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(one_prior.mode_p, stack_prior.mode_p[0], rtol=1e-10, atol=1e-8)
        one, rep = imm.update(one_prior, range_bearing_elevation(z, r, rotation))
        stack, srep = imm.update(
            stack_prior, range_bearing_elevation(z[None], r[None], rotation[None])
        )
        assert rep.mode_probabilities.shape == (4,) and bool(rep.gated) == bool(srep.gated[0])
        assert srep.mode_probabilities.shape == (1, 4)
        for name in ("statistic", "test_ratio", "accepted", "maneuver", "structure_changed"):
            np.testing.assert_allclose(
                np.asarray(getattr(rep, name), dtype=float),
                np.asarray(getattr(srep, name)[0], dtype=float),
                rtol=1e-9,
            )
        gated.append(bool(rep.gated))
        np.testing.assert_allclose(one.x, stack.x[0], rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(one.p, stack.p[0], rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(one.mode_probabilities, stack.mode_probabilities[0], atol=1e-12)
        assert float(rep.nis) == pytest.approx(float(srep.nis[0]), rel=1e-10)
    assert gated[40] and sum(gated) == 1
