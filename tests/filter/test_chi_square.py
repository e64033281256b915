"""The pure-Python chi-square quantile and tail equal scipy's, and scipy.stats stays unimported."""

from __future__ import annotations

import subprocess
import sys

import pytest
from scipy.stats import chi2

from mavtrack.filter import chi_square
from mavtrack.filter.maneuver import window_thresholds

# every dof the estimators use (3 per step, windows up to 30 steps) and a few others
DOFS = [1, 2, 3, 4, 5, 7, *range(6, 91, 3), 150]
# the confidences of the config defaults, the bench's plain-EKF ones, and a spread
PROBABILITIES = [
    1e-15, 1e-12, 1e-6, 0.01, 0.05, 0.1, 0.3, 0.5, 0.7, 0.9, 0.95, 0.99, 0.995, 0.999,
    0.9999, 0.99999, 1 - 1e-9, 1 - 1e-12, 1 - 1e-15,
]  # fmt: skip


@pytest.mark.parametrize("dof", DOFS)
def test_quantile_equals_scipy(dof: int) -> None:
    for p in PROBABILITIES:
        ours, theirs = chi_square.ppf(p, dof), float(chi2.ppf(p, dof))
        assert ours == pytest.approx(theirs, rel=1e-12, abs=0.0), (p, dof)


@pytest.mark.parametrize("dof", DOFS)
def test_tail_and_cdf_equal_scipy(dof: int) -> None:
    for p in PROBABILITIES:
        for x in (float(chi2.ppf(p, dof)), 0.01 * dof, 4.0 * dof + 10.0):
            assert chi_square.sf(x, dof) == pytest.approx(float(chi2.sf(x, dof)), rel=1e-12)
            assert chi_square.cdf(x, dof) == pytest.approx(float(chi2.cdf(x, dof)), rel=1e-12)


def test_edges() -> None:
    assert chi_square.ppf(0.0, 3) == 0.0 and chi_square.ppf(1.0, 3) == float("inf")
    assert chi_square.sf(0.0, 3) == 1.0 and chi_square.sf(float("inf"), 3) == 0.0
    assert chi_square.sf(1e5, 3) == 0.0  # underflows to 0, as scipy's does
    with pytest.raises(ValueError):
        chi_square.ppf(1.5, 3)
    with pytest.raises(ValueError):
        chi_square.ppf(0.5, 0)


def test_window_thresholds_are_scipys() -> None:
    c = window_thresholds(5, 0.99)
    assert c.tolist() == pytest.approx([float(chi2.ppf(0.99, 3 * n)) for n in range(1, 6)])
    assert c[-1] == pytest.approx(30.578, abs=1e-3)  # the paper's window of 5 at 99%


def test_the_filter_package_imports_no_scipy() -> None:
    code = "import sys, mavtrack.filter; print(sorted(m for m in sys.modules if 'scipy' in m))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
