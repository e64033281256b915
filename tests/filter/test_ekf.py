from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtrack.filter import (
    FilterParams,
    PaperFilter,
    measure,
    measurement_noise,
    range_bearing_elevation,
)
from mavtrack.filter.ekf import predict, update
from mavtrack.filter.initiation import single_point, two_point
from mavtrack.filter.models import process_noise, transition_matrix
from tests.strategies import relative_positions_enu_m, states


def is_spd(p: np.ndarray) -> bool:
    if not np.all(np.isfinite(p)) or not np.allclose(p, p.T, rtol=0, atol=0):
        return False
    return bool(np.all(np.linalg.eigvalsh(p) > 0))


R_NOMINAL = measurement_noise(10.0, np.radians(0.33), np.radians(0.33))


def test_update_is_the_kalman_gain_formula() -> None:
    """G = P H^T (H P H^T + R)^-1, x = x + G nu, Joseph P; against a direct computation."""
    x = np.array([100.0, -50.0, 2.0, 4000.0, 3000.0, 500.0])
    p = np.diag([400.0, 400.0, 100.0, 900.0, 900.0, 400.0])
    z = measure(x) + np.array([12.0, 0.004, -0.002])
    up = update(x, p, range_bearing_elevation(z, R_NOMINAL))
    from mavtrack.filter.models import measurement_jacobian

    h = measurement_jacobian(x)
    s = h @ p @ h.T + R_NOMINAL
    g = p @ h.T @ np.linalg.inv(s)
    nu = z - measure(x)
    np.testing.assert_allclose(up.x, x + g @ nu, rtol=1e-10)
    i_gh = np.eye(6) - g @ h
    np.testing.assert_allclose(up.p, i_gh @ p @ i_gh.T + g @ R_NOMINAL @ g.T, rtol=1e-9, atol=1e-9)
    assert np.isclose(up.nis, nu @ np.linalg.solve(s, nu))
    # the update shrinks the uncertainty of what is measured
    assert np.trace(up.p[3:, 3:]) < np.trace(p[3:, 3:])


def test_predict_is_phi_p_phi_t_plus_q() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    p = a @ a.T + np.eye(6)
    x = rng.normal(size=6)
    f, q = transition_matrix(1.7), process_noise(1.7, 0.3)
    xp, pp = predict(x, p, f, q)
    np.testing.assert_allclose(xp, f @ x)
    np.testing.assert_allclose(pp, f @ p @ f.T + q, rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    x0=states(),
    dt_s=st.floats(0.01, 30.0),
    sigma_w=st.floats(0.0, 50.0),
    steps=st.integers(50, 400),
    seed=st.integers(0, 2**32 - 1),
)
def test_covariance_stays_symmetric_positive_definite(
    x0: np.ndarray, dt_s: float, sigma_w: float, steps: int, seed: int
) -> None:
    """Long runs with awkward geometry (close passes, steep elevations, long steps, bad truth)."""
    rng = np.random.default_rng(seed)
    pf = PaperFilter(FilterParams(sigma_w_mps2=sigma_w))
    z0 = measure(x0)
    x, p = single_point(range_bearing_elevation(z0, R_NOMINAL), 300.0)
    state = pf.start(x, p)
    truth = x0.copy()
    for _ in range(steps):
        truth[3:] += dt_s * truth[:3]
        truth[:3] += rng.normal(0, 20.0, 3)  # an erratic target the filter does not model
        if np.linalg.norm(truth[3:]) < 10.0:
            truth[3:] += 100.0
        z = measure(truth) + rng.normal(0, 1, 3) * np.sqrt(np.diag(R_NOMINAL))
        prior = pf.predict(state, dt_s, np.zeros(3))
        assert is_spd(prior.p), prior.p
        state, _ = pf.update(prior, range_bearing_elevation(z, R_NOMINAL))
        assert is_spd(state.p), state.p


@given(relative_positions_enu_m(), relative_positions_enu_m())
def test_initiations_give_spd_covariance(a: np.ndarray, b: np.ndarray) -> None:
    x, p = two_point(
        range_bearing_elevation(measure(np.r_[0, 0, 0, a]), R_NOMINAL),
        range_bearing_elevation(measure(np.r_[0, 0, 0, b]), R_NOMINAL),
        1.0,
        np.zeros(3),
    )
    assert is_spd(p)
    np.testing.assert_allclose(x[:3], b - a, atol=1e-6 * max(1.0, np.abs(b - a).max()))
    x, p = single_point(range_bearing_elevation(measure(np.r_[0, 0, 0, a]), R_NOMINAL), 300.0)
    assert is_spd(p)
    np.testing.assert_allclose(x[3:], a, atol=1e-6 * np.linalg.norm(a))


def test_two_point_adds_observer_motion() -> None:
    """The target's velocity is the relative one plus the observer's."""
    target0, target1 = np.array([0.0, 3000.0, 0.0]), np.array([400.0, 3000.0, 0.0])
    obs0, obs1 = np.zeros(3), np.array([20.0, 0.0, 0.0])
    z0, z1 = measure(np.r_[0, 0, 0, target0 - obs0]), measure(np.r_[0, 0, 0, target1 - obs1])
    x, _ = two_point(
        range_bearing_elevation(z0, R_NOMINAL),
        range_bearing_elevation(z1, R_NOMINAL),
        1.0,
        obs1 - obs0,
    )
    np.testing.assert_allclose(x[:3], [400.0, 0.0, 0.0], atol=1e-9)


def test_outlier_is_gated_and_counted_not_fused() -> None:
    params = FilterParams()
    pf = PaperFilter(params)
    x = np.array([0.0, -400.0, 0.0, 0.0, 20_000.0, 0.0])
    p = np.diag([1.0, 1.0, 1.0, 100.0, 100.0, 100.0])
    state = pf.start(x, p)
    z_true = measure(x + np.r_[0, 0, 0, 0, -400.0, 0])
    bad = z_true + np.array([5000.0, 0.0, 0.0])
    prior = pf.predict(state, 1.0, np.zeros(3))
    new, rep = pf.update(prior, range_bearing_elevation(bad, R_NOMINAL))
    assert bool(rep.gated) and not bool(rep.accepted)
    assert rep.nis > params.gate_nis
    np.testing.assert_allclose(new.x[3:], x[3:] + x[:3])  # the prediction, untouched by bad
    np.testing.assert_array_equal(new.x, prior.x)
    np.testing.assert_array_equal(new.p, prior.p)
    assert int(new.window.filled) == 1 and float(new.window.values[-1]) == float(rep.nis)
    _, rep2 = pf.update(prior, range_bearing_elevation(z_true, R_NOMINAL))
    assert bool(rep2.accepted) and not bool(rep2.gated)
