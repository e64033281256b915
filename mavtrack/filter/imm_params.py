"""The IMM's parameters: its modes, their models and the chain that switches between them.

See :mod:`mavtrack.filter.imm` for the estimator. The modes, by default ``cv``, ``right``,
``left``:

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
step.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .models import Array, process_noise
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


@dataclass(frozen=True)
class OverModes:
    """What an estimator over the IMM's modes shows of them (the IMM and the VSIMM)."""

    params: ImmParams = field(default_factory=ImmParams)

    @property
    def base(self) -> FilterParams:
        return self.params.base

    @property
    def mode_names(self) -> tuple[str, ...]:
        return self.params.modes
