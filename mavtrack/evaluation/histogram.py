"""Percentiles of pooled absolute errors from a histogram that merges exactly.

The error percentiles pool every run and step of a phase (:mod:`.accuracy`): 60 million values
per quantity for 100,000 runs of 601 steps, too many to keep. So each value is counted in a
bin of its float64 bit pattern: the value rounded down to :data:`MANTISSA_BITS` bits after the
leading one (a relative step of at most 2^-10, under 0.1 %), between :data:`LOW` (2^-32; less
counts as zero) and :data:`HIGH` (2^64; more counts as 2^64). Bins are counts, so histograms of
chunks of runs add up to the whole study's exactly, in any order. Only the occupied bins are
kept (a few thousand of the 98,306 for a phase's errors).

A percentile is then numpy's default (linear interpolation between the order statistics at
``(n - 1) q / 100``) of the rounded values: the same numbers however the runs were cut.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .convergence import Array

IntArray = NDArray[np.int64]

MANTISSA_BITS = 10
LOW_EXPONENT, HIGH_EXPONENT = -32, 64
LOW, HIGH = 2.0**LOW_EXPONENT, 2.0**HIGH_EXPONENT
_SHIFT = 52 - MANTISSA_BITS
_FIRST_KEY = (LOW_EXPONENT + 1023) << MANTISSA_BITS  # the bit pattern of LOW, shifted
_KEYS = (HIGH_EXPONENT - LOW_EXPONENT) << MANTISSA_BITS
BINS = _KEYS + 2  # bin 0: below LOW (zero); 1.._KEYS: the rounded values; last: HIGH and above


def bin_index(values: Array) -> IntArray:
    """The bin of each value (finite, >= 0)."""
    v = np.asarray(values, dtype=np.float64)
    if v.size and not (np.all(np.isfinite(v)) and v.min() >= 0.0):
        raise ValueError("the histogram counts finite values >= 0 (absolute errors)")
    keys = (v.view(np.int64) >> _SHIFT) - _FIRST_KEY + 1
    out: IntArray = np.where(v < LOW, 0, np.where(v >= HIGH, BINS - 1, keys))
    return out


def bin_value(index: int) -> float:
    """The value a bin stands for: its values rounded down (0 and HIGH at the ends)."""
    if index <= 0:
        return 0.0
    if index >= BINS - 1:
        return HIGH
    bits = np.int64((index - 1 + _FIRST_KEY) << _SHIFT)
    return float(bits.view(np.float64))


def rounded(values: Array) -> Array:
    """The values as the histogram counts them (the reference for its percentiles)."""
    index = bin_index(values)
    return np.array([bin_value(int(i)) for i in index.ravel()]).reshape(index.shape)


class Histogram:
    """Counts of the occupied bins (``index`` ascending, ``count`` > 0); ``+`` merges."""

    __slots__ = ("count", "index")

    def __init__(self, index: IntArray | None = None, count: IntArray | None = None) -> None:
        empty = np.zeros(0, dtype=np.int64)
        self.index: IntArray = empty if index is None else index
        self.count: IntArray = empty if count is None else count

    @classmethod
    def of(cls, values: Array) -> Histogram:
        """The histogram of ``values`` (finite, >= 0)."""
        return cls.of_bins(bin_index(values).ravel())

    @classmethod
    def of_bins(cls, index: IntArray) -> Histogram:
        """The histogram of values given by their bins (:func:`bin_index`)."""
        return cls._occupied(np.bincount(index, minlength=BINS))

    @classmethod
    def of_counts(cls, dense: np.ndarray) -> Histogram:
        """The histogram of counts per bin (all :data:`BINS` of them)."""
        return cls._occupied(dense)

    @classmethod
    def _occupied(cls, dense: np.ndarray) -> Histogram:
        index = np.flatnonzero(dense)
        return cls(index.astype(np.int64), dense[index].astype(np.int64))

    @property
    def n(self) -> int:
        return int(self.count.sum())

    def __add__(self, other: Histogram) -> Histogram:
        dense = np.zeros(BINS, dtype=np.int64)
        dense[self.index] = self.count
        dense[other.index] += other.count
        return Histogram._occupied(dense)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Histogram)
            and np.array_equal(self.index, other.index)
            and np.array_equal(self.count, other.count)
        )

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        return (Histogram, (self.index, self.count))

    def percentiles(self, qs: Iterable[float]) -> list[float] | None:
        """numpy's linear percentiles of the rounded values; None for an empty histogram."""
        n = self.n
        if n == 0:
            return None
        cumulative = np.cumsum(self.count)

        def order_statistic(k: int) -> float:  # the k-th smallest, from 0
            return bin_value(int(self.index[np.searchsorted(cumulative, k, side="right")]))

        out = []
        for q in qs:
            h = (n - 1) * (float(q) / 100.0)
            lo = math.floor(h)
            below, above = order_statistic(lo), order_statistic(min(lo + 1, n - 1))
            out.append(below + (h - lo) * (above - below))
        return out
