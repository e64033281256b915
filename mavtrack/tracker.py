"""Tracks: the pure filter composed with initiation and the maneuver detector, per target.

Time is an argument: nothing here reads a clock, so a replay gives the live numbers. The
observer's position comes in with each measurement (interpolated by the caller); a track turns
consecutive positions into the observer displacement of the control input (25).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .filter import FilterParams, FilterState, StepReport, start, step
from .filter.ekf import predict_relative
from .filter.health import healthy
from .filter.imm import ImmParams, ImmReport, ImmState, imm_predict_modes, imm_start, imm_step
from .filter.initiation import single_point, two_point
from .filter.models import Array


class TrackStatus(IntEnum):
    """Same values as the dialect's MAVTRACK_TRACK_STATUS."""

    INITIATING = 0  # waiting for the second measurement of a two-point start
    TRACKING = 1
    COASTING = 2
    LOST = 3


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
    mode_probabilities: tuple[float, ...] = ()  # the IMM's, in its modes' order; () for "paper"


@dataclass(frozen=True)
class _Pending:
    time_s: float
    z: Array
    r: Array
    observer_enu_m: Array
    rotation: Array | None


class Track:
    """One target. ``process`` fuses measurements in time order.

    With ``imm`` the estimator is the interacting multiple model (same measurement model,
    gate, window and initiation); without it, the paper's EKF.
    """

    def __init__(self, params: FilterParams, imm: ImmParams | None = None) -> None:
        self.params = params
        self.imm = imm
        self._state: FilterState | ImmState | None = None
        self._pending: _Pending | None = None
        self._last_time_s = 0.0
        self._last_observer_enu_m = np.zeros(3)
        self.update_count = 0
        self.status = TrackStatus.INITIATING

    @property
    def state(self) -> FilterState | ImmState | None:
        return self._state

    @property
    def last_time_s(self) -> float | None:
        if self._state is not None:
            return self._last_time_s
        return self._pending.time_s if self._pending is not None else None

    def process(
        self,
        time_s: float,
        z: Array,
        r: Array,
        observer_enu_m: Array,
        sensor_rotation: Array | None = None,
    ) -> TrackOutput:
        """Fuse one measurement taken at ``time_s`` (later than the last one)."""
        z = np.asarray(z, dtype=np.float64)
        observer_enu_m = np.asarray(observer_enu_m, dtype=np.float64)
        if self._state is None:
            return self._initiate(time_s, z, r, observer_enu_m, sensor_rotation)
        dt_s = time_s - self._last_time_s
        displacement = observer_enu_m - self._last_observer_enu_m
        modes: tuple[float, ...] = ()
        rep: StepReport | ImmReport
        if isinstance(self._state, ImmState):
            assert self.imm is not None
            self._state, irep = imm_step(
                self._state, dt_s, z, r, displacement, self.imm, sensor_rotation
            )
            modes = tuple(irep.mode_probabilities.tolist())
            rep = irep
        else:
            self._state, rep = step(
                self._state, dt_s, z, r, displacement, self.params, sensor_rotation
            )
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
            modes,
        )

    def healthy(self) -> bool:
        """The filter's state is finite and its covariance symmetric positive definite."""
        return self._state is None or healthy(self._state.x, self._state.p)

    def predicted(self, time_s: float, observer_enu_m: Array, status: TrackStatus) -> TrackOutput:
        """The estimate carried forward to ``time_s`` without a measurement (nothing stored)."""
        if self._state is None:
            raise ValueError("no state to predict from")
        dt = time_s - self._last_time_s
        displacement = observer_enu_m - self._last_observer_enu_m
        modes: tuple[float, ...] = ()
        if isinstance(self._state, ImmState):
            assert self.imm is not None
            x, p, mix = imm_predict_modes(self._state, dt, displacement, self.imm)
            modes = tuple(mix.tolist())  # the mode mix predicted to time_s
        else:
            w = self.params.sigma_w_mps2**2  # nominal Q: no fudge factor on a coast
            x, p = predict_relative(self._state.x, self._state.p, dt, w, displacement)
        self.status = status
        nan = float("nan")
        return TrackOutput(
            time_s, status, x, p, nan, nan, False, False, False, self.update_count, modes
        )

    def _initiate(
        self, time_s: float, z: Array, r: Array, observer_enu_m: Array, rotation: Array | None
    ) -> TrackOutput:
        first = self._pending
        if self.params.initiation == "two_point":
            if first is None or time_s <= first.time_s:
                # the first of two: report a position-only estimate (at rest, wide velocity)
                self._pending = _Pending(time_s, z, r, observer_enu_m, rotation)
                x, p = single_point(z, r, self.params.init_speed_sigma_mps, rotation)
                self.update_count = 1
                return self._initiation_output(time_s, TrackStatus.INITIATING, x, p)
            x, p = two_point(
                first.z,
                first.r,
                z,
                r,
                time_s - first.time_s,
                observer_enu_m - first.observer_enu_m,
                (first.rotation, rotation),
            )
            self.update_count = 2
        else:
            x, p = single_point(z, r, self.params.init_speed_sigma_mps, rotation)
            self.update_count = 1
        self._state = (
            imm_start(x, p, self.imm) if self.imm is not None else start(x, p, self.params)
        )
        self._pending = None
        self._last_time_s, self._last_observer_enu_m = time_s, observer_enu_m
        modes: tuple[float, ...] = ()
        if isinstance(self._state, ImmState):  # the IMM starts at its chain's stationary mix
            modes = tuple(self._state.mode_probabilities.tolist())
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
