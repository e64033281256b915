"""The information limit: the posterior Cramer-Rao bound (PCRB) of a scenario.

Tichavsky, Muravchik and Nehorai's recursion (IEEE TSP 46(5), 1998) for the Fisher information
``J_k`` of the state at step k, evaluated along a true trajectory given as arrays (for a
scenario, its noise-free truth: the composition root, ``mavtrack.scenario_runs.bound``, draws
it), with the sensor's R and a white-acceleration plant noise ``Q = sigma^2 Gamma Gamma^T``
(26)-(30), the form the simulated truth's own plant noise takes::

    M_k     = F_k^-T J_k F_k^-1                                     (no plant noise)
    J_k+1|k = M_k - M_k Gamma (W^-1 + Gamma^T M_k Gamma)^-1 Gamma^T M_k     (W = sigma^2 I3)
    J_k+1   = J_k+1|k + H_k+1^T R^-1 H_k+1

the information form of a Kalman filter's prediction and update, which needs no prior: it starts
from the first measurement alone, ``J_0 = H_0^T R^-1 H_0`` (rank 3: position only), and the bound
exists from the second measurement on, where the filters' first estimate is. ``F_k`` is the true
motion's own transition: the velocity turns at a constant rate from its true value at k to its
true value at k+1 (Rodrigues' rotation about ``v_k x v_k+1``; exact for a step inside a turn or a
pitch change) and the relative position moves by the integral of that turning velocity.

So the bound is that of an estimator that knows how the target will move, turns included, and
is uncertain only through the measurement noise and the plant noise: no filter that has to find
out about a maneuver can reach it during or just after one; on a straight leg it is the limit.
With ``sigma = 0`` (the paper's targets hold their velocity exactly) it is the deterministic CRB.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..filter.models import (
    POS,
    STATE_DIM,
    VEL,
    measurement_jacobian,
    measurement_noise,
    noise_gain,
)
from .convergence import Array


@dataclass(frozen=True)
class Bound:
    """sqrt of the bound on the mean squared error, per step (NaN where it does not exist)."""

    time_s: Array  # (T,)
    position_m: Array  # (T,) sqrt(trace of the position block of J^-1)
    velocity_mps: Array  # (T,) sqrt(trace of the velocity block)
    covariance: Array  # (T, 6, 6) J^-1
    sigma_w_mps2: float  # the plant noise it was computed with


def _skew(n: Array) -> Array:
    return np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])


def true_transition(v_from: Array, v_to: Array, dt_s: float) -> Array:
    """F (6, 6) of a velocity turning at a constant rate from ``v_from`` to ``v_to`` over dt.

    With the rotation by theta about n (Rodrigues), A(u) = I + sin(u) K + (1 - cos(u)) K^2,
    the velocity block is A(theta) and the position block its integral over the step:
    ``dt (I + (1 - cos th)/th K + (1 - sin th / th) K^2)``. A straight step gives (24).
    """
    f = np.eye(STATE_DIM)
    axis = np.cross(v_from, v_to)
    sin_t, cos_t = float(np.linalg.norm(axis)), float(np.dot(v_from, v_to))
    theta = float(np.arctan2(sin_t, cos_t))
    if theta < 1e-12:
        f[POS, VEL] = dt_s * np.eye(3)
        return f
    scale = float(np.linalg.norm(v_from) * np.linalg.norm(v_to))
    if sin_t <= 1e-12 * scale:
        # reversed within the step (a hover's quantized velocity): the plane of the turn is
        # not in the two velocities; take a level turn (about the vertical), or for a vertical
        # velocity one about east
        axis = np.cross(v_from, [0.0, 0.0, 1.0])
        if float(np.linalg.norm(axis)) <= 1e-12 * float(np.linalg.norm(v_from)):
            axis = np.array([1.0, 0.0, 0.0])
        sin_t = float(np.linalg.norm(axis))
    k = _skew(axis / sin_t)
    f[VEL, VEL] = np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * k @ k
    f[POS, VEL] = dt_s * (
        np.eye(3) + (1.0 - np.cos(theta)) / theta * k + (1.0 - np.sin(theta) / theta) * k @ k
    )
    return f


def posterior_crb(
    times_s: Array,
    target_vel_enu_mps: Array,
    relative_enu_m: Array,
    sensor_sigmas: tuple[float, float, float],
    sigma_w_mps2: float,
) -> Bound:
    """The PCRB along one true trajectory.

    times_s (T,) the measurement times; target_vel_enu_mps (T, 3) the target's true velocity
    and relative_enu_m (T, 3) its true position relative to the observer at those times (the
    observer's own motion is a known input: it carries no information); sensor_sigmas: the
    sensor's 1-sigma (range_m, bearing_rad, elevation_rad); sigma_w_mps2: the plant noise
    (1 sigma, per axis), 0 for the deterministic CRB.
    """
    sigma = float(sigma_w_mps2)
    times = times_s
    v = target_vel_enu_mps
    x = np.concatenate([v, relative_enu_m], axis=-1)
    r_inv = np.linalg.inv(measurement_noise(*sensor_sigmas))
    h = measurement_jacobian(x)
    info = np.swapaxes(h, -1, -2) @ r_inv @ h  # (T, 6, 6): H^T R^-1 H per step
    cov = np.full((times.size, STATE_DIM, STATE_DIM), np.nan)
    j = info[0]
    for k in range(1, times.size):
        dt_s = float(times[k] - times[k - 1])
        f_inv = np.linalg.inv(true_transition(v[k - 1], v[k], dt_s))
        m = f_inv.T @ j @ f_inv
        if sigma > 0:
            g = noise_gain(dt_s)
            inner = np.eye(3) / sigma**2 + g.T @ m @ g
            m = m - m @ g @ np.linalg.solve(inner, g.T @ m)
        j = 0.5 * (m + m.T) + info[k]
        cov[k] = np.linalg.inv(j)
    position = np.sqrt(np.trace(cov[:, POS, POS], axis1=1, axis2=2))
    velocity = np.sqrt(np.trace(cov[:, VEL, VEL], axis1=1, axis2=2))
    return Bound(times, position, velocity, cov, sigma)
