"""The interacting multiple model (IMM) estimator: a straight mode and maneuvering modes.

Blom and Bar-Shalom's IMM (IEEE TAC 33(8), 1988; Bar-Shalom, Li and Kirubarajan, *Estimation
with Applications to Tracking and Navigation*, 2001, section 11.6.6) over a set of modes, by
default ``cv``, ``right``, ``left``:

- ``cv``: the paper's nearly-constant-velocity model (22)-(30), the same F, b and Q with the
  paper's ``sigma_w``: on a straight leg the IMM runs the paper's filter; always the first mode;
- ``right``, ``left``: coordinated turns at the rate ``+turn_rate`` (clockwise) and
  ``-turn_rate`` (:mod:`mavtrack.filter.turn`), with their own white acceleration;
- ``maneuver`` (optional): the paper's model with a large white acceleration in every
  direction, for what no turning mode models: a climb or dive, a change of speed, a turn at a
  rate far from the nominal one (the classic second mode of a two-model IMM, Bar-Shalom et al.
  section 11.7).

The modes switch as a continuous-time Markov chain: mode i is left at the rate 1 / sojourn_i,
evenly to the other modes, so the switching matrix ``Pi(dt) = expm(G dt)`` follows a variable
step. The measurement model, the outlier gate and the initiation are the paper's: the gate
rejects a measurement whose NIS (against the mode-mixed prediction) exceeds
``chi2.ppf(gate_confidence, 3)`` unless the paper's sliding chi-square window on the same NIS has
declared a maneuver, which opens the gate. No Q is inflated: following the turn is the mode
probabilities' job.

One cycle (the book's eqs. 11.6.6-8 to 11.6.6-28):
1. mixing probabilities ``mu_i|j = Pi_ij mu_i / c_j`` with ``c_j = sum_i Pi_ij mu_i``;
2. each mode's mixed initial condition ``x0_j = sum_i mu_i|j x_i`` and its covariance with the
   spread of the means;
3. mode-matched Kalman predict and EKF update; likelihood ``L_j = N(nu_j; 0, S_j)``;
4. mode probabilities ``mu_j = c_j L_j / sum_l c_l L_l``;
5. the combined estimate and covariance (moment matching), which is what is reported.

Everything is pure and works on one track or on a stack of runs, like :mod:`.step`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import maneuver
from .ekf import symmetrize, update
from .models import Array, BoolArray, observer_control, process_noise
from .params import FilterParams
from .turn import turn_transition

MODE_KINDS = ("cv", "right", "left", "maneuver")  # every mode there is
MODES = ("cv", "right", "left")  # the default set
MAX_MODES = len(MODE_KINDS)  # what MAVTRACK_TRACK_ESTIMATE.mode_probability holds
CV = 0  # the straight mode is always the first


@dataclass(frozen=True)
class ImmParams:
    """The IMM's values, with documented defaults (all in config, see ``ImmConfig``).

    base: the paper's parameters: the measurement gate, the sliding window that opens it, the
        initiation, and ``sigma_w_mps2`` for the CV mode (the straight legs are modelled
        exactly as in the paper's filter). Its ``fudge_factor`` is not used.
    turn_rate_dps: the turning modes' rate, right (clockwise) and left: 3 deg/s, the standard
        rate turn of instrument flight (a full circle in two minutes), the usual nominal rate of
        the coordinated-turn modes of air-traffic IMMs.
    turn_sigma_w_mps2: white acceleration of the turning modes, 1 sigma per axis: 1.0 m/s^2.
        A turn at another rate than the nominal one, or a change of speed or climb within it, is
        acceleration the turning model does not have: Bar-Shalom's rule (section 6.2.2) puts the
        noise at 0.5 to 1 times such unmodelled acceleration; 1 m/s^2 covers a rate error of
        0.15 deg/s at 400 m/s and of 0.4 deg/s at 150 m/s.
    sojourn_cv_s, sojourn_turn_s: mean time in each mode (Bar-Shalom's ``tau = T / (1 - p_ii)``):
        straight legs of minutes (120 s), turns and maneuvers of tens of seconds (30 s, a
        standard-rate quarter circle). The track starts at the chain's stationary probabilities.
    modes: which modes, in this order (the order of every reported probability): ``cv`` first,
        then any of ``right``, ``left``, ``maneuver``, each once.
    maneuver_sigma_w_mps2: the ``maneuver`` mode's white acceleration, 1 sigma per axis:
        10 m/s^2, Bar-Shalom's 0.5 times the largest acceleration (section 6.2.2) for a 2 g
        maneuver (the paper's 3 deg/s turn at 400 m/s is 21 m/s^2).
    """

    base: FilterParams = field(default_factory=FilterParams)
    turn_rate_dps: float = 3.0
    turn_sigma_w_mps2: float = 1.0
    sojourn_cv_s: float = 120.0
    sojourn_turn_s: float = 30.0
    modes: tuple[str, ...] = MODES
    maneuver_sigma_w_mps2: float = 10.0

    def __post_init__(self) -> None:
        for name in ("turn_sigma_w_mps2", "maneuver_sigma_w_mps2"):
            value = getattr(self, name)
            if value < 0 or not np.isfinite(value):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        for name in ("turn_rate_dps", "sojourn_cv_s", "sojourn_turn_s"):
            value = getattr(self, name)
            if not (value > 0 and np.isfinite(value)):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        modes = tuple(self.modes)
        unknown = [m for m in modes if m not in MODE_KINDS]
        if unknown or len(set(modes)) != len(modes) or len(modes) < 2 or modes[0] != "cv":
            raise ValueError(
                f"modes must be 'cv' then one or more of {list(MODE_KINDS[1:])}, each once; "
                f"got {list(modes)}"
            )
        object.__setattr__(self, "modes", modes)  # a list from a config file: hashable now

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def turn_rates_rps(self) -> Array:
        """Each mode's turn rate (rad/s, clockwise positive), in the order of ``modes``."""
        w = float(np.radians(self.turn_rate_dps))
        rate = {"cv": 0.0, "right": w, "left": -w, "maneuver": 0.0}
        return np.array([rate[m] for m in self.modes])

    @property
    def sigmas_w_mps2(self) -> Array:
        """Each mode's white acceleration (m/s^2, 1 sigma per axis)."""
        sigma = {
            "cv": self.base.sigma_w_mps2,
            "right": self.turn_sigma_w_mps2,
            "left": self.turn_sigma_w_mps2,
            "maneuver": self.maneuver_sigma_w_mps2,
        }
        return np.array([sigma[m] for m in self.modes])

    @property
    def sojourns_s(self) -> Array:
        """Each mode's mean sojourn (s): straight legs, then turns and maneuvers."""
        return np.array(
            [self.sojourn_cv_s if m == "cv" else self.sojourn_turn_s for m in self.modes]
        )

    @property
    def generator(self) -> Array:
        """G of the mode chain: mode i is left at 1 / sojourn_i, evenly to the others."""
        n = self.n_modes
        exit_rate = 1.0 / self.sojourns_s
        g = np.repeat((exit_rate / (n - 1))[:, None], n, axis=1)
        np.fill_diagonal(g, -exit_rate)
        return g

    def switching(self, dt_s: float) -> Array:
        """Pi(dt) = expm(G dt): Pi[i, j] = P(mode j at k+1 | mode i at k)."""
        pi = _expm(self.generator * dt_s)
        normalized: Array = pi / pi.sum(axis=1, keepdims=True)
        return normalized

    @property
    def stationary(self) -> Array:
        """The chain's stationary probabilities (G^T pi = 0): here proportional to sojourn."""
        tau = self.sojourns_s
        return np.asarray(tau / tau.sum(), dtype=np.float64)

    def transitions(self, dt_s: float) -> tuple[Array, Array]:
        """Each mode's F (M, 6, 6) and Q (M, 6, 6) over ``dt_s``."""
        f = np.stack([turn_transition(dt_s, float(w)) for w in self.turn_rates_rps])
        q = np.stack([process_noise(dt_s, float(s)) for s in self.sigmas_w_mps2])
        return f, q

    def models(self, dt_s: float) -> tuple[Array, Array, Array]:
        """(Pi, F, Q) over ``dt_s``, computed once per step length (they do not change)."""
        return _models(self, float(dt_s))


@functools.lru_cache(maxsize=64)
def _models(params: ImmParams, dt_s: float) -> tuple[Array, Array, Array]:
    pi = params.switching(dt_s)
    f, q = params.transitions(dt_s)
    for a in (pi, f, q):
        a.setflags(write=False)  # shared by every call with this step: never to be changed
    return pi, f, q


def _expm(a: Array) -> Array:
    """Matrix exponential by scaling and squaring of its Taylor series (small matrices).

    The series is summed for ``a / 2^s`` with a row-sum norm at most 0.5, where 14 terms leave
    an error below 1e-16, then squared s times.
    """
    norm = float(np.max(np.sum(np.abs(a), axis=1)))
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0 else 0
    scaled = a / 2.0**squarings
    result = term = np.eye(a.shape[0])
    for k in range(1, 15):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    out: Array = np.asarray(result, dtype=np.float64)
    return out


class ImmState(NamedTuple):
    x: Array  # (..., 6) combined estimate [vx, vy, vz, Rx, Ry, Rz], m/s and m, ENU
    p: Array  # (..., 6, 6) combined covariance
    mode_x: Array  # (..., M, 6) mode-conditioned estimates, in the order of params.modes
    mode_p: Array  # (..., M, 6, 6)
    mode_probabilities: Array  # (..., M)
    window: maneuver.Window  # the paper's sliding window on the IMM's NIS
    gate_open: BoolArray  # (...) the window declared a maneuver after the last update


class ImmReport(NamedTuple):
    """The fields of :class:`mavtrack.filter.StepReport`, then the IMM's own."""

    nis: Array  # NIS of the mode-mixed predicted measurement (3 dof when consistent)
    statistic: Array  # the window's sum after this step
    maneuver: BoolArray  # the straight mode has less than half the probability
    accepted: BoolArray
    gated: BoolArray  # NIS above the gate while the window had not opened it
    q_scale: Array  # always 1: the IMM never inflates Q
    mode_probabilities: Array  # (..., M) in the order of params.modes, after this step
    gate_open: BoolArray  # the window declares a maneuver: the gate is open for the next step


def imm_start(x: Array, p: Array, params: ImmParams) -> ImmState:
    """State right after initiation: every mode at the initial estimate, mu stationary."""
    shape, n = x.shape[:-1], params.n_modes
    return ImmState(
        x,
        p,
        np.repeat(x[..., None, :], n, axis=-2),
        np.repeat(p[..., None, :, :], n, axis=-3),
        np.broadcast_to(params.stationary, (*shape, n)).copy(),
        maneuver.empty_window(params.base.window, shape),
        np.zeros(shape, dtype=bool),
    )


def moments(weights: Array, xs: Array, ps: Array) -> tuple[Array, Array]:
    """Moment matching of a Gaussian mixture over its last component axis.

    weights (..., M); xs (..., M, n); ps (..., M, n, n): ``x = sum w x_i``,
    ``P = sum w (P_i + (x_i - x)(x_i - x)^T)``.
    """
    x = np.einsum("...j,...jn->...n", weights, xs)
    d = xs - x[..., None, :]
    p = np.einsum("...j,...jmn->...mn", weights, ps + d[..., :, None] * d[..., None, :])
    return x, symmetrize(p)


def mix(mode_x: Array, mode_p: Array, mu: Array, pi: Array) -> tuple[Array, Array, Array]:
    """Steps 1-2: predicted mode probabilities c (..., M) and each mode's mixed x0, P0."""
    c = mu @ pi  # c_j = sum_i mu_i Pi_ij
    w = mu[..., :, None] * pi / c[..., None, :]  # w[..., i, j] = mu_i|j
    wt = np.swapaxes(w, -1, -2)[..., :, :, None]  # (..., j, i, 1): one mixture per target j
    x0, p0 = moments(wt[..., 0], mode_x[..., None, :, :], mode_p[..., None, :, :, :])
    return c, x0, p0


def _log_likelihood(nis: Array, s: Array) -> Array:
    """log N(nu; 0, S) up to the constant every mode shares: -(nis + log det S) / 2."""
    return np.asarray(-0.5 * (nis + np.linalg.slogdet(s)[1]), dtype=np.float64)


def _mixture_nis(nu: Array, s: Array, c: Array) -> Array:
    """NIS of the mode-mixed prediction: sum_j c_j N(nu_j, S_j), moment matched."""
    nu_bar, s_bar = moments(c, nu, s)
    solved = np.linalg.solve(s_bar, nu_bar[..., None])[..., 0]
    return np.asarray(np.einsum("...i,...i->...", nu_bar, solved), dtype=np.float64)


def _predict_modes(
    state: ImmState, dt_s: float, observer_displacement_enu_m: Array, params: ImmParams
) -> tuple[Array, Array, Array]:
    """Steps 1-3 up to the prediction: c (..., M) and each mode's predicted x, P."""
    pi, f, q = params.models(dt_s)
    c, x0, p0 = mix(state.mode_x, state.mode_p, state.mode_probabilities, pi)
    u = observer_control(observer_displacement_enu_m)[..., None, :]
    x_pred = np.einsum("jmn,...jn->...jm", f, x0) + u
    p_pred = symmetrize(f @ p0 @ np.swapaxes(f, -1, -2) + q)
    return c, x_pred, p_pred


def imm_predict(
    state: ImmState, dt_s: float, observer_displacement_enu_m: Array, params: ImmParams
) -> tuple[Array, Array]:
    """The IMM's combined prediction ``dt_s`` ahead without a measurement (a coasting track):
    each mode's prediction from its mixed start, combined with the predicted probabilities."""
    x, p, _ = imm_predict_modes(state, dt_s, observer_displacement_enu_m, params)
    return x, p


def imm_predict_modes(
    state: ImmState, dt_s: float, observer_displacement_enu_m: Array, params: ImmParams
) -> tuple[Array, Array, Array]:
    """:func:`imm_predict` and the mode probabilities it predicts, ``c = mu Pi(dt)``."""
    c, x_pred, p_pred = _predict_modes(state, dt_s, observer_displacement_enu_m, params)
    x, p = moments(c, x_pred, p_pred)
    return x, p, c


def imm_step(
    state: ImmState,
    dt_s: float,
    z: Array,
    r: Array,
    observer_displacement_enu_m: Array,
    params: ImmParams,
    sensor_rotation: Array | None = None,
) -> tuple[ImmState, ImmReport]:
    """Advance by ``dt_s`` and fuse ``z``: one IMM cycle; arguments as :func:`.step.step`.

    A single track (x of shape (6,)) takes :func:`.imm_one.imm_step_one`, the same arithmetic
    without the stacks' per-call overhead.
    """
    if state.x.ndim == 1:
        from .imm_one import imm_step_one  # imports this module: here, not at the top

        return imm_step_one(state, dt_s, z, r, observer_displacement_enu_m, params, sensor_rotation)
    # 1-3. mixing, then each mode's prediction (42)-(43) with its F and Q; the paper's update
    c, x_pred, p_pred = _predict_modes(state, dt_s, observer_displacement_enu_m, params)
    rotation = None if sensor_rotation is None else np.asarray(sensor_rotation)[..., None, :, :]
    upd = update(
        x_pred, p_pred, np.asarray(z)[..., None, :], np.asarray(r)[..., None, :, :], rotation
    )

    # the paper's gate and window, on the NIS of the mixed prediction
    nis = _mixture_nis(upd.innovation, upd.innovation_cov, c)
    gated = (nis > params.base.gate_nis) & ~state.gate_open
    accepted = ~gated

    # 4. mode probabilities, in logs (the likelihoods of a wrong mode underflow)
    log_l = _log_likelihood(upd.nis, upd.innovation_cov)
    weights = c * np.exp(log_l - np.max(log_l, axis=-1, keepdims=True))
    mu = np.where(accepted[..., None], weights / np.sum(weights, axis=-1, keepdims=True), c)
    mode_x = np.where(accepted[..., None, None], upd.x, x_pred)
    mode_p = np.where(accepted[..., None, None, None], upd.p, p_pred)

    # 5. combination
    x, p = moments(mu, mode_x, mode_p)
    window = maneuver.push(state.window, nis)
    declared = maneuver.declared(window, params.base.thresholds)
    report = ImmReport(
        nis,
        maneuver.statistic(window),
        np.asarray(mu[..., CV] < 0.5),
        accepted,
        gated,
        np.ones(np.shape(nis)),
        mu,
        declared,
    )
    return ImmState(x, p, mode_x, mode_p, mu, window, declared), report
