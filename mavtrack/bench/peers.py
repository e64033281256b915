"""The paper's EKF written for FilterPy and for Stone Soup, the two peers of ``mavtrack bench``.

Each peer runs the plain EKF predict+update with the paper's models (24)-(41): the same
transition, the same white-acceleration plant noise Q, the same control input (minus the
observer's displacement), the same range-bearing-elevation measurement and noise R. Neither
has the maneuver window or the outlier gate; see :mod:`mavtrack.bench.filterstep` for how
mavtrack is run so that the comparison is like for like.

The peers are imported lazily, inside the functions, so that ``mavtrack`` imports without them
(they come with the optional ``bench`` extra).

FilterPy (``ExtendedKalmanFilter``): state and measurement in our order, column vectors; the
Jacobian and h written as a FilterPy user writes them (scalar math, one small array); the
control input through ``B`` (6x3) and ``u`` (the displacement); the bearing residual wrapped.

Stone Soup (``ExtendedKalmanPredictor`` / ``ExtendedKalmanUpdater`` with
``CartesianToElevationBearingRange``): its measurement vector is ``[elevation, bearing,
range]`` with the bearing ``atan2(y, x)`` counter-clockwise from its x axis and the elevation
``asin(z / r)`` above its x-y plane. Mapping its (x, y, z) to our (north, east, up), i.e. state
indices (4, 3, 5), turns its bearing into ours, ``atan2(Rx, Ry)`` clockwise from north, and its
elevation into ours, ``atan2(Rz, Rxy)``. The transition is a small ``LinearGaussianTransitionModel``
with our F(dt) and Q(dt) (Stone Soup's own ``ConstantVelocity`` integrates continuous white
noise, a different Q); the control input is a ``LinearControlModel``. The updater uses the
Joseph form and symmetrizes, as mavtrack does. Stone Soup's model linearizes by finite
differences (its ``jacobian``), which agrees with the analytic Jacobian to about 1e-8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any, Final

import numpy as np

from mavtrack.filter.models import (
    Array,
    process_noise,
    transition_matrix,
    wrap_angle_rad,
)

EPOCH = datetime(2000, 1, 1)  # Stone Soup needs datetimes; the scenario's t = 0


@dataclass(frozen=True)
class StepInputs:
    """One track's measurements and what the filter needs besides them.

    times_s (T,); z (T, 3) [range_m, bearing_rad, elevation_rad]; r (3, 3) the measurement
    noise (constant here); displacement_enu_m (T, 3): the observer's displacement over the step
    ending at each measurement (row 0 unused); x0 (6,), p0 (6, 6): the track at index k0.
    """

    times_s: Array
    z: Array
    r: Array
    displacement_enu_m: Array
    x0: Array
    p0: Array
    k0: int
    sigma_w_mps2: float

    @property
    def steps(self) -> range:
        return range(self.k0 + 1, self.z.shape[0])

    @property
    def dts(self) -> list[float]:
        """The step ending at each measurement (s); 0 for the first."""
        return [0.0, *np.diff(self.times_s).tolist()]

    def columns(self) -> tuple[list[Array], list[Array]]:
        """z and the displacement of every step as (3, 1) columns, FilterPy's shape."""
        return (
            [zk.reshape(3, 1).copy() for zk in self.z],
            [d.reshape(3, 1).copy() for d in self.displacement_enu_m],
        )


# b (25) = B u with u the observer's displacement: minus it, in the position rows
CONTROL_B: Final = np.vstack([np.zeros((3, 3)), -np.eye(3)])
CONTROL_B.setflags(write=False)


# -- FilterPy ----------------------------------------------------------------------------------


def filterpy_ekf(ekf_class: Any, inputs: StepInputs) -> Any:
    """A FilterPy EKF (of ``ekf_class``) at the inputs' start, with their R and our B."""
    kf = ekf_class(dim_x=6, dim_z=3, dim_u=3)
    kf.x = inputs.x0.reshape(6, 1).copy()
    kf.P = inputs.p0.copy()
    kf.R = inputs.r.copy()
    kf.B = CONTROL_B.copy()
    return kf


def _filterpy_hx(x: Array) -> Array:
    rx, ry, rz = float(x[3, 0]), float(x[4, 0]), float(x[5, 0])
    rxy = math.hypot(rx, ry)
    return np.array([[math.sqrt(rxy * rxy + rz * rz)], [math.atan2(rx, ry)], [math.atan2(rz, rxy)]])


def _filterpy_h_jacobian(x: Array) -> Array:
    rx, ry, rz = float(x[3, 0]), float(x[4, 0]), float(x[5, 0])
    rxy2 = rx * rx + ry * ry
    rxy = math.sqrt(rxy2)
    r2 = rxy2 + rz * rz
    r = math.sqrt(r2)
    return np.array(
        [
            [0.0, 0.0, 0.0, rx / r, ry / r, rz / r],
            [0.0, 0.0, 0.0, ry / rxy2, -rx / rxy2, 0.0],
            [0.0, 0.0, 0.0, -rx * rz / (r2 * rxy), -ry * rz / (r2 * rxy), rxy / r2],
        ]
    )


def _filterpy_residual(z: Array, z_pred: Array) -> Array:
    nu = z - z_pred
    nu[1, 0] = float(wrap_angle_rad(nu[1, 0]))
    return nu


class FilterPyRunner:
    """FilterPy's ``ExtendedKalmanFilter`` over the inputs, one predict+update per measurement."""

    name = "filterpy"

    def __init__(self, inputs: StepInputs) -> None:
        from filterpy.kalman import ExtendedKalmanFilter

        self.inputs = inputs
        self._ekf_class = ExtendedKalmanFilter
        self.zs, self.us = inputs.columns()
        dts = inputs.dts
        # F(dt) and Q(dt) built once per distinct step, as a FilterPy user with a fixed rate does
        models = {dt: (transition_matrix(dt), process_noise(dt, inputs.sigma_w_mps2)) for dt in dts}
        self.fq = [models[dt] for dt in dts]

    def new_filter(self) -> Any:
        return filterpy_ekf(self._ekf_class, self.inputs)

    def run(self) -> tuple[Array, Array]:
        """x (T, 6) and P (T, 6, 6) after each step (NaN before k0)."""
        kf = self.new_filter()
        n = self.inputs.z.shape[0]
        xs, ps = np.full((n, 6), np.nan), np.full((n, 6, 6), np.nan)
        for k in self.inputs.steps:
            self.step(kf, k)
            xs[k], ps[k] = kf.x[:, 0], kf.P
        return xs, ps

    def time_all(self) -> None:
        kf = self.new_filter()
        for k in self.inputs.steps:
            self.step(kf, k)

    def step(self, kf: Any, k: int) -> None:
        kf.F, kf.Q = self.fq[k]
        kf.predict(u=self.us[k])
        kf.update(
            self.zs[k],
            _filterpy_h_jacobian,
            _filterpy_hx,
            R=self.inputs.r,
            residual=_filterpy_residual,
        )


# -- Stone Soup --------------------------------------------------------------------------------


def _stonesoup_transition_model(sigma_w_mps2: float) -> Any:
    from stonesoup.base import Property
    from stonesoup.models.base import TimeVariantModel
    from stonesoup.models.transition.linear import LinearGaussianTransitionModel
    from stonesoup.types.array import CovarianceMatrix

    class RelativeWhiteAcceleration(LinearGaussianTransitionModel, TimeVariantModel):  # type: ignore[misc]
        """The paper's transition (24) and plant noise (26)-(30) on [v, R]."""

        sigma_w: float = Property(doc="white-acceleration noise, 1 sigma (m/s^2)")

        @property
        def ndim_state(self) -> int:
            return 6

        def matrix(self, time_interval: timedelta, **kwargs: Any) -> Array:
            return transition_matrix(time_interval.total_seconds())

        def covar(self, time_interval: timedelta, **kwargs: Any) -> Any:
            return CovarianceMatrix(process_noise(time_interval.total_seconds(), self.sigma_w))

    return RelativeWhiteAcceleration(sigma_w=sigma_w_mps2)


def _analytic_model_class(base: Any) -> Any:
    """Stone Soup's elevation-bearing-range model with the analytic Jacobian (40).

    Its rows in Stone Soup's order [elevation, bearing, range]; columns in the state's order.
    With the default offsets (none) and the mapping (Ry, Rx, Rz) it is our H, rows reversed.
    """

    class AnalyticElevationBearingRange(base):  # type: ignore[misc]
        def jacobian(self, state: Any, **kwargs: Any) -> Array:
            x = np.asarray(state.state_vector, dtype=np.float64)
            return _filterpy_h_jacobian(x)[::-1].copy()

    return AnalyticElevationBearingRange


class StoneSoupRunner:
    """Stone Soup's extended Kalman predictor and updater over the inputs."""

    name = "stonesoup"

    def __init__(self, inputs: StepInputs, analytic_jacobian: bool = True) -> None:
        from stonesoup.models.control.linear import LinearControlModel
        from stonesoup.models.measurement.nonlinear import CartesianToElevationBearingRange
        from stonesoup.predictor.kalman import ExtendedKalmanPredictor
        from stonesoup.types.angle import Bearing, Elevation
        from stonesoup.types.array import StateVector
        from stonesoup.types.detection import Detection
        from stonesoup.types.hypothesis import SingleHypothesis
        from stonesoup.types.state import GaussianState, State
        from stonesoup.updater.kalman import ExtendedKalmanUpdater

        self.inputs = inputs
        r = inputs.r
        # Stone Soup's measurement order is [elevation, bearing, range]
        model_class = (
            _analytic_model_class(CartesianToElevationBearingRange)
            if analytic_jacobian
            else CartesianToElevationBearingRange
        )
        self.measurement_model = model_class(
            ndim_state=6,
            mapping=(4, 3, 5),  # its x, y, z = our north, east, up: its bearing is ours
            noise_covar=np.diag([r[2, 2], r[1, 1], r[0, 0]]),
        )
        control = LinearControlModel(
            control_matrix=CONTROL_B.copy(),
            control_noise=np.zeros((3, 3)),
        )
        self.predictor = ExtendedKalmanPredictor(
            _stonesoup_transition_model(inputs.sigma_w_mps2), control_model=control
        )
        self.updater = ExtendedKalmanUpdater(
            self.measurement_model, use_joseph_cov=True, force_symmetric_covariance=True
        )
        self.timestamps = [EPOCH + timedelta(seconds=float(t)) for t in inputs.times_s]
        self.detections = [
            Detection(
                StateVector([Elevation(zk[2]), Bearing(zk[1]), zk[0]]),
                timestamp=ts,
                measurement_model=self.measurement_model,
            )
            for zk, ts in zip(inputs.z, self.timestamps, strict=True)
        ]
        self.controls = [State(StateVector(d)) for d in inputs.displacement_enu_m]
        self._hypothesis = SingleHypothesis
        self._gaussian_state = GaussianState

    def prior(self) -> Any:
        k0 = self.inputs.k0
        return self._gaussian_state(
            self.inputs.x0.reshape(6, 1).copy(), self.inputs.p0.copy(), self.timestamps[k0]
        )

    def step(self, prior: Any, k: int) -> Any:
        prediction = self.predictor.predict(
            prior, timestamp=self.timestamps[k], control_input=self.controls[k]
        )
        return self.updater.update(self._hypothesis(prediction, self.detections[k]))

    def time_all(self, stop: int | None = None) -> None:
        state = self.prior()
        for k in self.inputs.steps:
            if stop is not None and k >= stop:
                break
            state = self.step(state, k)

    def run(self, stop: int | None = None) -> tuple[Array, Array]:
        """x (T, 6) and P (T, 6, 6) after each step up to ``stop`` (NaN elsewhere)."""
        n = self.inputs.z.shape[0]
        xs, ps = np.full((n, 6), np.nan), np.full((n, 6, 6), np.nan)
        state = self.prior()
        for k in self.inputs.steps:
            if stop is not None and k >= stop:
                break
            state = self.step(state, k)
            xs[k] = np.asarray(state.state_vector, dtype=np.float64)[:, 0]
            ps[k] = np.asarray(state.covar, dtype=np.float64)
        return xs, ps
