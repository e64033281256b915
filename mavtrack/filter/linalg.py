"""The numerical kernels every estimator shares, each written once.

Each works on one matrix or on a stack (``...`` leading axes). Where numpy's per-call overhead
(about a microsecond) would be most of a one-track step, there is a one-track path in plain
floats beside the stacked one; the two compute the same arithmetic and are tested equal
(tests/filter/test_linalg.py).
"""

from __future__ import annotations

import math

import numpy as np

from .models import Array


def symmetrize(p: Array) -> Array:
    """(P + P^T) / 2: removes the asymmetry that rounding leaves."""
    sym: Array = 0.5 * (p + np.swapaxes(p, -1, -2))
    return sym


def inverse_symmetric_3x3(s: Array) -> Array:
    """S^-1 of a symmetric 3x3 matrix (or a stack (..., 3, 3)) by its cofactors.

    The adjugate over the determinant, from S's upper triangle: exactly symmetric, and on a
    stack of a thousand about ten times faster than ``np.linalg.solve``, which loops a LAPACK
    call per matrix. S = H P H^T + R is positive definite, so the determinant is positive.
    """
    a, b, c = s[..., 0, 0], s[..., 0, 1], s[..., 0, 2]
    d, e, f = s[..., 1, 1], s[..., 1, 2], s[..., 2, 2]
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    inv_det = 1.0 / (a * c00 + b * c01 + c * c02)
    cof = np.stack([c00, c01, c02, c01, c11, c12, c02, c12, c22], axis=-1)
    out: Array = cof.reshape((*s.shape[:-2], 3, 3)) * np.asarray(inv_det)[..., None, None]
    return out


Sym3 = tuple[float, float, float, float, float, float]  # a, b, c, d, e, f: [[a b c][b d e][c e f]]


def inverse_symmetric_3x3_one(a: float, b: float, c: float, d: float, e: float, f: float) -> Sym3:
    """:func:`inverse_symmetric_3x3` of one matrix given by its upper triangle, in floats."""
    i00, i01, i02 = d * f - e * e, c * e - b * f, b * e - c * d
    i11, i12, i22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * i00 + b * i01 + c * i02
    inv_det = 1.0 / det if det != 0.0 else math.copysign(math.inf, det)  # numpy's 1/0: inf
    return (
        i00 * inv_det,
        i01 * inv_det,
        i02 * inv_det,
        i11 * inv_det,
        i12 * inv_det,
        i22 * inv_det,
    )


def quadratic_form_3(inv: Sym3, v0: float, v1: float, v2: float) -> float:
    """v^T S^-1 v with S^-1 given by its upper triangle (:func:`inverse_symmetric_3x3_one`)."""
    i00, i01, i02, i11, i12, i22 = inv
    return (
        v0 * (i00 * v0 + i01 * v1 + i02 * v2)
        + v1 * (i01 * v0 + i11 * v1 + i12 * v2)
        + v2 * (i02 * v0 + i12 * v1 + i22 * v2)
    )


def log_det_spd(s: Array) -> Array:
    """log det S of a symmetric positive definite matrix or stack (..., n, n)."""
    return np.asarray(np.linalg.slogdet(s)[1], dtype=np.float64)


def mahalanobis_sq(nu: Array, s: Array) -> Array:
    """nu^T S^-1 nu for 3-vectors and 3x3 S (or stacks), S^-1 by :func:`inverse_symmetric_3x3`."""
    s_inv = inverse_symmetric_3x3(symmetrize(s))
    return np.asarray(np.einsum("...i,...ij,...j->...", nu, s_inv, nu), dtype=np.float64)


def moments(weights: Array, xs: Array, ps: Array) -> tuple[Array, Array]:
    """Moment matching of a Gaussian mixture over its last component axis.

    weights (..., M); xs (..., M, n); ps (..., M, n, n): ``x = sum w x_i``,
    ``P = sum w (P_i + (x_i - x)(x_i - x)^T)``, symmetrized. One mixture (weights of shape (M,))
    takes matrix products, a stack takes ``einsum``.
    """
    if weights.ndim == 1:
        n = xs.shape[-1]
        x = weights.dot(xs)
        d = xs - x
        p1 = weights.dot(ps.reshape(-1, n * n)).reshape(n, n) + (d.T * weights).dot(d)
        return x, 0.5 * (p1 + p1.T)
    x = np.einsum("...j,...jn->...n", weights, xs)
    d = xs - x[..., None, :]
    p = np.einsum("...j,...jmn->...mn", weights, ps + d[..., :, None] * d[..., None, :])
    return x, symmetrize(p)
