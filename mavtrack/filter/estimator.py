"""The one estimator interface, and the one report of what an estimator decided.

Every method (the paper's EKF, the IMM, the variable-structure IMM) is an object with
``start``, ``predict`` and ``update``; the tracker, the service, replay and the Monte Carlo
driver use only these. The objects hold parameters, never a track: a state goes in and a new
state comes out (FilterPy's function form), on one track (x of shape (6,)) or on a stack of
runs (N, 6) alike. ``update`` returns the posterior and its :class:`Report`.

Which method a configuration asks for is read in one place,
:meth:`mavtrack.config.FilterConfig.estimator`.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, TypeVar

import numpy as np

from .measurement import Measurement
from .models import Array, BoolArray
from .params import FilterParams


class EstimatorState(Protocol):
    """What every estimator's state shows: the estimate and its covariance."""

    @property
    def x(self) -> Array: ...  # (..., 6) [vx, vy, vz, Rx, Ry, Rz], m/s and m, ENU

    @property
    def p(self) -> Array: ...  # (..., 6, 6)


class Report(NamedTuple):
    """What one update decided, the same fields for every estimator (PX4 EKF2's test ratios
    and reject flags, as values). Arrays of the state's leading shape; 0-d for one track.

    nis: the measurement's NIS against the prediction the estimator gates with (49).
    statistic: the paper's sliding-window sum of NIS after this step (52).
    test_ratio: ``statistic / c`` for the window's degrees of freedom: >= 1 is the paper's
        maneuver test firing (the same test in every estimator).
    accepted: fused into the state. gated: refused as a single outlier (NIS above the gate
        while the window had not fired).
    maneuver: the estimator treats the target as maneuvering in its next prediction: the
        paper's filter multiplies Q by its fudge factor, the IMM has most of its probability
        off the straight mode, the VSIMM has its maneuver model group on.
    mode_probabilities: (..., M) after this step, in the estimator's ``mode_names`` order;
        M = 0 for a single-model filter.
    structure_changed: the VSIMM switched its model group on or off in this step.
    """

    nis: Array
    statistic: Array
    test_ratio: Array
    accepted: BoolArray
    gated: BoolArray
    maneuver: BoolArray
    mode_probabilities: Array
    structure_changed: BoolArray


S = TypeVar("S", bound=EstimatorState)


class Estimator(Protocol[S]):
    """start, predict, update: the interface of every estimator (see the module)."""

    @property
    def name(self) -> str: ...

    @property
    def base(self) -> FilterParams:
        """The paper's values every estimator shares: initiation, gate, maneuver window."""
        ...

    @property
    def mode_names(self) -> tuple[str, ...]:
        """The modes of ``mode_probabilities``; () for a single model."""
        ...

    def start(self, x: Array, p: Array) -> S:
        """The state right after initiation at the estimate x, P."""
        ...

    def predict(self, state: S, dt_s: float, observer_displacement_enu_m: Array) -> S:
        """The prior ``dt_s`` ahead, the observer having moved by the displacement (25)."""
        ...

    def update(self, prior: S, measurement: Measurement) -> tuple[S, Report]:
        """Fuse a measurement into the prior: the posterior and what was decided."""
        ...

    def mode_probabilities(self, state: S) -> Array:
        """(..., M) of a state (a prior's are the predicted ones)."""
        ...


def constant(value: bool) -> BoolArray:
    """A read-only 0-d flag, shared between one-track reports."""
    a = np.array(value)
    a.setflags(write=False)
    return a


TRUE, FALSE = constant(True), constant(False)
