"""What a chunk of Monte Carlo runs adds to a study's statistics, in a form that merges.

A study of many runs is estimated a chunk of runs at a time (``mavtrack.scenario_runs``), in
this process or on a Dask cluster; each chunk's :class:`ScenarioResult` (every run's arrays)
is reduced to a :class:`Tally` and dropped, and the tallies are merged in run order. What the
reports need is kept as

- exact integers per step (counts over runs: maneuver flags, estimated steps and steps within
  tolerance per quantity, runs whose NEES and NIS are defined), and histograms of the pooled
  errors per phase and quantity (:mod:`.histogram`): they add up exactly in any order;
- per-run scalars (each run's convergence times and detection delay: medians and percentiles
  over runs need them all; 100,000 runs make 8.8 MB), concatenated in run order;
- per-step sums over runs (squared errors, NEES, NIS, mode probabilities) as one sum per block
  of :data:`BLOCK_RUNS` consecutive runs (runs 0-99, 100-199, ...), numpy's sum over the
  block's runs; the study's sum is the blocks' sums added in block order, as the
  :class:`Accumulator` adds each chunk's in turn to the sum of the chunks before it. Floating-point
  addition is not associative, so the sum is defined by its blocks, not by the chunks: any
  chunking whose chunks hold whole blocks gives the same bits, and a study of up to 100 runs
  (one block) the bits of numpy's mean over all runs at once.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .consistency import nees
from .convergence import Array
from .histogram import BINS, Histogram, IntArray, bin_index
from .montecarlo import ScenarioResult, detection_delays_s

BLOCK_RUNS = 100


@dataclass(frozen=True)
class Tally:
    """The mergeable statistics of consecutive runs (see the module's docstring): a chunk's,
    or a study's (:meth:`Accumulator.tally`, its blocks already added up)."""

    runs: int
    blocks: tuple[dict[str, Array], ...]  # per block: name -> (T, ...) sum over its runs
    counts: dict[str, IntArray]  # name -> (T,) count over runs
    per_run: dict[str, Array]  # name -> (runs,) in run order
    histograms: dict[str, Histogram]  # "PHASE/QUANTITY" -> the pooled errors

    def total(self, name: str) -> Array | None:
        """The sum over every run: the blocks' sums added in block order (None if not kept)."""
        if not self.blocks or name not in self.blocks[0]:
            return None
        out = self.blocks[0][name].copy()
        for block in self.blocks[1:]:
            out += block[name]
        return out


class Accumulator:
    """A study's tally so far, the chunks' tallies added in run order, in place: a running
    sum per step, the counts, the per-run values, and dense histograms (98,306 bins each,
    whatever the number of runs), so its memory does not grow with the runs but by their
    per-run values."""

    def __init__(self) -> None:
        self.runs = 0
        self._sums: dict[str, Array] = {}
        self._counts: dict[str, IntArray] = {}
        self._per_run: dict[str, list[Array]] = {}
        self._dense: dict[str, IntArray] = {}

    def add(self, chunk: Tally) -> None:
        """The next runs' tally (a chunk's, its blocks as they are)."""
        if self.runs % BLOCK_RUNS:
            raise ValueError(
                f"the runs so far ({self.runs}) end inside a block of {BLOCK_RUNS}: "
                "only the last chunk may"
            )
        if len(chunk.blocks) != -(-chunk.runs // BLOCK_RUNS):
            raise ValueError("a chunk's tally has a sum per block (not a study's, added up)")
        if self.runs and (set(self._counts), set(self._per_run), set(self._dense)) != (
            set(chunk.counts), set(chunk.per_run), set(chunk.histograms)
        ):  # fmt: skip
            raise ValueError("tallies of different statistics")
        for block in chunk.blocks:  # in block order: the sums are defined so
            for name, v in block.items():
                if name in self._sums:
                    self._sums[name] += v
                else:
                    self._sums[name] = v.copy()
        for name, c in chunk.counts.items():
            self._counts[name] = self._counts[name] + c if name in self._counts else c.copy()
        for name, v in chunk.per_run.items():
            self._per_run.setdefault(name, []).append(v)
        for name, h in chunk.histograms.items():
            dense = self._dense.setdefault(name, np.zeros(BINS, dtype=np.int64))
            dense[h.index] += h.count
        self.runs += chunk.runs

    def tally(self) -> Tally:
        """Everything added so far, as one tally (its blocks added up into one sum)."""
        return Tally(
            self.runs,
            ({name: v.copy() for name, v in self._sums.items()},) if self._sums else (),
            dict(self._counts),
            {name: np.concatenate(parts) for name, parts in self._per_run.items()},
            {name: Histogram.of_counts(dense) for name, dense in self._dense.items()},
        )


def merged(tallies: Iterable[Tally]) -> Tally:
    """Consecutive chunks' tallies, in run order, as one."""
    acc = Accumulator()
    for t in tallies:
        acc.add(t)
    return acc.tally()


def _block_sums(values: dict[str, Array], runs: int) -> tuple[dict[str, Array], ...]:
    return tuple(
        {name: np.sum(v[start : start + BLOCK_RUNS], axis=0) for name, v in values.items()}
        for start in range(0, runs, BLOCK_RUNS)
    )


def tally_of(result: ScenarioResult) -> Tally:
    """The tally of a result's runs (NEES only if it holds the covariances)."""
    e = result.estimates.x - result.truth.state
    summed: dict[str, Array] = {
        "sq_position": np.sum(e[..., 3:] ** 2, axis=-1),
        "sq_velocity": np.sum(e[..., :3] ** 2, axis=-1),
    }
    del e
    counts: dict[str, IntArray] = {"maneuver": _count(result.estimates.maneuver)}
    for name, values in (("nis", result.estimates.nis), ("nees", _nees_or_none(result))):
        if values is None:
            continue
        finite = np.isfinite(values)
        summed[name] = np.where(finite, values, 0.0)
        counts[f"{name}_defined"] = _count(finite)
    if result.estimates.mode_probabilities is not None:
        summed["modes"] = result.estimates.mode_probabilities
    per_run = {"detection_delay_s": detection_delays_s(result)}
    for seg, times in result.convergence.items():
        per_run.update({f"convergence/{seg}/{q}": t for q, t in times.items()})
    histograms: dict[str, Histogram] = {}
    phases = {**result.phases, **result.maneuver_phases}
    tol = result.tolerances
    for q, err in result.errors.by_quantity().items():
        finite = np.isfinite(err)
        counts[f"finite/{q}"] = _count(finite)
        counts[f"within/{q}"] = _count(err <= tol[q])
        index = np.where(finite, bin_index(np.where(finite, err, 0.0)), -1)
        for phase, mask in phases.items():
            chosen = index[:, mask]
            chosen = chosen[chosen >= 0]
            histograms[f"{phase}/{q}"] = Histogram.of_bins(chosen)
    return Tally(result.runs, _block_sums(summed, result.runs), counts, per_run, histograms)


def _nees_or_none(result: ScenarioResult) -> Array | None:
    return None if result.estimates.p is None else nees(result)


def _count(flags: np.ndarray) -> IntArray:
    out: IntArray = np.count_nonzero(flags, axis=0).astype(np.int64)
    return out
