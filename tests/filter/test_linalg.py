"""The shared kernels: each one-track path equals the stacked path and a direct formula."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtrack.filter.linalg import (
    inverse_symmetric_3x3,
    inverse_symmetric_3x3_one,
    log_det_spd,
    mahalanobis_sq,
    moments,
    quadratic_form_3,
    symmetrize,
)


def spd(
    rng: np.random.Generator, n: int, shape: tuple[int, ...] = ()
) -> tuple[np.ndarray, np.ndarray]:
    """Random symmetric positive definite matrices ``D C D`` as an innovation covariance is:
    C a correlation-like matrix (eigenvalues 0.1 to 10), D scales spread over seven decades
    (metres in range, radians in the angles). Returns (matrices, D's diagonals)."""
    q, _ = np.linalg.qr(rng.normal(size=(*shape, n, n)))
    eig = 10.0 ** rng.uniform(-1.0, 1.0, size=(*shape, n))
    c = (q * eig[..., None, :]) @ np.swapaxes(q, -1, -2)
    d = 10.0 ** rng.uniform(-4.0, 3.0, size=(*shape, n))
    m: np.ndarray = symmetrize(c * d[..., :, None] * d[..., None, :])
    return m, d


def upper(s: np.ndarray) -> tuple[float, float, float, float, float, float]:
    return (s[0, 0], s[0, 1], s[0, 2], s[1, 1], s[1, 2], s[2, 2])


def full(t: tuple[float, float, float, float, float, float]) -> np.ndarray:
    a, b, c, d, e, f = t
    return np.array([[a, b, c], [b, d, e], [c, e, f]])


def exact_inverse(s: np.ndarray) -> np.ndarray:
    """S^-1 in exact rational arithmetic from S's float entries, rounded once at the end."""
    a = [[Fraction(float(v)) for v in row] for row in s]

    def cofactor(i: int, j: int) -> Fraction:
        r = [k for k in range(3) if k != i]
        c = [k for k in range(3) if k != j]
        sign = 1 if (i + j) % 2 == 0 else -1
        return sign * (a[r[0]][c[0]] * a[r[1]][c[1]] - a[r[0]][c[1]] * a[r[1]][c[0]])

    det = sum(a[0][j] * cofactor(0, j) for j in range(3))
    return np.array([[float(cofactor(j, i) / det) for j in range(3)] for i in range(3)])


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_one_track_inverse_equals_the_stack_and_numpys(seed: int) -> None:
    rng = np.random.default_rng(seed)
    s, d = spd(rng, 3, (8,))
    stacked = inverse_symmetric_3x3(s)
    for i in range(8):
        one = full(inverse_symmetric_3x3_one(*upper(s[i])))
        # the same cofactor arithmetic: equal to the last bit, and to one matrix alone
        np.testing.assert_array_equal(one, stacked[i])
        np.testing.assert_array_equal(inverse_symmetric_3x3(s[i]), stacked[i])
        assert np.array_equal(one, one.T)  # exactly symmetric
        # and the inverse, compared in the scaled frame D S^-1 D = C^-1 (cond(C) <= 100):
        # against the exact inverse of S, and numpy's of the well-scaled C (numpy's own of the
        # badly scaled S is the less accurate of the two, by its pivoting)
        c = s[i] / d[i][:, None] / d[i]
        cond = np.linalg.cond(c)
        scaled = d[i][:, None] * one * d[i]
        exact = d[i][:, None] * exact_inverse(s[i]) * d[i]
        np.testing.assert_allclose(scaled, exact, rtol=0, atol=1e-14 * cond * np.abs(exact).max())
        np.testing.assert_allclose(scaled, np.linalg.inv(c), rtol=0, atol=1e-13 * cond**2)


def test_inverse_of_a_known_matrix() -> None:
    s = np.array([[4.0, 2.0, 0.0], [2.0, 5.0, 1.0], [0.0, 1.0, 3.0]])  # det 4*14 - 2*6 = 44
    expected = np.array([[14.0, -6.0, 2.0], [-6.0, 12.0, -4.0], [2.0, -4.0, 16.0]]) / 44.0
    np.testing.assert_allclose(full(inverse_symmetric_3x3_one(*upper(s))), expected, rtol=1e-15)
    np.testing.assert_allclose(inverse_symmetric_3x3(s), expected, rtol=1e-15)
    # well-scaled matrices: numpy's inverse directly
    rng = np.random.default_rng(11)
    a = rng.normal(size=(50, 3, 3))
    many = a @ np.swapaxes(a, -1, -2) + np.eye(3)
    np.testing.assert_allclose(inverse_symmetric_3x3(many), np.linalg.inv(many), rtol=1e-10,
                               atol=1e-12)  # fmt: skip


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_quadratic_form_and_mahalanobis_equal_a_solve(seed: int) -> None:
    rng = np.random.default_rng(seed)
    s, _ = spd(rng, 3, (5,))
    nu = rng.normal(size=(5, 3)) * np.sqrt(np.diagonal(s, axis1=-2, axis2=-1))
    reference = np.einsum("...i,...i->...", nu, np.linalg.solve(s, nu[..., None])[..., 0])
    stacked = mahalanobis_sq(nu, s)
    np.testing.assert_allclose(stacked, reference, rtol=1e-8)
    for i in range(5):
        one = quadratic_form_3(inverse_symmetric_3x3_one(*upper(s[i])), *nu[i].tolist())
        np.testing.assert_allclose(one, reference[i], rtol=1e-8)
        np.testing.assert_allclose(one, stacked[i], rtol=1e-12)


def test_log_det_of_spd_matrices() -> None:
    rng = np.random.default_rng(7)
    s, _ = spd(rng, 3, (4,))
    np.testing.assert_allclose(log_det_spd(s), np.log(np.linalg.det(s)), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(log_det_spd(np.diag([2.0, 3.0, 5.0])), np.log(30.0), rtol=1e-15)


def direct_moments(w: np.ndarray, xs: np.ndarray, ps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sum w x_i and sum w (P_i + (x_i - x)(x_i - x)^T), component by component."""
    x = sum(wi * xi for wi, xi in zip(w, xs, strict=True))
    p = sum(wi * (pi + np.outer(xi - x, xi - x)) for wi, xi, pi in zip(w, xs, ps, strict=True))
    return np.asarray(x), np.asarray(p)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 4))
def test_one_mixture_moments_equal_the_stack_and_the_formula(seed: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    n_stack = 3
    w = rng.dirichlet(np.ones(m), size=n_stack)
    xs = rng.normal(size=(n_stack, m, 6)) * np.array([100.0, 100, 10, 1e4, 1e4, 1e3])
    ps, _ = spd(rng, 6, (n_stack, m))
    x_stack, p_stack = moments(w, xs, ps)
    assert x_stack.shape == (n_stack, 6) and p_stack.shape == (n_stack, 6, 6)
    for i in range(n_stack):
        x_one, p_one = moments(w[i], xs[i], ps[i])
        x_ref, p_ref = direct_moments(w[i], xs[i], ps[i])
        scale_x = np.abs(xs[i]).max()
        scale_p = np.abs(p_ref).max()
        for x, p in ((x_one, p_one), (x_stack[i], p_stack[i])):
            np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-13 * scale_x)
            np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-12 * scale_p)
            assert np.array_equal(p, p.T)
        np.testing.assert_allclose(x_one, x_stack[i], rtol=0, atol=1e-13 * scale_x)
        np.testing.assert_allclose(p_one, p_stack[i], rtol=0, atol=1e-12 * scale_p)


def test_moments_of_one_component_and_of_a_nested_stack() -> None:
    """One component is itself; a stack of stacks (runs, target modes, components) as the IMM's
    mixing uses it is each mixture on its own."""
    rng = np.random.default_rng(3)
    x1, p1 = rng.normal(size=(1, 6)), spd(rng, 6, (1,))[0]
    x, p = moments(np.array([1.0]), x1, p1)
    np.testing.assert_array_equal(x, x1[0])
    np.testing.assert_allclose(p, p1[0], rtol=1e-15)
    w = rng.dirichlet(np.ones(3), size=(2, 3))  # (runs, j, i)
    xs, ps = rng.normal(size=(2, 3, 3, 6)), spd(rng, 6, (2, 3, 3))[0]
    xn, pn = moments(w, xs, ps)
    for a in range(2):
        for j in range(3):
            x_ref, p_ref = direct_moments(w[a, j], xs[a, j], ps[a, j])
            np.testing.assert_allclose(xn[a, j], x_ref, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(pn[a, j], p_ref, rtol=1e-10, atol=1e-10)


def test_symmetrize() -> None:
    a = np.arange(9.0).reshape(3, 3)
    s = symmetrize(a)
    np.testing.assert_array_equal(s, s.T)
    np.testing.assert_array_equal(s, (a + a.T) / 2)
    stack = np.stack([a, 2 * a])
    np.testing.assert_array_equal(symmetrize(stack)[1], symmetrize(2 * a))
