"""Track initiation from the first measurement(s): the paper's X(0|0), P(0|0), left open by it.

Any measurement model initiates (its ``position``: the relative position it gives and the
covariance of that); both functions work on one measurement or on a stack.
"""

from __future__ import annotations

import numpy as np

from .linalg import symmetrize
from .measurement import Measurement
from .models import POS, STATE_DIM, VEL, Array
from .params import FilterParams


def single_point(measurement: Measurement, speed_sigma_mps: float) -> tuple[Array, Array]:
    """Position from one measurement; velocity zero with ``speed_sigma_mps`` per axis."""
    pos, cov = measurement.model.position(measurement.z, measurement.r)
    shape = pos.shape[:-1]
    x = np.zeros((*shape, STATE_DIM))
    x[..., POS] = pos
    p = np.zeros((*shape, STATE_DIM, STATE_DIM))
    p[..., VEL, VEL] = speed_sigma_mps**2 * np.eye(3)
    p[..., POS, POS] = cov
    return x, p


def two_point(
    first: Measurement, second: Measurement, dt_s: float, observer_displacement_enu_m: Array
) -> tuple[Array, Array]:
    """Two-point differencing (Bar-Shalom) at the time of the second measurement.

    Target velocity = (relative displacement + observer displacement) / dt, since the
    relative position moves by the target's motion minus the observer's (25).
    P_pos = P2, P_vel = (P1 + P2) / dt^2, P_vel,pos = P2 / dt (the two conversions independent).
    """
    if dt_s <= 0:
        raise ValueError(f"two-point initiation needs a positive time step, got {dt_s}")
    p1, c1 = first.model.position(first.z, first.r)
    p2, c2 = second.model.position(second.z, second.r)
    shape = p2.shape[:-1]
    x = np.zeros((*shape, STATE_DIM))
    x[..., VEL] = (p2 - p1 + observer_displacement_enu_m) / dt_s
    x[..., POS] = p2
    p = np.zeros((*shape, STATE_DIM, STATE_DIM))
    p[..., VEL, VEL] = (c1 + c2) / dt_s**2
    p[..., VEL, POS] = c2 / dt_s
    p[..., POS, VEL] = c2 / dt_s
    p[..., POS, POS] = c2
    return x, symmetrize(p)


def initiate_runs(
    times_s: Array, measurements: list[Measurement], observer_enu_m: Array, params: FilterParams
) -> tuple[int, Array, Array]:
    """X(0|0), P(0|0) of a stack of runs sharing measurement times: (step of the estimate, x, P).

    ``measurements[k]`` is step k's stack; ``observer_enu_m`` (N, T, 3).
    """
    if params.initiation == "two_point":
        dt_s = float(times_s[1] - times_s[0])
        displacement = observer_enu_m[..., 1, :] - observer_enu_m[..., 0, :]
        x, p = two_point(measurements[0], measurements[1], dt_s, displacement)
        return 1, x, p
    x, p = single_point(measurements[0], params.init_speed_sigma_mps)
    return 0, x, p
