"""Measurement models, a role of their own (Stone Soup's ``models/measurement``).

A measurement is its value ``z``, its noise covariance ``r`` and the model that predicts it
from the state: a new kind of sensor is one model, not a new filter. Both models here measure
the relative position only (``H = [0 | H_R]``, zero velocity columns) in three components,
which is what the estimators' update (:func:`mavtrack.filter.ekf.update`) and the maneuver
window's three degrees of freedom per step assume.

- :class:`RangeBearingElevation`: the paper's sensor, eqs (31)-(41), in the sensor's frame;
- :class:`RelativePosition`: a geolocated target fix (a position with its own accuracy, as
  standard MAVLink messages carry them) minus the observer's position, in the tracker's ENU.

Each model predicts over a stack (``linearize``) and for one track in plain floats
(``linearize_one``), and converts a measurement to a relative position with its covariance for
track initiation (``position``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from .linalg import symmetrize
from .models import (
    MIN_HORIZONTAL_RANGE_M,
    Array,
    innovation,
    relative_position_from_measurement,
    relative_position_jacobian,
    sensor_model,
)

_TWO_PI = 2.0 * math.pi
_EYE3 = np.eye(3)
_EYE3.setflags(write=False)

Vec3 = tuple[float, float, float]
Jac9 = tuple[float, float, float, float, float, float, float, float, float]
_IDENTITY9: Jac9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


class MeasurementModel(Protocol):
    """What an estimator needs of a sensor: h(x), its Jacobian's position block, the residual."""

    def linearize(self, x: Array) -> tuple[Array, Array]:
        """(h(x) (..., 3), dh/dR (..., 3, 3)) for a stack of states (..., 6)."""
        ...

    def residual(self, z: Array, z_pred: Array) -> Array:
        """z - h(x), wrapped where a component is an angle."""
        ...

    def linearize_one(self, x: Array) -> tuple[Vec3, Array]:
        """:meth:`linearize` for one state (6,): h(x) as floats, dh/dR (3, 3)."""
        ...

    def residual_one(self, z: Vec3, z_pred: Vec3) -> Vec3: ...

    def linearize_floats(self, rx: float, ry: float, rz: float) -> tuple[Vec3, Jac9]:
        """:meth:`linearize_one` from the relative position, dh/dR's 9 entries row by row."""
        ...

    def innovation_floats(self, z: Vec3, rx: float, ry: float, rz: float) -> tuple[Vec3, Jac9]:
        """(residual_one(z, h), dh/dR) at the relative position: one call for the update."""
        ...

    def position(self, z: Array, r: Array) -> tuple[Array, Array]:
        """The relative position (m, tracker ENU) the measurement gives, and its covariance."""
        ...

    def take(self, index: int) -> MeasurementModel:
        """The model of one run of a stack (itself when it has no per-run values)."""
        ...

    def expand(self) -> MeasurementModel:
        """The model with a mode axis before its per-run values (for an IMM's stack)."""
        ...


@dataclass(frozen=True)
class RangeBearingElevation:
    """The paper's sensor: ``z = [range_m, bearing_rad, elevation_rad]``, (31)-(41).

    ``rotation`` C (..., 3, 3) turns the tracker's ENU into the sensor's local ENU (the
    observer's own north and vertical); None when the two coincide (the offline scenarios).
    """

    rotation: Array | None = None

    def linearize(self, x: Array) -> tuple[Array, Array]:
        z_pred, h = sensor_model(x, self.rotation)
        return z_pred, np.ascontiguousarray(h[..., 3:])

    def residual(self, z: Array, z_pred: Array) -> Array:
        return innovation(z, z_pred)

    def linearize_one(self, x: Array) -> tuple[Vec3, Array]:
        """h (35)-(37) and H (40) as :func:`mavtrack.filter.models.sensor_model`, in floats."""
        rx, ry, rz = x[3:].tolist()
        z_pred, h = self.linearize_floats(rx, ry, rz)
        return z_pred, np.array(h).reshape(3, 3)

    def linearize_floats(self, rx: float, ry: float, rz: float) -> tuple[Vec3, Jac9]:
        rotation = self.rotation
        if rotation is None:
            sx, sy, sz = rx, ry, rz
        else:
            (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = rotation.tolist()
            sx = c00 * rx + c01 * ry + c02 * rz
            sy = c10 * rx + c11 * ry + c12 * rz
            sz = c20 * rx + c21 * ry + c22 * rz
        rxy = math.hypot(sx, sy)
        z_pred = (math.sqrt(rxy * rxy + sz * sz), math.atan2(sx, sy), math.atan2(sz, rxy))
        # H (40), evaluated at the horizontal distance floored as measurement_jacobian does
        hxy = max(rxy, MIN_HORIZONTAL_RANGE_M)
        hxy2 = hxy * hxy
        r2 = hxy2 + sz * sz
        rr = math.sqrt(r2)
        j00, j01, j02 = sx / rr, sy / rr, sz / rr
        j10, j11 = sy / hxy2, -sx / hxy2
        j20, j21, j22 = -sx * sz / (r2 * hxy), -sy * sz / (r2 * hxy), hxy / r2
        if rotation is None:
            return z_pred, (j00, j01, j02, j10, j11, 0.0, j20, j21, j22)
        return z_pred, (  # H_s C
            j00 * c00 + j01 * c10 + j02 * c20,
            j00 * c01 + j01 * c11 + j02 * c21,
            j00 * c02 + j01 * c12 + j02 * c22,
            j10 * c00 + j11 * c10,
            j10 * c01 + j11 * c11,
            j10 * c02 + j11 * c12,
            j20 * c00 + j21 * c10 + j22 * c20,
            j20 * c01 + j21 * c11 + j22 * c21,
            j20 * c02 + j21 * c12 + j22 * c22,
        )

    def innovation_floats(self, z: Vec3, rx: float, ry: float, rz: float) -> tuple[Vec3, Jac9]:
        z_pred, h = self.linearize_floats(rx, ry, rz)
        return (
            z[0] - z_pred[0],
            math.pi - (math.pi - (z[1] - z_pred[1])) % _TWO_PI,
            z[2] - z_pred[2],
        ), h

    def residual_one(self, z: Vec3, z_pred: Vec3) -> Vec3:
        """nu (50), the bearing wrapped into (-pi, pi]."""
        return (
            z[0] - z_pred[0],
            math.pi - (math.pi - (z[1] - z_pred[1])) % _TWO_PI,
            z[2] - z_pred[2],
        )

    def position(self, z: Array, r: Array) -> tuple[Array, Array]:
        """Relative position converted from z and its covariance ``J R J^T``, in the state's
        frame: with the rotation C both are turned back, ``C^T p``, ``C^T J R J^T C``."""
        pos = relative_position_from_measurement(z)
        j = relative_position_jacobian(z)
        if self.rotation is not None:
            ct = np.swapaxes(self.rotation, -1, -2)
            pos = np.einsum("...ij,...j->...i", ct, pos)
            j = ct @ j
        cov: Array = symmetrize(j @ r @ np.swapaxes(j, -1, -2))
        return pos, cov

    def take(self, index: int) -> RangeBearingElevation:
        if self.rotation is None or self.rotation.ndim == 2:
            return self
        return RangeBearingElevation(self.rotation[index])

    def expand(self) -> RangeBearingElevation:
        if self.rotation is None or self.rotation.ndim == 2:
            return self
        return RangeBearingElevation(self.rotation[..., None, :, :])


@dataclass(frozen=True)
class RelativePosition:
    """A geolocated target fix as a measurement: ``z`` = the target's position minus the
    observer's (m, tracker ENU), ``r`` its covariance (the fix's own accuracy; the observer's
    GPS error, metres against the fix's tens, is not added). h(x) = R, H = [0 | I]: linear, so
    the EKF update is the Kalman filter's."""

    def linearize(self, x: Array) -> tuple[Array, Array]:
        return x[..., 3:], np.broadcast_to(_EYE3, (*x.shape[:-1], 3, 3))

    def residual(self, z: Array, z_pred: Array) -> Array:
        return np.asarray(z, dtype=np.float64) - z_pred

    def linearize_one(self, x: Array) -> tuple[Vec3, Array]:
        rx, ry, rz = x[3:].tolist()
        return (rx, ry, rz), _EYE3

    def linearize_floats(self, rx: float, ry: float, rz: float) -> tuple[Vec3, Jac9]:
        return (rx, ry, rz), _IDENTITY9

    def innovation_floats(self, z: Vec3, rx: float, ry: float, rz: float) -> tuple[Vec3, Jac9]:
        return (z[0] - rx, z[1] - ry, z[2] - rz), _IDENTITY9

    def residual_one(self, z: Vec3, z_pred: Vec3) -> Vec3:
        return (z[0] - z_pred[0], z[1] - z_pred[1], z[2] - z_pred[2])

    def position(self, z: Array, r: Array) -> tuple[Array, Array]:
        return np.asarray(z, dtype=np.float64).copy(), symmetrize(np.asarray(r, dtype=np.float64))

    def take(self, index: int) -> RelativePosition:
        return self

    def expand(self) -> RelativePosition:
        return self


class Measurement(NamedTuple):
    """One measurement (or a stack, one per run): value, noise covariance, model."""

    z: Array  # (..., 3)
    r: Array  # (..., 3, 3)
    model: MeasurementModel

    def take(self, index: int) -> Measurement:
        """Run ``index`` of a stacked measurement."""
        return Measurement(self.z[index], self.r[index], self.model.take(index))


def range_bearing_elevation(z: Array, r: Array, rotation: Array | None = None) -> Measurement:
    """The paper's measurement: ``[range_m, bearing_rad, elevation_rad]`` with its R."""
    return Measurement(
        np.asarray(z, dtype=np.float64),
        np.asarray(r, dtype=np.float64),
        RangeBearingElevation(rotation),
    )


def relative_position(position_enu_m: Array, covariance_enu_m2: Array) -> Measurement:
    """A target fix relative to the observer (tracker ENU, m) with its covariance (m^2)."""
    return Measurement(
        np.asarray(position_enu_m, dtype=np.float64),
        np.asarray(covariance_enu_m2, dtype=np.float64),
        RelativePosition(),
    )
