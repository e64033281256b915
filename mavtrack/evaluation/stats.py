"""A study's statistics, finished: what the reports are made of, however the runs were cut.

:func:`finish` turns a merged :class:`~.tally.Tally` into :class:`ScenarioStats`: per-step
RMSE, flag and tolerance counts, the error percentiles, NEES and NIS averages against their
bands, mode probabilities, and every run's convergence times and detection delay. A result
held whole (:class:`~.montecarlo.ScenarioResult`: the station's run, a study kept for its
figures) goes the same way (:func:`stats_of`), so the two give the same numbers.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..config import ScenarioConfig
from ..filter.models import MEAS_DIM, STATE_DIM
from .accuracy import percentiles_of
from .consistency import Average, Consistency, average_from_sums
from .convergence import Array, BoolArray
from .histogram import IntArray
from .montecarlo import ScenarioResult, tolerances
from .phases import maneuver_phases, masks
from .tally import Tally, tally_of


@dataclass(frozen=True)
class ScenarioStats:
    cfg: ScenarioConfig
    seed: int
    runs: int
    times_s: Array  # (T,)
    maneuver_intervals_s: tuple[tuple[float, float], ...]
    convergence: dict[str, dict[str, Array]]  # segment -> quantity -> (N,) times, inf = never
    detection_delays_s: Array  # (N,)
    rmse_position_m: Array  # (T,) NaN before the first estimate
    rmse_velocity_mps: Array  # (T,)
    counts: dict[str, IntArray]  # per step: see Tally.counts
    error_percentiles: dict[str, dict[str, dict[str, float | None]]]  # phase -> quantity -> p
    nees: Average | None  # None without covariances
    nis: Average
    mode_means: Array | None  # (T, M) of a multiple-model estimator
    mode_names: tuple[str, ...]

    @property
    def tolerances(self) -> dict[str, float]:
        return tolerances(self.cfg.evaluation)

    @functools.cached_property
    def _masks(self) -> tuple[dict[str, BoolArray], dict[str, BoolArray]]:
        return masks(self.maneuver_intervals_s, self.times_s)

    @property
    def segments(self) -> dict[str, BoolArray]:
        return self._masks[0]

    @property
    def phases(self) -> dict[str, BoolArray]:
        return self._masks[1]

    @functools.cached_property
    def maneuver_phases(self) -> dict[str, BoolArray]:
        return maneuver_phases(self.maneuver_intervals_s, self.times_s)

    @property
    def consistency(self) -> Consistency:
        if self.nees is None:
            raise ValueError("NEES needs the covariances: run the filter with store_covariance")
        return Consistency(self.nees, self.nis)


def finish(
    tally: Tally,
    cfg: ScenarioConfig,
    seed: int,
    times_s: Array,
    maneuver_intervals_s: tuple[tuple[float, float], ...],
    mode_names: tuple[str, ...] = (),
) -> ScenarioStats:
    """The statistics of a study's merged tally."""
    n = tally.runs
    segments, phases = masks(maneuver_intervals_s, times_s)
    convergence = {
        seg: {
            key.rsplit("/", 1)[1]: v
            for key, v in tally.per_run.items()
            if key.startswith(f"convergence/{seg}/")
        }
        for seg in segments
    }
    sq_pos, sq_vel = tally.total("sq_position"), tally.total("sq_velocity")
    if sq_pos is None or sq_vel is None:
        raise ValueError("a tally without squared errors")

    def average(name: str, dof: int) -> Average | None:
        sums = tally.total(name)
        if sums is None:
            return None
        return average_from_sums(sums, tally.counts[f"{name}_defined"], n, dof, phases)

    nis = average("nis", MEAS_DIM)
    if nis is None:
        raise ValueError("a tally without NIS")
    modes = tally.total("modes")
    percentiles: dict[str, dict[str, dict[str, float | None]]] = {}
    for key, histogram in tally.histograms.items():
        phase, q = key.split("/")
        percentiles.setdefault(phase, {})[q] = percentiles_of(histogram)
    return ScenarioStats(
        cfg, seed, n, times_s, maneuver_intervals_s, convergence,
        tally.per_run["detection_delay_s"], np.sqrt(sq_pos / n), np.sqrt(sq_vel / n),
        tally.counts, percentiles, average("nees", STATE_DIM), nis,
        None if modes is None else modes / n, mode_names,
    )  # fmt: skip


def stats_of(result: ScenarioResult) -> ScenarioStats:
    """The statistics of a result held whole: its runs' tally, finished."""
    return finish(
        tally_of(result),
        result.cfg,
        result.seed,
        result.truth.times_s,
        result.truth.maneuver_intervals_s,
        result.estimates.mode_names if result.estimates.mode_probabilities is not None else (),
    )
