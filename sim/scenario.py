"""A configured scenario (Table 1 form) turned into truth and noisy measurements.

Run ``i`` of a Monte Carlo set draws its noise from the i-th child of ``SeedSequence(seed)``,
so a run's numbers depend only on (seed, i), not on how many runs are made with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mavtrack.config import ScenarioConfig
from mavtrack.evaluation.phases import merged
from mavtrack.evaluation.truth import ScenarioTruth

from .recorded_target import RecordedTarget, load_recorded_target
from .sensor import SensorNoise, noisy_measurements
from .truth import (
    Array,
    Mover,
    PitchChange,
    SpeedChange,
    Trajectory,
    Turn,
    add_velocity_noise,
    fly,
)


@dataclass(frozen=True)
class Truth:
    observer: Trajectory
    target: Trajectory

    @property
    def relative_enu_m(self) -> Array:
        rel: Array = self.target.position_enu_m - self.observer.position_enu_m
        return rel


def measurement_times_s(cfg: ScenarioConfig) -> Array:
    """0, dt, 2 dt, ... up to and including the run's duration."""
    n = int(np.floor(cfg.run.duration_s / cfg.run.measurement_interval_s + 1e-9)) + 1
    times: Array = np.arange(n, dtype=np.float64) * cfg.run.measurement_interval_s
    return times


def observer_mover(cfg: ScenarioConfig) -> Mover:
    o = cfg.observer
    turns = tuple(Turn(m.start_s, m.course_deg, m.turn_rate_dps) for m in o.maneuvers)
    return Mover(
        (0.0, 0.0, 0.0),
        o.speed_mps,
        o.course_deg,
        o.pitch_deg,
        turns=turns,
        pitch_changes=tuple(
            PitchChange(p.start_s, p.pitch_deg, p.pitch_rate_dps) for p in o.pitch_changes
        ),
        speed_changes=tuple(
            SpeedChange(c.start_s, c.speed_mps, c.acceleration_mps2) for c in o.speed_changes
        ),
    )


def target_start_enu_m(cfg: ScenarioConfig) -> tuple[float, float, float]:
    """The target at t = 0: the configured range, bearing and elevation from the observer."""
    t = cfg.target
    b, e = np.radians(t.initial_bearing_deg), np.radians(t.initial_elevation_deg)
    r = t.initial_range_m
    start = (r * np.cos(e) * np.sin(b), r * np.cos(e) * np.cos(b), r * np.sin(e))
    return (float(start[0]), float(start[1]), float(start[2]))


def target_mover(cfg: ScenarioConfig) -> Mover:
    """The target starts at the configured range, bearing and elevation from the observer.

    ValueError for a recorded target (``target.recording``): it has no closed-form motion; its
    truth is :func:`truth`'s and its maneuvers :func:`maneuver_intervals_s`'.
    """
    t = cfg.target
    if t.recording is not None or t.speed_mps is None or t.course_deg is None:
        raise ValueError(
            f"the target flies a recording ({t.recording}): it has no Mover; "
            "use sim.scenario.truth and sim.scenario.maneuver_intervals_s"
        )
    m = t.maneuver
    turn = Turn(m.start_s, m.course_deg, m.turn_rate_dps) if m is not None else None
    return Mover(
        target_start_enu_m(cfg),
        t.speed_mps,
        t.course_deg,
        t.pitch_deg,
        turn,
        turns=tuple(Turn(m.start_s, m.course_deg, m.turn_rate_dps) for m in t.maneuvers),
        pitch_changes=tuple(
            PitchChange(p.start_s, p.pitch_deg, p.pitch_rate_dps) for p in t.pitch_changes
        ),
        speed_changes=tuple(
            SpeedChange(c.start_s, c.speed_mps, c.acceleration_mps2) for c in t.speed_changes
        ),
    )


def recorded_target(cfg: ScenarioConfig) -> RecordedTarget | None:
    """The recorded flight the target flies over the run, or None for a synthetic target.

    ValueError naming the file if it cannot be read or does not cover the run (see
    :mod:`sim.recorded_target`). A relative path is taken from the working directory here:
    :func:`mavtrack.config.load_scenario` has already made a file's own relative path absolute.
    """
    t = cfg.target
    if t.recording is None:
        return None
    return load_recorded_target(
        t.recording, t.recording_system_id, t.recording_start_s, cfg.run.duration_s
    )


def maneuver_intervals_s(cfg: ScenarioConfig) -> tuple[tuple[float, float], ...]:
    """Every maneuver of the target as (start_s, end_s), in time order, for per-maneuver phases.

    A synthetic target's turns, pitch changes and speed changes; a recorded target's maneuvers
    as :meth:`sim.recorded_target.RecordedTarget.maneuver_intervals_s` finds them. Maneuvers
    that overlap or touch (one begins as or before another ends: no straight flight between
    them) are merged into one; a change to the value already held (zero length) does nothing
    and is no maneuver; one that begins after the run is dropped, and one still under way at
    its end keeps its true end (so that no step of the run counts as after it).
    """
    recorded = recorded_target(cfg)
    if recorded is None:
        raw = target_mover(cfg).maneuver_intervals_s()
    else:
        t = cfg.target
        raw = recorded.maneuver_intervals_s(
            t.recording_maneuver_turn_rate_dps,
            t.recording_maneuver_acceleration_mps2,
            t.recording_maneuver_window_s,
        )
    return merge_intervals(raw, cfg.run.duration_s)


def merge_intervals(
    intervals: tuple[tuple[float, float], ...], end_s: float
) -> tuple[tuple[float, float], ...]:
    """:func:`mavtrack.evaluation.phases.merged`: the one rule for maneuver intervals."""
    return merged(intervals, end_s)


def sensor_noise(cfg: ScenarioConfig) -> SensorNoise:
    s = cfg.sensor
    return SensorNoise(
        s.range_sigma_m, np.radians(s.bearing_sigma_deg), np.radians(s.elevation_sigma_deg)
    )


def run_rngs(seed: int, runs: int, first: int = 0) -> list[np.random.Generator]:
    """Runs ``first`` .. ``first + runs - 1``: run i's generator is the i-th child of
    ``SeedSequence(seed)`` (``spawn_key=(i,)``, what ``spawn`` gives it), whatever else is
    drawn, so a study cut into chunks draws every run as the whole study does."""
    return [
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
        for i in range(first, first + runs)
    ]


def truth(cfg: ScenarioConfig, rng: np.random.Generator | None = None) -> Truth:
    """The scenario's true paths; with ``rng`` and target velocity noise, a perturbed target."""
    times = measurement_times_s(cfg)
    recorded = recorded_target(cfg)
    if recorded is None:
        target = fly(target_mover(cfg), times)
    else:
        target = recorded.trajectory(times, target_start_enu_m(cfg))
    if rng is not None:
        target = add_velocity_noise(target, cfg.target.velocity_noise_mps2, rng)
    return Truth(fly(observer_mover(cfg), times), target)


@dataclass(frozen=True)
class MonteCarloData(ScenarioTruth):
    """Truth (as evaluation takes it) and measurements of N runs, stacked on the first axis."""

    z: Array = field(kw_only=True)  # (N, T, 3) [range_m, bearing_rad, elevation_rad]
    sigmas: Array = field(kw_only=True)  # (3,) [range_m, bearing_rad, elevation_rad], 1 sigma


def monte_carlo(
    cfg: ScenarioConfig,
    runs: int,
    seed: int,
    on_run: Callable[[int, int], None] | None = None,
    first: int = 0,
) -> MonteCarloData:
    """``runs`` runs of ``cfg`` from run ``first`` on, run i drawn from (seed, i); ``on_run``
    (a progress line) is called after each with the runs drawn and ``runs``."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    noise = sensor_noise(cfg)
    base = truth(cfg)  # the noise-free paths, every run's: truth(cfg, rng) adds the noise to them
    truths, zs = [], []
    for i, rng in enumerate(run_rngs(seed, runs, first), start=1):
        target = add_velocity_noise(base.target, cfg.target.velocity_noise_mps2, rng)
        tr = Truth(base.observer, target)
        truths.append(tr)
        zs.append(noisy_measurements(tr.relative_enu_m, noise, rng))
        if on_run is not None:
            on_run(i, runs)
    return MonteCarloData(
        times_s=truths[0].target.times_s,
        observer_enu_m=np.stack([t.observer.position_enu_m for t in truths]),
        target_enu_m=np.stack([t.target.position_enu_m for t in truths]),
        target_vel_enu_mps=np.stack([t.target.velocity_enu_mps for t in truths]),
        maneuver_intervals_s=maneuver_intervals_s(cfg),
        z=np.stack(zs),
        sigmas=noise.sigmas(),
    )
