"""Tracks: an estimator composed with initiation, per target.

Time is an argument: nothing here reads a clock, so a replay gives the live numbers. The
observer's position comes in with each measurement (interpolated by the caller); a track turns
consecutive positions into the observer displacement of the control input (25). The track holds
any estimator of :mod:`mavtrack.filter.estimator` and never asks which one; a measurement is any
of :mod:`mavtrack.filter.measurement` (a track fuses range/bearing/elevation and position fixes
alike).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .filter.estimator import Estimator
from .filter.health import healthy
from .filter.initiation import single_point, two_point
from .filter.measurement import Measurement
from .filter.models import Array
from .track_status import TrackStatus

__all__ = ["Track", "TrackOutput", "TrackStatus"]


@dataclass(frozen=True)
class TrackOutput:
    """What one measurement did to the track: the estimate and the decisions behind it."""

    time_s: float
    status: TrackStatus
    x: Array  # [vx, vy, vz, Rx, Ry, Rz] after this measurement, m/s and m, tracker ENU
    p: Array  # 6x6 covariance of x
    nis: float  # NaN at initiation
    statistic: float  # window sum; NaN at initiation
    maneuver: bool
    accepted: bool
    gated: bool
    update_count: int  # measurements fused so far, initiation included
    mode_probabilities: tuple[float, ...] = ()  # in the estimator's modes' order; () for one
    structure_changed: bool = False  # the estimator switched its model group


@dataclass(frozen=True)
class _Pending:
    time_s: float
    measurement: Measurement
    observer_enu_m: Array


class Track:
    """One target. ``process`` fuses measurements in time order with ``estimator``."""

    def __init__(self, estimator: Estimator[Any]) -> None:
        self.estimator = estimator
        self._state: Any = None
        self._pending: _Pending | None = None
        self._last_time_s = 0.0
        self._last_observer_enu_m = np.zeros(3)
        self.update_count = 0
        self.status = TrackStatus.INITIATING
        # a measurement flagged simulated went into it (set by the service): so are its estimates
        self.simulated = False

    @property
    def state(self) -> Any:
        """The estimator's state (None before initiation)."""
        return self._state

    @property
    def last_time_s(self) -> float | None:
        if self._state is not None:
            return self._last_time_s
        return self._pending.time_s if self._pending is not None else None

    def process(
        self, time_s: float, measurement: Measurement, observer_enu_m: Array
    ) -> TrackOutput:
        """Fuse one measurement taken at ``time_s`` (later than the last one)."""
        observer_enu_m = np.asarray(observer_enu_m, dtype=np.float64)
        if self._state is None:
            return self._initiate(time_s, measurement, observer_enu_m)
        est = self.estimator
        prior = est.predict(
            self._state, time_s - self._last_time_s, observer_enu_m - self._last_observer_enu_m
        )
        self._state, rep = est.update(prior, measurement)
        self._last_time_s, self._last_observer_enu_m = time_s, observer_enu_m
        self.update_count += int(rep.accepted)
        self.status = TrackStatus.TRACKING
        return TrackOutput(
            time_s,
            self.status,
            self._state.x,
            self._state.p,
            float(rep.nis),
            float(rep.statistic),
            bool(rep.maneuver),
            bool(rep.accepted),
            bool(rep.gated),
            self.update_count,
            tuple(rep.mode_probabilities.tolist()),
            bool(rep.structure_changed),
        )

    def healthy(self) -> bool:
        """The estimator's state is finite and its covariance symmetric positive definite."""
        return self._state is None or healthy(self._state.x, self._state.p)

    def predicted(self, time_s: float, observer_enu_m: Array, status: TrackStatus) -> TrackOutput:
        """The estimate carried forward to ``time_s`` without a measurement (nothing stored):
        the estimator's own prediction, the one its next update would start from (the paper's
        filter inflates Q while a maneuver is declared, as it would for that update)."""
        if self._state is None:
            raise ValueError("no state to predict from")
        prior = self.estimator.predict(
            self._state, time_s - self._last_time_s, observer_enu_m - self._last_observer_enu_m
        )
        self.status = status
        nan = float("nan")
        modes = tuple(self.estimator.mode_probabilities(prior).tolist())
        return TrackOutput(
            time_s,
            status,
            prior.x,
            prior.p,
            nan,
            nan,
            False,
            False,
            False,
            self.update_count,
            modes,
        )

    def _initiate(
        self, time_s: float, measurement: Measurement, observer_enu_m: Array
    ) -> TrackOutput:
        base = self.estimator.base
        first = self._pending
        if base.initiation == "two_point":
            if first is None or time_s <= first.time_s:
                # the first of two: report a position-only estimate (at rest, wide velocity)
                self._pending = _Pending(time_s, measurement, observer_enu_m)
                x, p = single_point(measurement, base.init_speed_sigma_mps)
                self.update_count = 1
                return self._initiation_output(time_s, TrackStatus.INITIATING, x, p)
            x, p = two_point(
                first.measurement,
                measurement,
                time_s - first.time_s,
                observer_enu_m - first.observer_enu_m,
            )
            self.update_count = 2
        else:
            x, p = single_point(measurement, base.init_speed_sigma_mps)
            self.update_count = 1
        self._state = self.estimator.start(x, p)
        self._pending = None
        self._last_time_s, self._last_observer_enu_m = time_s, observer_enu_m
        modes = tuple(self.estimator.mode_probabilities(self._state).tolist())
        return self._initiation_output(time_s, TrackStatus.TRACKING, x, p, modes)

    def _initiation_output(
        self,
        time_s: float,
        status: TrackStatus,
        x: Array,
        p: Array,
        modes: tuple[float, ...] = (),
    ) -> TrackOutput:
        nan = float("nan")
        return TrackOutput(
            time_s, status, x, p, nan, nan, False, True, False, self.update_count, modes
        )
