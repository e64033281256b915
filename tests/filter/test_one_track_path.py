"""The one-track fast path and the stacked path compute the same filter, to rounding."""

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
from mavtrack.filter.ekf import predict, predict_relative, update
from mavtrack.filter.linalg import inverse_symmetric_3x3
from mavtrack.filter.models import observer_control, process_noise, transition_matrix
from tests.strategies import states

R = measurement_noise(10.0, np.radians(0.33), np.radians(0.33))


def rotation(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]]
    )


def covariance(seed: int) -> np.ndarray:
    a = np.random.default_rng(seed).normal(size=(6, 6)) * 30.0
    p: np.ndarray = a @ a.T + np.diag([100.0, 100.0, 25.0, 400.0, 400.0, 100.0])
    return p


@settings(max_examples=60, deadline=None)
@given(
    x=states(),
    seed=st.integers(0, 2**16),
    dt_s=st.floats(0.05, 20.0),
    weight=st.floats(0.0, 100.0),
    angle=st.floats(-0.02, 0.02),
    rotated=st.booleans(),
)
def test_one_track_equals_the_stack(
    x: np.ndarray, seed: int, dt_s: float, weight: float, angle: float, rotated: bool
) -> None:
    p = covariance(seed)
    d = np.array([20.0, -3.0, 0.5]) * dt_s
    rot = rotation(angle) if rotated else None
    # predict: the paper's F and Q without forming them, against predict(F, Q)
    xp1, pp1 = predict_relative(x, p, dt_s, weight, d)
    xps, pps = predict_relative(x[None], p[None], dt_s, np.array([weight]), d[None])
    f, q = transition_matrix(dt_s), weight * process_noise(dt_s, 1.0)
    xpr, ppr = predict(x, p, f, q, observer_control(d))
    for xp, pp in ((xp1, pp1), (xps[0], pps[0])):
        np.testing.assert_allclose(xp, xpr, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(pp, ppr, rtol=1e-10, atol=1e-9 * np.abs(ppr).max())
    assert np.array_equal(pp1, pp1.T)
    # update: one track against a stack of one, same inputs
    z = measure(xp1) + np.array([7.0, 0.003, -0.002])
    one = update(xp1, pp1, range_bearing_elevation(z, R, rot))
    many = update(
        xp1[None],
        pp1[None],
        range_bearing_elevation(z[None], R[None], None if rot is None else rot[None]),
    )
    np.testing.assert_allclose(one.x, many.x[0], rtol=1e-12, atol=1e-9)
    scale = np.abs(many.p[0]).max()
    np.testing.assert_allclose(one.p, many.p[0], rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(one.innovation, many.innovation[0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(one.innovation_cov, many.innovation_cov[0], rtol=1e-12)
    np.testing.assert_allclose(float(one.nis), float(many.nis[0]), rtol=1e-9, atol=1e-12)
    assert np.array_equal(one.p, one.p.T) and np.array_equal(many.p[0], many.p[0].T)


def test_cofactor_inverse_is_the_inverse() -> None:
    rng = np.random.default_rng(4)
    a = rng.normal(size=(50, 3, 3))
    s = a @ np.swapaxes(a, -1, -2) + np.diag([100.0, 1e-5, 1e-5])
    inv = inverse_symmetric_3x3(s)
    np.testing.assert_allclose(inv @ s, np.broadcast_to(np.eye(3), s.shape), atol=1e-9)
    np.testing.assert_allclose(inverse_symmetric_3x3(s[7]), inv[7], rtol=1e-15)


def test_step_decisions_and_window_equal_between_paths() -> None:
    """A run with a gate rejection and a declared maneuver gives the same flags both ways."""
    params = FilterParams(sigma_w_mps2=0.5)
    pf = PaperFilter(params)
    x = np.array([0.0, -400.0, 0.0, 0.0, 20_000.0, 0.0])
    one = pf.start(x, covariance(1))
    many = pf.start(x[None], covariance(1)[None])
    gated, declared = [], []
    rng = np.random.default_rng(2)
    truth = x.copy()
    for k in range(40):
        truth[3:] += truth[:3]
        if k >= 20:
            truth[:3] += np.array([30.0, 10.0, 0.0])  # a turn the filter does not model
        z = measure(truth) + rng.normal(size=3) * np.sqrt(np.diag(R))
        if k == 5:
            z = z + np.array([3000.0, 0.0, 0.0])  # an outlier
        d = np.array([20.0, 0.0, 0.0])
        prior1 = pf.predict(one, 1.0, d)
        priorm = pf.predict(many, 1.0, d[None])
        np.testing.assert_allclose(prior1.x, priorm.x[0], rtol=1e-12, atol=1e-8)
        np.testing.assert_allclose(prior1.p, priorm.p[0], rtol=1e-10, atol=1e-8)
        one, r1 = pf.update(prior1, range_bearing_elevation(z, R, rotation(0.001)))
        many, rm = pf.update(
            priorm, range_bearing_elevation(z[None], R[None], rotation(0.001)[None])
        )
        for a, b in zip(r1, rm, strict=True):
            assert np.shape(a) == np.shape(b)[1:]
            np.testing.assert_allclose(
                np.asarray(a, dtype=float), np.asarray(b[0], dtype=float), rtol=1e-9
            )
        np.testing.assert_allclose(one.x, many.x[0], rtol=1e-12, atol=1e-8)
        np.testing.assert_allclose(one.window.values, many.window.values[0], rtol=1e-9)
        assert int(one.window.filled) == int(many.window.filled[0])
        assert bool(one.maneuver) == bool(many.maneuver[0])
        gated.append(bool(r1.gated))
        declared.append(bool(r1.maneuver))
    assert int(one.window.filled) == params.window
    # the outlier, and the turn's first measurement, which also fires the window (gate open)
    assert [k for k, g in enumerate(gated) if g] == [5, 23]
    assert declared[23] and all(declared[24:])
