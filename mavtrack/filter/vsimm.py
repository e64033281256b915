"""A variable-structure IMM: the straight-flight model alone until the data refuse it.

Li and Jilkov's model-group switching (X. R. Li and V. P. Jilkov, "Survey of maneuvering target
tracking, Part V: multiple-model methods", IEEE TAES 41(4), 2005, section VI; X. R. Li, Y. Zhang
and X. Zhi, "Multiple-model estimation with variable structure, Part IV: design and evaluation
of model-group switching algorithm", IEEE TAES 35(1), 1999). Two structures:

- the straight-flight model alone: the paper's EKF on its nearly-constant-velocity model,
  without the fudge factor (nothing hedges a turn that has not been seen);
- the maneuver model group: the IMM over every mode of ``[filter.imm]`` (:mod:`.imm`).

Switching on: when the straight model's sliding window of NIS (the paper's test, (52), over
``window`` steps) exceeds the chi-square quantile at the *gate's* confidence (a run of
innovations as improbable, summed, as one gated outlier; the paper's 99% fires on about 1% of
straight-leg steps, and every false switch would hand a converged track to the hedging group),
the group is started from the estimate the straight model had ``HISTORY_WINDOWS`` windows
earlier and those steps are filtered again through it. Each kept step is gated as it was: its
gate open only if the paper's test had fired before it (the straight model's 99% window, or the
group's own during the re-run), so an outlier refused then is refused again. The group starts
at its chain's stationary probabilities, as the IMM does; the kept estimates are revised by the
re-run, so that a second switch-on starts from the group's.

Switching off: when the straight mode holds most of the group's probability (the IMM's own
criterion for "no maneuver", P(cv) > 1/2) and its mode-matched NIS passes the same test over
a full window, the straight model takes over from the group's combined estimate and
covariance, with an empty window.

The window, the confidences, the gate and the modes are the paper's and the IMM's; the one
value of the structure's own is how far back the re-run starts (``HISTORY_WINDOWS``).

Works on one track or a stack of runs (each run switches on its own); on a stack the two
structures run on every run whenever any run needs them, and each run takes its own.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, NamedTuple, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from . import history, maneuver
from .estimator import FALSE, TRUE, Report
from .history import History
from .imm import Imm, ImmState
from .imm_params import CV, OverModes
from .measurement import Measurement
from .models import Array, BoolArray
from .paper import FilterState, PaperFilter

# The group re-runs the last HISTORY_WINDOWS windows of steps (20 at the paper's window of 5).
# A turn seen from far off fails the test only several windows after it began (at 120 km the
# paper's 3 deg/s turn moves the target less than a bearing sigma for seconds), and a re-run
# started inside the turn starts from a state that is confidently wrong; four windows put the
# start before the onset for any detection within four windows, at the cost of re-running
# twenty steps once per maneuver.
HISTORY_WINDOWS = 4


class Pending(NamedTuple):
    """Set by ``predict``: the interval being predicted (summed over chained predictions), the
    observer's move over it, and the estimate it started from."""

    dt_s: float
    displacement_enu_m: Array
    x: Array
    p: Array


class VsimmState(NamedTuple):
    x: Array  # (..., 6) the estimate of the structure in use
    p: Array  # (..., 6, 6)
    straight: FilterState  # the straight-flight model alone
    group: ImmState  # the maneuver model group (the IMM)
    active: BoolArray  # (...) the group is on
    straight_window: maneuver.Window  # the group's straight-mode NIS, for switching off
    straight_steps: NDArray[np.int64]  # (...) consecutive group steps with P(cv) > 1/2
    kept: History  # the last HISTORY_WINDOWS * window steps
    pending: Pending | None  # a prior's interval (None for a posterior)


class _Rerun(NamedTuple):
    group: ImmState
    straight_window: maneuver.Window
    straight_steps: NDArray[np.int64]
    report: Report
    estimates: list[tuple[Array, Array]]  # after each re-run step but the last


@dataclass(frozen=True)
class Vsimm(OverModes):
    """The straight model alone, or the IMM's model group, switched by the paper's test."""

    name: str = "vsimm"

    @functools.cached_property
    def straight(self) -> PaperFilter:
        return PaperFilter(self.params.base).without_fudge()

    @functools.cached_property
    def switch_on_thresholds(self) -> Array:
        """c of the switch-on test for 1..window values: the window at the gate's confidence."""
        base = self.params.base
        return maneuver.window_thresholds(base.window, base.gate_confidence)

    @functools.cached_property
    def group(self) -> Imm:
        return Imm(self.params)

    def start(self, x: Array, p: Array) -> VsimmState:
        shape = x.shape[:-1]
        window = self.params.base.window
        return VsimmState(
            x,
            p,
            self.straight.start(x, p),
            self.group.start(x, p),
            np.zeros(shape, dtype=bool),
            maneuver.empty_window(window, shape),
            np.zeros(shape, dtype=np.int64),
            history.empty(HISTORY_WINDOWS * window, shape),
            None,
        )

    def predict(
        self, state: VsimmState, dt_s: float, observer_displacement_enu_m: Array
    ) -> VsimmState:
        """The prior of the structure in use; predicting from a prior adds to its interval."""
        disp = np.asarray(observer_displacement_enu_m, dtype=np.float64)
        active = state.active
        straight = (
            self.straight.predict(state.straight, dt_s, disp) if _none(active) else state.straight
        )
        group = self.group.predict(state.group, dt_s, disp) if _any(active) else state.group
        before = state.pending
        pending = (
            Pending(dt_s, disp, state.x, state.p)
            if before is None
            else Pending(before.dt_s + dt_s, before.displacement_enu_m + disp, before.x, before.p)
        )
        return state._replace(
            x=_where(active, group.x, straight.x),
            p=_where(active, group.p, straight.p),
            straight=straight,
            group=group,
            pending=pending,
        )

    def update(self, prior: VsimmState, measurement: Measurement) -> tuple[VsimmState, Report]:
        pending = prior.pending
        if pending is None:
            raise ValueError("update needs a prior: call predict first")
        window = self.params.base.window
        thresholds = self.params.base.thresholds
        active = prior.active
        # the gate this step had (the paper's rule: open once its test has fired)
        gate_open = _where(active, prior.group.gate_open, prior.straight.maneuver)
        kept = history.push(
            prior.kept,
            pending.x,
            pending.p,
            pending.dt_s,
            pending.displacement_enu_m,
            measurement,
            gate_open,
        )
        straight, s_rep = prior.straight, None
        if _none(active):
            straight, s_rep = self.straight.update(prior.straight, measurement)
        group, g_rep, sw = prior.group, None, prior.straight_window
        majority = prior.straight_steps
        if _any(active):
            group, g_rep, mode_nis = self.group.update_modes(prior.group, measurement)
            sw = _where_window(active, maneuver.push(sw, mode_nis[..., CV]), sw)
            majority = _where(active, _majority(majority, group.mode_probabilities), majority)

        # switching off: the straight mode has held the majority over a window, and its NIS
        # passes the paper's test over it
        off: BoolArray = FALSE if not np.ndim(active) else np.zeros_like(active)
        if g_rep is not None:
            quiet = (sw.filled >= window) & (maneuver.statistic(sw) < thresholds[-1])
            off = np.asarray(active & (majority >= window) & quiet)
        # switching on: the straight model's window fails the test at the gate's confidence
        on: BoolArray = FALSE if not np.ndim(active) else np.zeros_like(active)
        if s_rep is not None:
            c = self.switch_on_thresholds[np.maximum(straight.window.filled, 1) - 1]
            on = np.asarray(~active & (s_rep.statistic >= c))

        report = _pick_report(active, g_rep, s_rep)._replace(
            mode_probabilities=group.mode_probabilities
        )
        if _any(on):
            group, sw, majority, report, kept = self._switch_on(
                on, group, sw, majority, report, kept
            )
        if _any(off):
            reset = self.straight.start(group.x, group.p)
            straight = _where_state(off, reset, straight)
        now_active = _flag(np.asarray((active & ~off) | on))  # one track: TRUE or FALSE
        x = _where(now_active, group.x, straight.x)
        p = _where(now_active, group.p, straight.p)
        report = report._replace(
            maneuver=_flag(now_active),
            mode_probabilities=self._modes(now_active, group.mode_probabilities),
            structure_changed=_flag(np.asarray(on | off)),
        )
        state = VsimmState(x, p, straight, group, now_active, sw, majority, kept, None)
        return state, report

    def _switch_on(
        self,
        on: BoolArray,
        group: ImmState,
        sw: maneuver.Window,
        majority: NDArray[np.int64],
        report: Report,
        kept: History,
    ) -> tuple[ImmState, maneuver.Window, NDArray[np.int64], Report, History]:
        """The group started before the oldest kept step and run over every kept step, for
        each run switching on; the kept estimates become the re-run's."""
        if not np.ndim(on):
            r = self._rerun(*history.steps(kept, None))
            revised = history.revise(kept, [(None, r.estimates)])
            return r.group, r.straight_window, r.straight_steps, r.report, revised
        group, sw, report = _copy(group), _copy(sw), _copy(report)
        majority = majority.copy()
        revisions: list[tuple[int | None, list[tuple[Array, Array]]]] = []
        for i in np.flatnonzero(on).tolist():
            r = self._rerun(*history.steps(kept, i))
            _put(group, i, r.group)
            _put(sw, i, r.straight_window)
            majority[i] = r.straight_steps
            _put(report, i, r.report)
            revisions.append((i, r.estimates))
        return group, sw, majority, report, history.revise(kept, revisions)

    def _rerun(self, start: tuple[Array, Array], steps: list[history.Kept]) -> _Rerun:
        group = self.group
        x0, p0 = start
        state = group.start(x0, p0)
        sw = maneuver.empty_window(self.params.base.window, x0.shape[:-1])
        majority = np.zeros(x0.shape[:-1], dtype=np.int64)
        report: Report | None = None
        estimates = []
        for s in steps:
            prior = group.predict(state, s.dt_s, s.displacement_enu_m)
            if s.gate_open and not bool(prior.gate_open):
                prior = prior._replace(gate_open=TRUE)
            state, report, mode_nis = group.update_modes(prior, s.measurement)
            sw = maneuver.push(sw, mode_nis[..., CV])
            majority = _majority(majority, state.mode_probabilities)
            estimates.append((state.x, state.p))
        assert report is not None  # the history holds at least the step being filtered
        return _Rerun(state, sw, majority, report, estimates[:-1])

    def mode_probabilities(self, state: VsimmState) -> Array:
        return self._modes(state.active, state.group.mode_probabilities)

    @functools.cached_property
    def _alone(self) -> Array:
        """The mode probabilities of the straight model alone: all on ``cv``."""
        alone = np.zeros(self.params.n_modes)
        alone[CV] = 1.0
        alone.setflags(write=False)
        return alone

    def _modes(self, active: BoolArray, group_mu: Array) -> Array:
        if not active.ndim:
            return group_mu if bool(active) else self._alone
        return _where(active, group_mu, np.broadcast_to(self._alone, group_mu.shape))


def _majority(count: NDArray[np.int64], mu: Array) -> NDArray[np.int64]:
    """Consecutive steps with the straight mode holding more than half the probability."""
    return np.asarray(np.where(mu[..., CV] > 0.5, count + 1, 0), dtype=np.int64)


# -- selection between the structures, per run ------------------------------------------------

T = TypeVar("T")


def _any(mask: BoolArray) -> bool:
    return bool(mask) if not mask.ndim else bool(mask.any())


def _none(mask: BoolArray) -> bool:
    """Not every run is on (some run needs the straight model)."""
    return (not bool(mask)) if not mask.ndim else not bool(mask.all())


def _flag(mask: BoolArray) -> BoolArray:
    if mask is TRUE or mask is FALSE:
        return mask
    if np.ndim(mask):
        return mask
    return TRUE if bool(mask) else FALSE


A = TypeVar("A", bound="np.ndarray[Any, Any]")


def _where(mask: BoolArray, a: A, b: A) -> A:
    """a where mask, else b; mask of the leading shape (one track: a Python choice)."""
    if mask is TRUE:  # the shared one-track flags, recognized without numpy
        return a
    if mask is FALSE:
        return b
    if not np.ndim(mask):
        return a if bool(mask) else b
    m = mask.reshape(mask.shape + (1,) * (np.ndim(a) - mask.ndim))
    return cast(A, np.where(m, a, b))


def _where_window(mask: BoolArray, a: maneuver.Window, b: maneuver.Window) -> maneuver.Window:
    return maneuver.Window(_where(mask, a.values, b.values), _where(mask, a.filled, b.filled))


def _where_state(mask: BoolArray, a: FilterState, b: FilterState) -> FilterState:
    return FilterState(
        _where(mask, a.x, b.x),
        _where(mask, a.p, b.p),
        _where_window(mask, a.window, b.window),
        _where(mask, a.maneuver, b.maneuver),
    )


def _pick_report(active: BoolArray, group: Report | None, straight: Report | None) -> Report:
    if group is None or straight is None:
        out = group if straight is None else straight
        assert out is not None
        return out
    fields: dict[str, Any] = {
        name: _where(active, getattr(group, name), getattr(straight, name))
        for name in Report._fields
        if name != "mode_probabilities"
    }
    return Report(mode_probabilities=group.mode_probabilities, **fields)


def _copy(t: T) -> T:
    """A NamedTuple (nested) with every array copied, to be written into."""
    items: Any = t
    fields = [_copy(v) if isinstance(v, tuple) else np.array(v, copy=True) for v in items]
    out: T = type(t)(*fields)
    return out


def _put(t: Any, index: int, one: Any) -> None:
    """Write one run's NamedTuple (nested) into row ``index`` of a copied stack."""
    for dst, src in zip(t, one, strict=True):
        if isinstance(dst, tuple):
            _put(dst, index, src)
        else:
            dst[index] = src
