"""Filter consistency over Monte Carlo runs: average NEES and NIS against their chi-square bands.

Bar-Shalom, Li and Kirubarajan (2001), section 5.4.2. With N independent runs, at each step

- the average normalized estimation error squared ``(1/N) sum_i e_i^T P_i^-1 e_i`` (e = estimate
  minus truth, 6 states) is, for a consistent filter, chi-square with 6N degrees of freedom over
  N; its two-sided 95% band is ``chi2.ppf([0.025, 0.975], 6 N) / N``;
- the average NIS of the measurement against the prediction, likewise with 3N degrees of freedom.

The fraction of steps whose average falls inside the band is the summary: about 95% for a
consistent filter. Below the band the filter is pessimistic (its P larger than its errors), above
it optimistic (over-confident). Every NIS is counted, gated or not: the window sees them all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from ..filter.models import MEAS_DIM, STATE_DIM
from .convergence import Array, BoolArray
from .montecarlo import ScenarioResult

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Average:
    """One statistic's Monte Carlo average per step, its band and the share of steps inside."""

    dof: int
    values: Array  # (T,) NaN where undefined
    band: tuple[float, float]
    inside: dict[str, float | None]  # "all" and each phase -> fraction of its defined steps

    def summary(self) -> dict[str, object]:
        return {
            "dof": self.dof,
            "band": list(self.band),
            "inside_fraction": self.inside,
            "median": _median(self.values),
        }


@dataclass(frozen=True)
class Consistency:
    nees: Average
    nis: Average


def _median(values: Array) -> float | None:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else None


def band(dof: int, runs: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided band of the average of ``runs`` chi-square(dof) values."""
    tail = 0.5 * (1.0 - confidence)
    lo, hi = chi2.ppf([tail, 1.0 - tail], dof * runs) / runs
    return float(lo), float(hi)


def nees(result: ScenarioResult) -> Array:
    """Per run and step (N, T): e^T P^-1 e with the 6-state error; NaN without an estimate."""
    p = result.estimates.p
    if p is None:
        raise ValueError("NEES needs the covariances: run the filter with store_covariance=True")
    e = result.estimates.x - result.truth.state
    out = np.full(e.shape[:2], np.nan)
    has = np.isfinite(e).all(axis=-1) & np.isfinite(p).all(axis=(-1, -2))
    solved = np.linalg.solve(p[has], e[has][..., None])[..., 0]
    out[has] = np.einsum("ki,ki->k", e[has], solved)
    return out


def _average(values: Array, dof: int, phases: dict[str, BoolArray]) -> Average:
    """Average over runs at the steps every run defines; the share inside the band."""
    finite = np.isfinite(values)
    sums = np.sum(np.where(finite, values, 0.0), axis=0)
    return average_from_sums(sums, finite.sum(axis=0), values.shape[0], dof, phases)


def average_from_sums(
    sums: Array, defined_runs: np.ndarray, runs: int, dof: int, phases: dict[str, BoolArray]
) -> Average:
    """:func:`_average` from the per-step sums over the runs that define a step, and how many
    do (a chunked study's tally): a step is averaged where every run defines it."""
    defined = defined_runs == runs
    avg = np.where(defined, sums / runs, np.nan)
    lo, hi = band(dof, runs)
    within = (avg >= lo) & (avg <= hi)
    inside: dict[str, float | None] = {}
    for name, mask in {"all": np.ones_like(defined), **phases}.items():
        m = mask & defined
        inside[name] = float(np.mean(within[m])) if m.any() else None
    return Average(dof, avg, (lo, hi), inside)


def consistency(result: ScenarioResult) -> Consistency:
    """Average NEES (6 dof) and NIS (3 dof) against time, with their bands, for one method."""
    return Consistency(
        _average(nees(result), STATE_DIM, result.phases),
        _average(result.estimates.nis, MEAS_DIM, result.phases),
    )
