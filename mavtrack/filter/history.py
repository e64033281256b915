"""The last steps a track filtered, kept to filter them again: one ring of plain numbers.

The VSIMM (:mod:`.vsimm`) re-runs its maneuver model group over the last steps when it switches
the group on. What a re-run needs of each step is kept in one array of a fixed size (a ring
``size`` steps long, oldest first, the real ones last), a row of numbers per step: the estimate
before the step and its covariance, the step's interval, the observer's move, the measurement's
value and noise, and whether the gate was open for it. The measurement models are kept as the
objects they are, one per step for every run. A value given once for a whole stack (a
displacement (3,), an R (3, 3)) is spread to every run, and every value is copied in: nothing
the caller changes later reaches the history.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .measurement import Measurement, MeasurementModel
from .models import STATE_DIM, Array, BoolArray

# the columns of a row
_X = slice(0, 6)
_P = slice(6, 42)
_DT = 42
_DISP = slice(43, 46)
_Z = slice(46, 49)
_R = slice(49, 58)
_GATE = 58
ROW = 59


class Kept(NamedTuple):
    """One kept step of one run, as a re-run takes it."""

    dt_s: float
    displacement_enu_m: Array
    measurement: Measurement
    gate_open: bool  # the paper's test had fired before the step: its gate was open


class History(NamedTuple):
    rows: Array  # (..., size, ROW), oldest first
    models: tuple[MeasurementModel, ...]  # the kept steps' models, oldest first
    filled: int  # how many of the ``size`` rows are real (the last ``filled``)

    @property
    def size(self) -> int:
        return int(self.rows.shape[-2])

    @property
    def x(self) -> Array:
        """(..., size, 6) the estimate before each kept step."""
        return self.rows[..., _X]

    @property
    def p(self) -> Array:
        """(..., size, 6, 6)"""
        return self.rows[..., _P].reshape((*self.rows.shape[:-1], STATE_DIM, STATE_DIM))

    @property
    def dt_s(self) -> Array:
        return self.rows[..., _DT]

    @property
    def displacement_enu_m(self) -> Array:
        return self.rows[..., _DISP]

    @property
    def z(self) -> Array:
        return self.rows[..., _Z]

    @property
    def r(self) -> Array:
        return self.rows[..., _R].reshape((*self.rows.shape[:-1], 3, 3))

    @property
    def gate_open(self) -> BoolArray:
        return np.asarray(self.rows[..., _GATE] != 0.0)


def empty(size: int, shape: tuple[int, ...]) -> History:
    return History(np.zeros((*shape, size, ROW)), (), 0)


def push(
    h: History,
    x: Array,
    p: Array,
    dt_s: float,
    displacement_enu_m: Array,
    measurement: Measurement,
    gate_open: BoolArray,
) -> History:
    """The history with one more step, the oldest dropped once ``size`` are kept."""
    shape = h.rows.shape[:-2]
    if not shape:  # one track: no runs to spread to (broadcast_to costs more than the copy)
        m = measurement
        one: list[Any] = [
            x,
            p.reshape(-1),
            (dt_s,),
            displacement_enu_m,
            m.z,
            m.r.reshape(-1),
            (gate_open,),
        ]
        row1 = np.concatenate(one).astype(np.float64, copy=False)
        rows1 = np.concatenate([h.rows[1:], row1[None]])
        return History(rows1, (*h.models, m.model)[-h.size :], min(h.filled + 1, h.size))
    row = np.concatenate(
        [
            np.broadcast_to(x, (*shape, STATE_DIM)),
            np.broadcast_to(p, (*shape, STATE_DIM, STATE_DIM)).reshape((*shape, 36)),
            np.broadcast_to(dt_s, (*shape, 1)),
            np.broadcast_to(displacement_enu_m, (*shape, 3)),
            np.broadcast_to(measurement.z, (*shape, 3)),
            np.broadcast_to(measurement.r, (*shape, 3, 3)).reshape((*shape, 9)),
            np.broadcast_to(np.asarray(gate_open, dtype=np.float64)[..., None], (*shape, 1)),
        ],
        axis=-1,
    )
    rows = np.concatenate([h.rows[..., 1:, :], row[..., None, :]], axis=-2)  # a copy
    return History(rows, (*h.models, measurement.model)[-h.size :], min(h.filled + 1, h.size))


def steps(h: History, run: int | None) -> tuple[tuple[Array, Array], list[Kept]]:
    """The estimate before the oldest real step and every real step, of one run (``run`` of a
    stack, or None for one track)."""
    first = h.size - h.filled
    rows = h.rows if run is None else h.rows[run]
    models = h.models[-h.filled :] if h.filled else ()
    kept = [
        Kept(
            float(row[_DT]),
            row[_DISP],
            Measurement(row[_Z], row[_R].reshape(3, 3), m if run is None else m.take(run)),
            bool(row[_GATE]),
        )
        for row, m in zip(rows[first:], models, strict=True)
    ]
    return (rows[first, _X], rows[first, _P].reshape(STATE_DIM, STATE_DIM)), kept


def revise(h: History, revisions: list[tuple[int | None, list[tuple[Array, Array]]]]) -> History:
    """The history with the estimates before its real steps after the oldest replaced by
    re-runs': for each (run, estimates), ``estimates[j]`` is the estimate after the j-th real
    step (the last step's excluded); ``run`` None for one track."""
    rows = h.rows.copy()
    first = h.size - h.filled
    for run, estimates in revisions:
        target = rows if run is None else rows[run]
        for j, (xj, pj) in enumerate(estimates, start=first + 1):
            target[j, _X] = xj
            target[j, _P] = pj.reshape(-1)
    return h._replace(rows=rows)
