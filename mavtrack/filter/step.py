"""One cycle of the paper's filter: predict, gate, update, maneuver test.

``step`` is pure: it takes the filter's state and a measurement and returns the new state and a
report of what it decided (PX4 EKF2's test ratios and reject flags, as values). It works on a
single track or on a stack of Monte Carlo runs; the two are separate code paths for speed (one
track in plain floats where numpy's call overhead would dominate, a stack in whole-array
operations) that compute the same equations and agree to rounding, which is what makes the
batched path and the one-run path give the same numbers (tests/filter/test_batch.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import maneuver
from .ekf import predict_relative, update
from .models import Array, BoolArray
from .params import FilterParams


class FilterState(NamedTuple):
    x: Array  # (..., 6) [vx, vy, vz, Rx, Ry, Rz], m/s and m, ENU
    p: Array  # (..., 6, 6)
    window: maneuver.Window  # last NIS values
    maneuver: BoolArray  # (...) declared after the last update (scales the next Q)


class StepReport(NamedTuple):
    nis: Array  # this measurement's NIS against the prediction (49)
    statistic: Array  # window sum d (52) after this step
    maneuver: BoolArray  # d >= c after this step
    accepted: BoolArray  # fused into the state
    gated: BoolArray  # rejected as a single outlier (NIS above the gate, no maneuver declared)
    q_scale: Array  # the factor Q was multiplied by in this step's prediction


def start(x: Array, p: Array, params: FilterParams) -> FilterState:
    """Filter state right after initiation: an empty window, no maneuver."""
    shape = x.shape[:-1]
    return FilterState(
        x, p, maneuver.empty_window(params.window, shape), np.zeros(shape, dtype=bool)
    )


def step(
    state: FilterState,
    dt_s: float,
    z: Array,
    r: Array,
    observer_displacement_enu_m: Array,
    params: FilterParams,
    sensor_rotation: Array | None = None,
) -> tuple[FilterState, StepReport]:
    """Advance by ``dt_s`` (the time since the last measurement) and fuse ``z``.

    The gate protects the state, the window watches the sensor: every NIS enters the window,
    gated or not, so that the onset of a turn (a run of large innovations) is declared a
    maneuver instead of being rejected measurement after measurement. While a maneuver is
    declared the gate is open and the inflated Q lets the estimate follow.
    """
    displacement = np.asarray(observer_displacement_enu_m, dtype=np.float64)
    if state.x.ndim == 1:
        return _step_one(state, dt_s, z, r, displacement, params, sensor_rotation)
    q_scale = np.where(state.maneuver, params.fudge_factor, 1.0)
    x_pred, p_pred = predict_relative(
        state.x, state.p, dt_s, params.sigma_w_mps2**2 * q_scale, displacement
    )
    upd = update(x_pred, p_pred, z, r, sensor_rotation)
    gated = (upd.nis > params.gate_nis) & ~state.maneuver
    accepted = ~gated
    x = np.where(accepted[..., None], upd.x, x_pred)
    p = np.where(accepted[..., None, None], upd.p, p_pred)
    window = maneuver.push(state.window, upd.nis)
    declared = maneuver.declared(window, params.thresholds)
    report = StepReport(upd.nis, maneuver.statistic(window), declared, accepted, gated, q_scale)
    return FilterState(x, p, window, declared), report


def _step_one(
    state: FilterState,
    dt_s: float,
    z: Array,
    r: Array,
    displacement: Array,
    params: FilterParams,
    sensor_rotation: Array | None,
) -> tuple[FilterState, StepReport]:
    """:func:`step` for one track: the same decisions, with Python scalars for the flags and
    the window (numpy's per-call overhead on 0-d arrays would be most of the step's time)."""
    in_maneuver = bool(state.maneuver)
    q_scale = params.fudge_factor if in_maneuver else 1.0
    x_pred, p_pred = predict_relative(
        state.x, state.p, dt_s, params.sigma_w_mps2**2 * q_scale, displacement
    )
    upd = update(x_pred, p_pred, z, r, sensor_rotation)
    nis = float(upd.nis)
    gated = nis > params.gate_nis and not in_maneuver
    x, p = (x_pred, p_pred) if gated else (upd.x, upd.p)
    # the window (53) and its test (52)
    window, statistic, declared = maneuver.push_one(state.window, nis, params.thresholds)
    flag = _TRUE if declared else _FALSE
    report = StepReport(
        upd.nis,
        np.array(statistic),
        flag,
        _FALSE if gated else _TRUE,
        _TRUE if gated else _FALSE,
        np.array(q_scale),
    )
    return FilterState(x, p, window, flag), report


def _constant(value: bool) -> BoolArray:
    a = np.array(value)
    a.setflags(write=False)  # shared between states: read-only
    return a


_TRUE, _FALSE = _constant(True), _constant(False)
