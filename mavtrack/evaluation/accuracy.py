"""How often and how far: the share of steps within tolerance and the error percentiles.

Table 2's convergence asks whether an error came within its tolerance and stayed there; one
noisy step late in a segment undoes it. These two say what a user sees at any step instead,
pooled over every run and every step of a phase that has an estimate (NaN steps, before
initiation or lost on the way to the station, are left out):

- the share of those steps whose absolute error is within the tolerance;
- the 50th, 90th and 99th percentiles of the absolute error (numpy's default, linear
  interpolation between order statistics) of the errors rounded down to 10 bits after the
  leading one (under 0.1 %: :mod:`.histogram`, so that chunks of runs add up exactly).

A phase with no estimated step gives None.
"""

from __future__ import annotations

import numpy as np

from .convergence import Array, BoolArray
from .histogram import Histogram

PERCENTILES = (50, 90, 99)


def _pooled(error: Array, phase: BoolArray) -> Array:
    """The finite errors of every run at the phase's steps, flattened."""
    values = error[:, phase]
    finite: Array = values[np.isfinite(values)]
    return finite


def within_share(error: Array, tolerance: float, phase: BoolArray) -> float | None:
    """Share of the (run, step) pairs of ``phase`` (T,) with an estimate whose error (N, T)
    is within ``tolerance``; None when the phase has none."""
    values = _pooled(error, phase)
    return float(np.mean(values <= tolerance)) if values.size else None


def error_percentiles(error: Array, phase: BoolArray) -> dict[str, float | None]:
    """{"p50", "p90", "p99"} of the absolute error (N, T) over the phase's estimated steps."""
    return percentiles_of(Histogram.of(_pooled(error, phase)))


def percentiles_of(histogram: Histogram) -> dict[str, float | None]:
    """{"p50", "p90", "p99"} of a histogram of absolute errors."""
    pct = histogram.percentiles(PERCENTILES)
    if pct is None:
        return {f"p{q}": None for q in PERCENTILES}
    return {f"p{q}": float(v) for q, v in zip(PERCENTILES, pct, strict=True)}
