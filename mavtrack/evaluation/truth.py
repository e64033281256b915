"""What evaluation scores against: the true paths of N runs as plain arrays.

No simulator type reaches evaluation: a composition root (``mavtrack.scenario_runs``, the
guidance station's scoring) fills this from whatever produced the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .convergence import Array


@dataclass(frozen=True)
class ScenarioTruth:
    """Truth of N runs stacked on the first axis, on the measurement times.

    ``maneuver_intervals_s``: (start_s, end_s) of every true target maneuver, in time order;
    empty for a target that never maneuvers. The phases (before, during, after, and each
    maneuver) are made of it.
    """

    times_s: Array  # (T,)
    observer_enu_m: Array  # (N, T, 3)
    target_enu_m: Array  # (N, T, 3)
    target_vel_enu_mps: Array  # (N, T, 3)
    maneuver_intervals_s: tuple[tuple[float, float], ...] = ()

    @property
    def relative_enu_m(self) -> Array:
        """(N, T, 3) the target's position relative to the observer: the state's R."""
        rel: Array = self.target_enu_m - self.observer_enu_m
        return rel

    @property
    def state(self) -> Array:
        """(N, T, 6) the true state ``[v, R]`` (22)."""
        out: Array = np.concatenate([self.target_vel_enu_mps, self.relative_enu_m], axis=-1)
        return out
