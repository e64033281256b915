"""One track's EKF in plain floats: the kernels of the service's path.

On 6x6 matrices numpy's per-call overhead (about a microsecond a call) is most of the work, so
one track's predict and update are written out here on Python floats, using the structure of
the paper's model:

- the covariance is symmetric: the kernels read its upper triangle (21 numbers) and write all
  36 entries, row by row, so that its array is made without reordering;
- the transition (24) is ``F = [[I, 0], [dt I, I]]``, so ``F P F^T`` is three block formulas
  (``A = P_vv`` stays, ``B = P_vR`` gains ``dt A``, ``C = P_RR`` gains ``dt (B + B^T) + dt^2 A``),
  and Q (26)-(30) adds to the diagonals of the blocks only;
- every measurement depends on the relative position only (``H = [0 | H_R]``), so ``P H^T`` takes
  P's position columns, and ``S`` is 3x3, inverted by its cofactors;
- the posterior is the Joseph form (46), ``L (I - G H)^T + G R G^T`` with ``L = (I - G H) P =
  P - G U^T`` (``U = P H^T``), rearranged as ``L - (L H^T - G R) G^T``: the same products as
  the reference's block form, on the upper triangle, so it stays exactly symmetric and keeps
  (46)'s accuracy where the short form ``P - G U^T`` loses digits (a precise measurement of a
  wide prior).

The reference is the stacked path of :mod:`.ekf` (numpy on (N, 6, 6), the Joseph form as
printed); the two agree to rounding over whole scenario runs (tests/filter/test_scalar.py).
"""

from __future__ import annotations

import math
import struct
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .models import Array

if TYPE_CHECKING:
    from .measurement import MeasurementModel

Vec6 = tuple[float, ...]  # a state's 6 numbers
Mat6 = tuple[float, ...]  # a symmetric 6x6, its 36 entries row by row


def entries(p: Array) -> Mat6:
    """P's 36 entries, row by row."""
    out: Mat6 = tuple(p.ravel().tolist())
    return out


class Floats(NamedTuple):
    """A one-track state's x and P as the kernels take them, beside the arrays they were made
    into: the next step reads the floats instead of converting the arrays back. They are
    valid for exactly those array objects (``is``), which are made read-only, so a state
    whose x or P is replaced (``_replace``) or built anew falls back to the arrays."""

    x_array: Array
    p_array: Array
    x: Vec6
    p: Mat6


_STATE = struct.Struct("42d")  # x then P's 36 entries, native doubles


def arrays(x: Vec6, p: Mat6) -> Floats:
    """The arrays of x and P (read-only views of one buffer), with the floats kept beside.

    Packed by ``struct`` and viewed by ``np.frombuffer`` (of bytes, so read-only): about half
    the cost of ``np.fromiter`` on 42 floats.
    """
    out = np.frombuffer(_STATE.pack(*x, *p))
    return tuple.__new__(Floats, (out[:6], out[6:].reshape(6, 6), x, p))  # Floats(...), faster


def floats(x: Array, p: Array, kept: Floats | None) -> tuple[Vec6, Mat6]:
    """x and P as floats: the kept ones if they are these arrays', else converted."""
    if kept is not None and kept.x_array is x and kept.p_array is p:
        return kept.x, kept.p
    v0, v1, v2, r0, r1, r2 = x.tolist()
    return (v0, v1, v2, r0, r1, r2), entries(p)


def predict_paper(
    x: Vec6, p: Mat6, dt_s: float, w: float, d: tuple[float, float, float]
) -> tuple[Vec6, Mat6]:
    """(42)-(43) with the paper's F (24), b (25) = -d and Q = w Gamma Gamma^T (26)-(30)."""
    v0, v1, v2, r0, r1, r2 = x
    (a00, a01, a02, b00, b01, b02,
     _, a11, a12, b10, b11, b12,
     _, _, a22, b20, b21, b22,
     _, _, _, c00, c01, c02,
     _, _, _, _, c11, c12,
     _, _, _, _, _, c22) = p  # fmt: skip
    dt = dt_s
    half_dt2 = 0.5 * dt * dt
    qa, qb, qc = w * (dt * dt), w * (dt * half_dt2), w * (half_dt2 * half_dt2)
    dt2 = dt * dt
    # B' = B + dt A (B_ij = cov(v_i, R_j)); C' = C + dt (B_ij + B_ji) + dt^2 A
    n00 = b00 + dt * a00 + qb
    n01 = b01 + dt * a01
    n02 = b02 + dt * a02
    n10 = b10 + dt * a01
    n11 = b11 + dt * a11 + qb
    n12 = b12 + dt * a12
    n20 = b20 + dt * a02
    n21 = b21 + dt * a12
    n22 = b22 + dt * a22 + qb
    o00 = a00 + qa
    o01 = a01
    o02 = a02
    o11 = a11 + qa
    o12 = a12
    o22 = a22 + qa
    o33 = c00 + dt * (b00 + b00) + dt2 * a00 + qc
    o34 = c01 + dt * (b01 + b10) + dt2 * a01
    o35 = c02 + dt * (b02 + b20) + dt2 * a02
    o44 = c11 + dt * (b11 + b11) + dt2 * a11 + qc
    o45 = c12 + dt * (b12 + b21) + dt2 * a12
    o55 = c22 + dt * (b22 + b22) + dt2 * a22 + qc
    return (
        v0, v1, v2, (r0 + dt * v0) - d[0], (r1 + dt * v1) - d[1], (r2 + dt * v2) - d[2],
    ), (
        o00, o01, o02, n00, n01, n02,
        o01, o11, o12, n10, n11, n12,
        o02, o12, o22, n20, n21, n22,
        n00, n10, n20, o33, o34, o35,
        n01, n11, n21, o34, o44, o45,
        n02, n12, n22, o35, o45, o55,
    )  # fmt: skip


def update(
    x: Vec6,
    p: Mat6,
    z: tuple[float, float, float],
    r: Array,
    model: MeasurementModel,
) -> tuple[Vec6, Mat6, tuple[float, float, float], tuple[float, ...], float, float]:
    """(44)-(46): (x, P, nu, S as (a, b, c, d, e, f) its upper triangle, NIS, det S).

    S^-1 and the NIS are :func:`.linalg.inverse_symmetric_3x3_one` and
    :func:`.linalg.quadratic_form_3` written in line (two calls fewer per update).
    """
    (a00, a01, a02, b00, b01, b02,
     _, a11, a12, b10, b11, b12,
     _, _, a22, b20, b21, b22,
     _, _, _, c00, c01, c02,
     _, _, _, _, c11, c12,
     _, _, _, _, _, c22) = p  # fmt: skip
    (n0, n1, n2), (h00, h01, h02, h10, h11, h12, h20, h21, h22) = model.innovation_floats(
        z, x[3], x[4], x[5]
    )
    # U = P H^T (6x3), from P's position columns: rows v0 v1 v2 R0 R1 R2
    u00 = b00 * h00 + b01 * h01 + b02 * h02
    u01 = b00 * h10 + b01 * h11 + b02 * h12
    u02 = b00 * h20 + b01 * h21 + b02 * h22
    u10 = b10 * h00 + b11 * h01 + b12 * h02
    u11 = b10 * h10 + b11 * h11 + b12 * h12
    u12 = b10 * h20 + b11 * h21 + b12 * h22
    u20 = b20 * h00 + b21 * h01 + b22 * h02
    u21 = b20 * h10 + b21 * h11 + b22 * h12
    u22 = b20 * h20 + b21 * h21 + b22 * h22
    u30 = c00 * h00 + c01 * h01 + c02 * h02
    u31 = c00 * h10 + c01 * h11 + c02 * h12
    u32 = c00 * h20 + c01 * h21 + c02 * h22
    u40 = c01 * h00 + c11 * h01 + c12 * h02
    u41 = c01 * h10 + c11 * h11 + c12 * h12
    u42 = c01 * h20 + c11 * h21 + c12 * h22
    u50 = c02 * h00 + c12 * h01 + c22 * h02
    u51 = c02 * h10 + c12 * h11 + c22 * h12
    u52 = c02 * h20 + c12 * h21 + c22 * h22
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r.tolist()
    # S = H U_R + R: H C H^T is symmetric, so its upper triangle is taken (R's symmetrized)
    sa = h00 * u30 + h01 * u40 + h02 * u50 + r00
    sd = h10 * u31 + h11 * u41 + h12 * u51 + r11
    sf = h20 * u32 + h21 * u42 + h22 * u52 + r22
    sb = h00 * u31 + h01 * u41 + h02 * u51 + 0.5 * (r01 + r10)
    sc = h00 * u32 + h01 * u42 + h02 * u52 + 0.5 * (r02 + r20)
    se = h10 * u32 + h11 * u42 + h12 * u52 + 0.5 * (r12 + r21)
    # S^-1 by cofactors
    i00, i01, i02 = sd * sf - se * se, sc * se - sb * sf, sb * se - sc * sd
    i11, i12, i22 = sa * sf - sc * sc, sb * sc - sa * se, sa * sd - sb * sb
    det = sa * i00 + sb * i01 + sc * i02
    # a singular S (det 0, or underflowed to 0) gives what numpy's division gives, inf and
    # then NaN, never ZeroDivisionError: the caller's health check decides, as on the stack
    inv_det = 1.0 / det if det != 0.0 else math.copysign(math.inf, det)
    i00 *= inv_det
    i01 *= inv_det
    i02 *= inv_det
    i11 *= inv_det
    i12 *= inv_det
    i22 *= inv_det
    nis = (
        n0 * (i00 * n0 + i01 * n1 + i02 * n2)
        + n1 * (i01 * n0 + i11 * n1 + i12 * n2)
        + n2 * (i02 * n0 + i12 * n1 + i22 * n2)
    )
    # G = U S^-1
    g00 = u00 * i00 + u01 * i01 + u02 * i02
    g01 = u00 * i01 + u01 * i11 + u02 * i12
    g02 = u00 * i02 + u01 * i12 + u02 * i22
    g10 = u10 * i00 + u11 * i01 + u12 * i02
    g11 = u10 * i01 + u11 * i11 + u12 * i12
    g12 = u10 * i02 + u11 * i12 + u12 * i22
    g20 = u20 * i00 + u21 * i01 + u22 * i02
    g21 = u20 * i01 + u21 * i11 + u22 * i12
    g22 = u20 * i02 + u21 * i12 + u22 * i22
    g30 = u30 * i00 + u31 * i01 + u32 * i02
    g31 = u30 * i01 + u31 * i11 + u32 * i12
    g32 = u30 * i02 + u31 * i12 + u32 * i22
    g40 = u40 * i00 + u41 * i01 + u42 * i02
    g41 = u40 * i01 + u41 * i11 + u42 * i12
    g42 = u40 * i02 + u41 * i12 + u42 * i22
    g50 = u50 * i00 + u51 * i01 + u52 * i02
    g51 = u50 * i01 + u51 * i11 + u52 * i12
    g52 = u50 * i02 + u51 * i12 + u52 * i22
    x0, x1, x2, x3, x4, x5 = x
    x_post = (
        x0 + (g00 * n0 + g01 * n1 + g02 * n2),
        x1 + (g10 * n0 + g11 * n1 + g12 * n2),
        x2 + (g20 * n0 + g21 * n1 + g22 * n2),
        x3 + (g30 * n0 + g31 * n1 + g32 * n2),
        x4 + (g40 * n0 + g41 * n1 + g42 * n2),
        x5 + (g50 * n0 + g51 * n1 + g52 * n2),
    )
    # Joseph form (46): L = (I - G H) P = P - G U^T (its upper triangle and position columns),
    # then L (I - G H)^T + G R G^T = L - E G^T with E = L H^T - G R (6x3): zero in exact
    # arithmetic, it carries L's rounding out of the measured directions, as (46) does
    l00 = a00 - (g00 * u00 + g01 * u01 + g02 * u02)
    l01 = a01 - (g00 * u10 + g01 * u11 + g02 * u12)
    l02 = a02 - (g00 * u20 + g01 * u21 + g02 * u22)
    l03 = b00 - (g00 * u30 + g01 * u31 + g02 * u32)
    l04 = b01 - (g00 * u40 + g01 * u41 + g02 * u42)
    l05 = b02 - (g00 * u50 + g01 * u51 + g02 * u52)
    l11 = a11 - (g10 * u10 + g11 * u11 + g12 * u12)
    l12 = a12 - (g10 * u20 + g11 * u21 + g12 * u22)
    l13 = b10 - (g10 * u30 + g11 * u31 + g12 * u32)
    l14 = b11 - (g10 * u40 + g11 * u41 + g12 * u42)
    l15 = b12 - (g10 * u50 + g11 * u51 + g12 * u52)
    l22 = a22 - (g20 * u20 + g21 * u21 + g22 * u22)
    l23 = b20 - (g20 * u30 + g21 * u31 + g22 * u32)
    l24 = b21 - (g20 * u40 + g21 * u41 + g22 * u42)
    l25 = b22 - (g20 * u50 + g21 * u51 + g22 * u52)
    l33 = c00 - (g30 * u30 + g31 * u31 + g32 * u32)
    l34 = c01 - (g30 * u40 + g31 * u41 + g32 * u42)
    l35 = c02 - (g30 * u50 + g31 * u51 + g32 * u52)
    l43 = c01 - (g40 * u30 + g41 * u31 + g42 * u32)
    l44 = c11 - (g40 * u40 + g41 * u41 + g42 * u42)
    l45 = c12 - (g40 * u50 + g41 * u51 + g42 * u52)
    l53 = c02 - (g50 * u30 + g51 * u31 + g52 * u32)
    l54 = c12 - (g50 * u40 + g51 * u41 + g52 * u42)
    l55 = c22 - (g50 * u50 + g51 * u51 + g52 * u52)
    if r01 == 0.0 and r02 == 0.0 and r12 == 0.0 and r10 == 0.0 and r20 == 0.0 and r21 == 0.0:
        # G R for a diagonal R (the paper's sensor)
        w00, w01, w02 = g00 * r00, g01 * r11, g02 * r22
        w10, w11, w12 = g10 * r00, g11 * r11, g12 * r22
        w20, w21, w22 = g20 * r00, g21 * r11, g22 * r22
        w30, w31, w32 = g30 * r00, g31 * r11, g32 * r22
        w40, w41, w42 = g40 * r00, g41 * r11, g42 * r22
        w50, w51, w52 = g50 * r00, g51 * r11, g52 * r22
    else:
        w00 = g00 * r00 + g01 * r10 + g02 * r20
        w01 = g00 * r01 + g01 * r11 + g02 * r21
        w02 = g00 * r02 + g01 * r12 + g02 * r22
        w10 = g10 * r00 + g11 * r10 + g12 * r20
        w11 = g10 * r01 + g11 * r11 + g12 * r21
        w12 = g10 * r02 + g11 * r12 + g12 * r22
        w20 = g20 * r00 + g21 * r10 + g22 * r20
        w21 = g20 * r01 + g21 * r11 + g22 * r21
        w22 = g20 * r02 + g21 * r12 + g22 * r22
        w30 = g30 * r00 + g31 * r10 + g32 * r20
        w31 = g30 * r01 + g31 * r11 + g32 * r21
        w32 = g30 * r02 + g31 * r12 + g32 * r22
        w40 = g40 * r00 + g41 * r10 + g42 * r20
        w41 = g40 * r01 + g41 * r11 + g42 * r21
        w42 = g40 * r02 + g41 * r12 + g42 * r22
        w50 = g50 * r00 + g51 * r10 + g52 * r20
        w51 = g50 * r01 + g51 * r11 + g52 * r21
        w52 = g50 * r02 + g51 * r12 + g52 * r22

    e00 = (l03 * h00 + l04 * h01 + l05 * h02) - w00
    e01 = (l03 * h10 + l04 * h11 + l05 * h12) - w01
    e02 = (l03 * h20 + l04 * h21 + l05 * h22) - w02
    e10 = (l13 * h00 + l14 * h01 + l15 * h02) - w10
    e11 = (l13 * h10 + l14 * h11 + l15 * h12) - w11
    e12 = (l13 * h20 + l14 * h21 + l15 * h22) - w12
    e20 = (l23 * h00 + l24 * h01 + l25 * h02) - w20
    e21 = (l23 * h10 + l24 * h11 + l25 * h12) - w21
    e22 = (l23 * h20 + l24 * h21 + l25 * h22) - w22
    e30 = (l33 * h00 + l34 * h01 + l35 * h02) - w30
    e31 = (l33 * h10 + l34 * h11 + l35 * h12) - w31
    e32 = (l33 * h20 + l34 * h21 + l35 * h22) - w32
    e40 = (l43 * h00 + l44 * h01 + l45 * h02) - w40
    e41 = (l43 * h10 + l44 * h11 + l45 * h12) - w41
    e42 = (l43 * h20 + l44 * h21 + l45 * h22) - w42
    e50 = (l53 * h00 + l54 * h01 + l55 * h02) - w50
    e51 = (l53 * h10 + l54 * h11 + l55 * h12) - w51
    e52 = (l53 * h20 + l54 * h21 + l55 * h22) - w52
    q00 = l00 - (e00 * g00 + e01 * g01 + e02 * g02)
    q01 = l01 - (e00 * g10 + e01 * g11 + e02 * g12)
    q02 = l02 - (e00 * g20 + e01 * g21 + e02 * g22)
    q03 = l03 - (e00 * g30 + e01 * g31 + e02 * g32)
    q04 = l04 - (e00 * g40 + e01 * g41 + e02 * g42)
    q05 = l05 - (e00 * g50 + e01 * g51 + e02 * g52)
    q11 = l11 - (e10 * g10 + e11 * g11 + e12 * g12)
    q12 = l12 - (e10 * g20 + e11 * g21 + e12 * g22)
    q13 = l13 - (e10 * g30 + e11 * g31 + e12 * g32)
    q14 = l14 - (e10 * g40 + e11 * g41 + e12 * g42)
    q15 = l15 - (e10 * g50 + e11 * g51 + e12 * g52)
    q22 = l22 - (e20 * g20 + e21 * g21 + e22 * g22)
    q23 = l23 - (e20 * g30 + e21 * g31 + e22 * g32)
    q24 = l24 - (e20 * g40 + e21 * g41 + e22 * g42)
    q25 = l25 - (e20 * g50 + e21 * g51 + e22 * g52)
    q33 = l33 - (e30 * g30 + e31 * g31 + e32 * g32)
    q34 = l34 - (e30 * g40 + e31 * g41 + e32 * g42)
    q35 = l35 - (e30 * g50 + e31 * g51 + e32 * g52)
    q44 = l44 - (e40 * g40 + e41 * g41 + e42 * g42)
    q45 = l45 - (e40 * g50 + e41 * g51 + e42 * g52)
    q55 = l55 - (e50 * g50 + e51 * g51 + e52 * g52)
    p_post = (
        q00, q01, q02, q03, q04, q05,
        q01, q11, q12, q13, q14, q15,
        q02, q12, q22, q23, q24, q25,
        q03, q13, q23, q33, q34, q35,
        q04, q14, q24, q34, q44, q45,
        q05, q15, q25, q35, q45, q55,
    )  # fmt: skip
    return x_post, p_post, (n0, n1, n2), (sa, sb, sc, sd, se, sf), nis, det
