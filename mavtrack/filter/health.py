"""Is a filter's state still usable? Finite, symmetric, positive definite (PX4's EKF2 checks).

The service checks every track after every update, so one track's check is written in plain
floats (:func:`healthy` on a (6,) state and (6, 6) covariance); anything else takes the numpy
reference (:func:`healthy_reference`). The two decide alike (tests/filter/test_health.py)
except on a P singular to rounding (a pivot that is 0 but for rounding, e.g. rank 5): there the
pivot's sign is rounding, and the float order here is not LAPACK's, so either may say yes.
"""

from __future__ import annotations

import math

import numpy as np

from .models import Array

SYMMETRY_RTOL = 1e-9


def healthy(x: Array, p: Array) -> bool:
    """True if x and P are finite and P is symmetric positive definite.

    A NaN or an infinity anywhere makes the sums non-finite: one cheap test for all of them.
    Symmetry is to rounding (relative 1e-9), which every path of the filter keeps. Positive
    definite: the Cholesky factorization of P's lower triangle has positive pivots, as
    LAPACK's (``np.linalg.cholesky``) requires.
    """
    if p.shape != (6, 6) or x.shape != (6,):
        return healthy_reference(x, p)
    return _healthy_one(x, p)


def _healthy_one(x: Array, p: Array) -> bool:
    """:func:`healthy` of one track, written out on the 36 floats."""
    (a00, a01, a02, a03, a04, a05,
     a10, a11, a12, a13, a14, a15,
     a20, a21, a22, a23, a24, a25,
     a30, a31, a32, a33, a34, a35,
     a40, a41, a42, a43, a44, a45,
     a50, a51, a52, a53, a54, a55) = entries = p.ravel().tolist()  # fmt: skip
    x0, x1, x2, x3, x4, x5 = x.tolist()
    if not math.isfinite(x0 + x1 + x2 + x3 + x4 + x5 + sum(entries)):
        return False
    limit = SYMMETRY_RTOL * max(map(abs, entries))
    if (
        abs(a10 - a01) > limit
        or abs(a20 - a02) > limit
        or abs(a21 - a12) > limit
        or abs(a30 - a03) > limit
        or abs(a31 - a13) > limit
        or abs(a32 - a23) > limit
        or abs(a40 - a04) > limit
        or abs(a41 - a14) > limit
        or abs(a42 - a24) > limit
        or abs(a43 - a34) > limit
        or abs(a50 - a05) > limit
        or abs(a51 - a15) > limit
        or abs(a52 - a25) > limit
        or abs(a53 - a35) > limit
        or abs(a54 - a45) > limit
    ):
        return False
    # Cholesky-Banachiewicz on the lower triangle: False at the first pivot not > 0
    d = a00
    if not d > 0.0:  # also NaN
        return False
    l00 = math.sqrt(d)
    l10 = (a10) / l00
    d = a11 - (l10 * l10)
    if not d > 0.0:  # also NaN
        return False
    l11 = math.sqrt(d)
    l20 = (a20) / l00
    l21 = (a21 - (l20 * l10)) / l11
    d = a22 - (l20 * l20 + l21 * l21)
    if not d > 0.0:  # also NaN
        return False
    l22 = math.sqrt(d)
    l30 = (a30) / l00
    l31 = (a31 - (l30 * l10)) / l11
    l32 = (a32 - (l30 * l20 + l31 * l21)) / l22
    d = a33 - (l30 * l30 + l31 * l31 + l32 * l32)
    if not d > 0.0:  # also NaN
        return False
    l33 = math.sqrt(d)
    l40 = (a40) / l00
    l41 = (a41 - (l40 * l10)) / l11
    l42 = (a42 - (l40 * l20 + l41 * l21)) / l22
    l43 = (a43 - (l40 * l30 + l41 * l31 + l42 * l32)) / l33
    d = a44 - (l40 * l40 + l41 * l41 + l42 * l42 + l43 * l43)
    if not d > 0.0:  # also NaN
        return False
    l44 = math.sqrt(d)
    l50 = (a50) / l00
    l51 = (a51 - (l50 * l10)) / l11
    l52 = (a52 - (l50 * l20 + l51 * l21)) / l22
    l53 = (a53 - (l50 * l30 + l51 * l31 + l52 * l32)) / l33
    l54 = (a54 - (l50 * l40 + l51 * l41 + l52 * l42 + l53 * l43)) / l44
    d = a55 - (l50 * l50 + l51 * l51 + l52 * l52 + l53 * l53 + l54 * l54)
    return d > 0.0  # also False for NaN


def healthy_reference(x: Array, p: Array) -> bool:
    """:func:`healthy` in numpy, for any shape (the reference of the one-track check)."""
    if not math.isfinite(float(np.sum(x)) + float(np.sum(p))):
        return False
    if float(np.abs(p - np.swapaxes(p, -1, -2)).max()) > SYMMETRY_RTOL * float(np.abs(p).max()):
        return False
    try:
        np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        return False
    return True
