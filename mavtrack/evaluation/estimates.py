"""What evaluation scores: an estimator's output over N runs as plain arrays.

Whoever produced them (the Monte Carlo estimator, or the estimates a guidance station
received) fills this; evaluation never asks which estimator it was.
"""

from __future__ import annotations

from dataclasses import dataclass

from .convergence import Array, BoolArray


@dataclass(frozen=True)
class Estimates:
    """Per run and step (N, T); NaN (or False) where no estimate exists."""

    x: Array  # (N, T, 6) [v_enu_mps, R_enu_m]
    p: Array | None  # (N, T, 6, 6), or None when not kept
    nis: Array  # (N, T) of the update, NaN without one
    statistic: Array  # (N, T) the maneuver window's statistic d (52), NaN without one
    maneuver: BoolArray  # (N, T) the estimator declared a maneuver
    accepted: BoolArray  # (N, T) the measurement was used
    gated: BoolArray  # (N, T) the measurement was rejected by the gate
    mode_probabilities: Array | None = None  # (N, T, M) of a multiple-model estimator
    mode_names: tuple[str, ...] = ()  # its modes, in the order of the probabilities

    @property
    def runs(self) -> int:
        return int(self.x.shape[0])
