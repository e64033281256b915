"""The one-track health check decides as the numpy reference does."""

from __future__ import annotations

import numpy as np

from mavtrack.filter.health import healthy, healthy_reference


def cases() -> list[tuple[str, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(7)
    out: list[tuple[str, np.ndarray, np.ndarray]] = []
    for _ in range(200):
        a = rng.normal(size=(6, 6)) * rng.uniform(0.1, 1e3)
        x = rng.normal(size=6) * 1e4
        spd = a @ a.T + np.eye(6) * 10.0 ** rng.uniform(-6, 2)
        out.append(("spd", x, spd))
        # eigenvalues of both signs, a few barely negative, a few barely positive
        w, v = np.linalg.eigh(spd)
        for smallest in (-1e-3, -1e-9, 1e-9, 1e-4):
            w2 = w.copy()
            w2[0] = smallest * w.max()
            out.append((f"eig {smallest:g}", x, (v * w2) @ v.T))
        skew = spd.copy()
        skew[0, 4] += 1e-6 * np.abs(spd).max()
        out.append(("asymmetric", x, skew))
        tiny = spd.copy()
        tiny[1, 3] += 1e-12 * np.abs(spd).max()
        out.append(("asymmetric to rounding", x, tiny))
    x0, p0 = out[0][1], out[0][2]
    for bad in (np.nan, np.inf, -np.inf):
        xb, pb = x0.copy(), p0.copy()
        xb[2] = bad
        out.append((f"x {bad}", xb, p0))
        pb[3, 3] = bad
        out.append((f"P {bad}", x0, pb))
    out.append(("zero", x0, np.zeros((6, 6))))
    out.append(("negative diagonal", x0, -np.eye(6)))
    return out


def test_one_track_check_decides_as_the_reference() -> None:
    every = cases()
    wrong = [name for name, x, p in every if healthy(x, p) != healthy_reference(x, p)]
    assert not wrong
    answers = [healthy_reference(x, p) for _, x, p in every]
    assert sum(answers) > 300 and len(answers) - sum(answers) > 300  # both answers covered


def test_a_stack_takes_the_reference() -> None:
    p = np.stack([np.eye(6), 2 * np.eye(6)])
    assert healthy(np.zeros((2, 6)), p)
    p[1, 0, 0] = -1.0
    assert not healthy(np.zeros((2, 6)), p)
