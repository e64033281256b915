"""True trajectories from the paper's equations (1)-(18), in closed form.

Frame: x east, y north, z up (m). Course is clockwise from north; pitch is from the vertical, so
90 deg is level flight: ``vx = v sin(course) sin(pitch)``, ``vy = v cos(course) sin(pitch)``,
``vz = v cos(pitch)`` (1)-(3), (13)-(15). A maneuver is a turn at a constant rate from the
course held to a new course, the shorter way, starting at a given time; a pitch change likewise
changes the pitch at a constant rate (a pull-up or a push-over); a speed change changes the
speed along the track at a constant acceleration. A mover may make several of each, in time
order (turns may not overlap each other, nor pitch changes each other, nor speed changes each
other; maneuvers of different kinds may). Positions are the exact integral of the velocity,
piece by piece between the maneuvers' starts and ends (where course, pitch and speed are each
linear in time), in closed form, not a stepped approximation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Turn:
    start_s: float  # when the turn begins, s from the start of the run
    course_deg: float  # course after the turn
    rate_dps: float  # turn rate, deg/s (> 0)

    def __post_init__(self) -> None:
        if not self.rate_dps > 0:
            raise ValueError(f"turn rate must be > 0 deg/s, got {self.rate_dps}")


@dataclass(frozen=True)
class PitchChange:
    """A climb or descent begun or ended: the pitch goes to ``pitch_deg`` at ``rate_dps``."""

    start_s: float  # s from the start of the run
    pitch_deg: float  # pitch after the change, from the vertical (90 = level)
    rate_dps: float  # deg/s (> 0)

    def __post_init__(self) -> None:
        if not self.rate_dps > 0:
            raise ValueError(f"pitch rate must be > 0 deg/s, got {self.rate_dps}")


@dataclass(frozen=True)
class SpeedChange:
    """A speed change along the track: the speed goes to ``speed_mps`` at ``acceleration_mps2``
    (an acceleration or a deceleration, whichever the new speed needs)."""

    start_s: float  # s from the start of the run
    speed_mps: float  # speed after the change (>= 0)
    acceleration_mps2: float  # magnitude of the along-track acceleration (> 0)

    def __post_init__(self) -> None:
        if not self.acceleration_mps2 > 0:
            raise ValueError(f"acceleration must be > 0 m/s^2, got {self.acceleration_mps2}")
        if not self.speed_mps >= 0:
            raise ValueError(f"speed must be >= 0 m/s, got {self.speed_mps}")


@dataclass(frozen=True)
class _Ramp:
    """A quantity changing at a constant signed rate (rad/s, or m/s^2 for the speed) from
    start_s to end_s."""

    start_s: float
    end_s: float
    rate_rps: float


@dataclass(frozen=True)
class Mover:
    """A body in flight: turns in course and changes of pitch at constant rates, changes of
    speed at constant accelerations.

    ``turn`` is the first (or only) turn; ``turns`` are further turns after it, in time order.
    ``speed_mps`` is the speed at t = 0 (and throughout, without ``speed_changes``).
    """

    position_enu_m: tuple[float, float, float]  # at t = 0
    speed_mps: float
    course_deg: float
    pitch_deg: float = 90.0
    turn: Turn | None = None
    turns: tuple[Turn, ...] = ()
    pitch_changes: tuple[PitchChange, ...] = ()
    speed_changes: tuple[SpeedChange, ...] = ()

    def __post_init__(self) -> None:
        if not self.speed_mps >= 0:
            raise ValueError(f"speed must be >= 0 m/s, got {self.speed_mps}")
        _course_ramps(self)  # raises on turns out of order or overlapping
        _pitch_ramps(self)
        _speed_ramps(self)

    @property
    def all_turns(self) -> tuple[Turn, ...]:
        return ((self.turn,) if self.turn is not None else ()) + self.turns

    def turn_interval_s(self) -> tuple[float, float] | None:
        """(start of the first maneuver, end of the last), or None without one."""
        intervals = self.maneuver_intervals_s()
        if not intervals:
            return None
        return min(a for a, _ in intervals), max(b for _, b in intervals)

    def maneuver_intervals_s(self) -> tuple[tuple[float, float], ...]:
        """(start, end) of every turn, pitch change and speed change, in time order (not
        merged: see :func:`sim.scenario.maneuver_intervals_s` for a scenario's phases)."""
        ramps = _course_ramps(self) + _pitch_ramps(self) + _speed_ramps(self)
        return tuple(sorted((r.start_s, r.end_s) for r in ramps))


@dataclass(frozen=True)
class Trajectory:
    times_s: Array  # (T,)
    position_enu_m: Array  # (T, 3)
    velocity_enu_mps: Array  # (T, 3)


def _shorter_way_deg(from_deg: float, to_deg: float) -> float:
    """Signed course change in (-180, 180]: positive is clockwise."""
    return float(180.0 - np.mod(180.0 - (to_deg - from_deg), 360.0))


def _ramps(
    starts_s: list[float],
    deltas_deg: list[float],
    rates_dps: list[float],
    what: str,
    angle: bool = True,
) -> tuple[_Ramp, ...]:
    """Consecutive ramps; with ``angle`` the deltas and rates are in degrees (the ramps' rates
    in rad/s), without it in the quantity's own unit (the speed's m/s and m/s^2)."""
    ramps: list[_Ramp] = []
    for start_s, delta_deg, rate_dps in zip(starts_s, deltas_deg, rates_dps, strict=True):
        if ramps and start_s < ramps[-1].end_s:
            raise ValueError(
                f"{what} at {start_s} s begins before the previous one ends "
                f"({ramps[-1].end_s:.1f} s)"
            )
        rate = float(np.sign(delta_deg) * (np.radians(rate_dps) if angle else rate_dps))
        ramps.append(_Ramp(start_s, start_s + abs(delta_deg) / rate_dps, rate))
    return tuple(ramps)


def _course_ramps(mover: Mover) -> tuple[_Ramp, ...]:
    deltas, course = [], mover.course_deg
    for turn in mover.all_turns:
        deltas.append(_shorter_way_deg(course, turn.course_deg))
        course = turn.course_deg
    turns = mover.all_turns
    return _ramps([t.start_s for t in turns], deltas, [t.rate_dps for t in turns], "a turn")


def _steps(initial: float, targets: list[float]) -> list[float]:
    """Each change's step from the value the one before it left."""
    held = [initial, *targets][:-1]  # the value before each change
    return [b - a for a, b in zip(held, targets, strict=True)]


def _pitch_ramps(mover: Mover) -> tuple[_Ramp, ...]:
    changes = mover.pitch_changes
    deltas = _steps(mover.pitch_deg, [c.pitch_deg for c in changes])
    return _ramps(
        [c.start_s for c in changes], deltas, [c.rate_dps for c in changes], "a pitch change"
    )


def _speed_ramps(mover: Mover) -> tuple[_Ramp, ...]:
    changes = mover.speed_changes
    deltas = _steps(mover.speed_mps, [c.speed_mps for c in changes])
    rates = [c.acceleration_mps2 for c in changes]
    return _ramps([c.start_s for c in changes], deltas, rates, "a speed change", angle=False)


def _angle(initial_rad: float, ramps: tuple[_Ramp, ...], times_s: Array) -> Array:
    """The angle (or the speed) at each time: the initial value plus every ramp's progress."""
    angle = np.full(times_s.shape, initial_rad)
    for r in ramps:
        angle = angle + r.rate_rps * (np.clip(times_s, r.start_s, r.end_s) - r.start_s)
    return angle


def _rate(ramps: tuple[_Ramp, ...], times_s: Array) -> Array:
    """The angle's rate on [t, next breakpoint): the rate of the ramp under way at t."""
    rate = np.zeros(times_s.shape)
    for r in ramps:
        rate = rate + np.where((times_s >= r.start_s) & (times_s < r.end_s), r.rate_rps, 0.0)
    return rate


def course_rad(mover: Mover, times_s: Array) -> Array:
    """The course at each time (rad, clockwise from north, continuous: not wrapped)."""
    t = np.asarray(times_s, dtype=np.float64)
    return _angle(float(np.radians(mover.course_deg)), _course_ramps(mover), t)


def pitch_rad(mover: Mover, times_s: Array) -> Array:
    """The pitch at each time (rad from the vertical)."""
    t = np.asarray(times_s, dtype=np.float64)
    return _angle(float(np.radians(mover.pitch_deg)), _pitch_ramps(mover), t)


def speed_mps(mover: Mover, times_s: Array) -> Array:
    """The speed at each time (m/s)."""
    t = np.asarray(times_s, dtype=np.float64)
    return _angle(mover.speed_mps, _speed_ramps(mover), t)


def _integral_cos(alpha0: Array, rate: Array, u: Array) -> Array:
    """Integral of cos(alpha0 + rate s) over s in [0, u], stable as rate -> 0:
    ``(sin(a0 + k u) - sin a0) / k = u cos(a0 + k u / 2) sinc(k u / 2)``."""
    half = 0.5 * rate * u
    return np.asarray(u * np.cos(alpha0 + half) * np.sinc(half / np.pi))


def _integral_sin(alpha0: Array, rate: Array, u: Array) -> Array:
    """Integral of sin(alpha0 + rate s) over s in [0, u] (see ``_integral_cos``)."""
    half = 0.5 * rate * u
    return np.asarray(u * np.sin(alpha0 + half) * np.sinc(half / np.pi))


def _displacement(
    course0: Array, course_rate: Array, pitch0: Array, pitch_rate: Array, u: Array
) -> Array:
    """Integral of the unit velocity direction over [0, u] with both angles linear in time.

    sin p sin c = (cos(p - c) - cos(p + c)) / 2, sin p cos c = (sin(p + c) + sin(p - c)) / 2.
    """
    d0, kd = pitch0 - course0, pitch_rate - course_rate
    s0, ks = pitch0 + course0, pitch_rate + course_rate
    east = 0.5 * (_integral_cos(d0, kd, u) - _integral_cos(s0, ks, u))
    north = 0.5 * (_integral_sin(s0, ks, u) + _integral_sin(d0, kd, u))
    up = _integral_cos(pitch0, pitch_rate, u)
    return np.stack([east, north, up], axis=-1)


def _j1(x: Array) -> Array:
    """The spherical Bessel function ``j1(x) = (sin x - x cos x) / x^2``, stable near 0.

    Below |x| = 0.1 its Taylor series to x^7 (the next term is under 1e-14 of the sum there);
    above, the closed form (its cancellation costs under 1e-13 relative there).
    """
    x = np.asarray(x, dtype=np.float64)
    small = np.abs(x) < 0.1
    xs = np.where(small, 1.0, x)
    direct = (np.sin(xs) - xs * np.cos(xs)) / xs**2
    x2 = x * x
    series = x * (1.0 / 3.0 - x2 * (1.0 / 30.0 - x2 * (1.0 / 840.0 - x2 / 45360.0)))
    return np.asarray(np.where(small, series, direct))


def _moment_cos(alpha0: Array, rate: Array, u: Array) -> Array:
    """Integral of s cos(alpha0 + rate s) over s in [0, u], stable as rate -> 0.

    About the midpoint (s = u/2 + r, m = alpha0 + rate u/2, H = u/2) the even part integrates
    to ``u/2`` times ``_integral_cos`` and the odd part to ``-2 sin(m) H^2 j1(rate H)``.
    """
    h = 0.5 * u
    m = alpha0 + rate * h
    return np.asarray(h * _integral_cos(alpha0, rate, u) - 2.0 * np.sin(m) * h**2 * _j1(rate * h))


def _moment_sin(alpha0: Array, rate: Array, u: Array) -> Array:
    """Integral of s sin(alpha0 + rate s) over s in [0, u] (see ``_moment_cos``)."""
    h = 0.5 * u
    m = alpha0 + rate * h
    return np.asarray(h * _integral_sin(alpha0, rate, u) + 2.0 * np.cos(m) * h**2 * _j1(rate * h))


def _moment(
    course0: Array, course_rate: Array, pitch0: Array, pitch_rate: Array, u: Array
) -> Array:
    """Integral of s times the unit velocity direction over s in [0, u] (see
    ``_displacement``): what a speed growing linearly, ``v0 + a s``, adds through ``a``."""
    d0, kd = pitch0 - course0, pitch_rate - course_rate
    s0, ks = pitch0 + course0, pitch_rate + course_rate
    east = 0.5 * (_moment_cos(d0, kd, u) - _moment_cos(s0, ks, u))
    north = 0.5 * (_moment_sin(s0, ks, u) + _moment_sin(d0, kd, u))
    up = _moment_cos(pitch0, pitch_rate, u)
    return np.stack([east, north, up], axis=-1)


def fly(mover: Mover, times_s: Array) -> Trajectory:
    """Positions and velocities of ``mover`` at ``times_s``."""
    t = np.asarray(times_s, dtype=np.float64)
    course_ramps, pitch_ramps = _course_ramps(mover), _pitch_ramps(mover)
    speed_ramps = _speed_ramps(mover)
    c0, p0 = float(np.radians(mover.course_deg)), float(np.radians(mover.pitch_deg))
    # breakpoints: the angles and the speed are linear in time between consecutive ones
    ramps = course_ramps + pitch_ramps + speed_ramps
    edges = sorted({0.0} | {e for r in ramps for e in (r.start_s, r.end_s)})
    b = np.asarray(edges)

    def piece(start_s: Array, u_s: Array) -> Array:
        """Displacement over [start, start + u] within one piece."""
        angles = (
            _angle(c0, course_ramps, start_s),
            _rate(course_ramps, start_s),
            _angle(p0, pitch_ramps, start_s),
            _rate(pitch_ramps, start_s),
            u_s,
        )
        d = _displacement(*angles)
        if not speed_ramps:  # constant speed: as before speed changes existed, to the bit
            return np.asarray(mover.speed_mps * d)
        # speed v0 + a s on the piece: v0 times the displacement plus a times the moment
        v0 = _angle(mover.speed_mps, speed_ramps, start_s)[..., None]
        a = _rate(speed_ramps, start_s)[..., None]
        return np.asarray(v0 * d + a * _moment(*angles))

    # position at each breakpoint: the sum of the complete pieces before it
    at_edges = np.vstack([np.zeros((1, 3)), np.cumsum(piece(b[:-1], np.diff(b)), axis=0)])

    def travelled(times: Array) -> Array:
        k = np.clip(np.searchsorted(b, times, side="right") - 1, 0, b.size - 1)
        return np.asarray(at_edges[k] + piece(b[k], times - b[k]))

    # from t = 0 (a maneuver may have begun before it)
    position = travelled(t) - travelled(np.zeros(1)) + np.asarray(mover.position_enu_m)
    course, pitch = _angle(c0, course_ramps, t), _angle(p0, pitch_ramps, t)
    speed = _angle(mover.speed_mps, speed_ramps, t)[..., None] if speed_ramps else mover.speed_mps
    velocity = speed * np.stack(
        [np.sin(course) * np.sin(pitch), np.cos(course) * np.sin(pitch), np.cos(pitch)], axis=-1
    )
    return Trajectory(t, position, velocity)


def add_velocity_noise(
    trajectory: Trajectory, sigma_mps2: float, rng: np.random.Generator
) -> Trajectory:
    """Perturb a trajectory with white acceleration noise, the filter's own plant model (26)-(30).

    Between samples k-1 and k (interval dt) an acceleration w ~ N(0, sigma^2 I3) held over the
    interval adds ``dt w`` to the velocity and ``dt^2/2 w`` to the position, on top of the
    carried-over velocity perturbation.
    """
    if sigma_mps2 == 0.0:
        return trajectory
    t = trajectory.times_s
    dt = np.diff(t, prepend=t[0])[:, None]
    w = rng.normal(0.0, sigma_mps2, size=(t.size, 3))
    w[0] = 0.0
    dv = np.cumsum(dt * w, axis=0)
    dv_before = np.vstack([np.zeros((1, 3)), dv[:-1]])
    dp = np.cumsum(dt * dv_before + 0.5 * dt**2 * w, axis=0)
    return Trajectory(t, trajectory.position_enu_m + dp, trajectory.velocity_enu_mps + dv)
