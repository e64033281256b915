"""Configuration files (config/*.toml) as pydantic models: frozen, extra="forbid", units in names.

Validation happens here, once, at the edge; the rest of the code receives plain values
(:class:`mavtrack.filter.FilterParams`, :class:`sim.Mover`, ...). A bad file raises
:class:`ConfigError` naming the file, the field and the problem.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final, Literal, TypeVar, cast

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .errors import ConfigError as ConfigError  # defined there for mavtrack.cli; exported here
from .filter import Estimator, FilterParams, Imm, ImmParams, PaperFilter, Vsimm
from .service.binding import FixedAddress, parse_source


class _Model(BaseModel):
    # inf and nan are valid TOML floats; no setting here means either
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


# Upper bounds, each on one principle: beyond it a value means nothing physical, and squared
# (a variance) and carried through the filter it would leave float64 or the float32 wire.
MAX_ACCELERATION_MPS2: Final = 1000.0  # 100 g: no airframe; plant noise and maneuver sigmas
MAX_SPEED_MPS: Final = 10_000.0  # faster than orbital speed (7.8 km/s)
MAX_DISTANCE_M: Final = 10_000_000.0  # a quarter of the Earth's circumference
MAX_DURATION_S: Final = 86_400.0 * 365  # a year of any interval or time span

# the estimators' defaults, written once in mavtrack.filter and read here
_FP: Final = FilterParams()
_IMM: Final = ImmParams()


class RunConfig(_Model):
    duration_s: float = Field(gt=0, le=MAX_DURATION_S, description="length of the run")
    measurement_interval_s: float = Field(
        ge=1e-3, le=MAX_DURATION_S, description="time between sensor measurements"
    )


class ManeuverConfig(_Model):
    start_s: float = Field(ge=0, description="time the turn begins, from the start of the run")
    course_deg: float = Field(ge=-360, le=360, description="course after the turn")
    turn_rate_dps: float = Field(
        gt=0, le=360, description="turn rate; the turn goes the shorter way"
    )


class PitchChangeConfig(_Model):
    """A climb or descent begun or ended: the pitch goes to ``pitch_deg`` at a constant rate."""

    start_s: float = Field(ge=0, description="time the change begins, from the start of the run")
    pitch_deg: float = Field(ge=0, le=180, description="pitch after it, from the vertical")
    pitch_rate_dps: float = Field(gt=0, le=360)


class SpeedChangeConfig(_Model):
    """A speed change along the track: the speed goes to ``speed_mps`` at a constant
    acceleration (or deceleration). No default for either: a maneuver is what the scenario is
    about, so each is written out, as a turn's rate is."""

    start_s: float = Field(ge=0, description="time the change begins, from the start of the run")
    speed_mps: float = Field(ge=0, le=MAX_SPEED_MPS, description="speed after it")
    acceleration_mps2: float = Field(
        gt=0, le=MAX_ACCELERATION_MPS2, description="along the track, magnitude; sign as needed"
    )


class ObserverConfig(_Model):
    speed_mps: float = Field(ge=0, le=MAX_SPEED_MPS)
    course_deg: float = Field(ge=-360, le=360, description="clockwise from north")
    pitch_deg: float = Field(
        default=90.0, ge=0, le=180, description="from the vertical: 90 = level"
    )
    maneuvers: tuple[ManeuverConfig, ...] = Field(default=(), description="turns, in time order")
    pitch_changes: tuple[PitchChangeConfig, ...] = Field(
        default=(), description="climbs and descents, in time order; none: the pitch is held"
    )
    speed_changes: tuple[SpeedChangeConfig, ...] = Field(
        default=(), description="accelerations and decelerations, in time order; none: constant"
    )


# How a recorded target's maneuvers are found (sim.recorded_target): the velocity's mean rate
# of change over a window. Defaults, each on a stated principle (none tuned on a result):
# 1 deg/s, the slowest maneuver rate of the shipped scenarios (scenario3's pitch changes), so a
# recorded maneuver is at least as marked as the gentlest synthetic one; 1 m/s^2, ten times the
# shipped scenarios' truth plant noise (0.1 m/s^2, 1 sigma), beyond what a nearly-constant-
# velocity target's noise explains; 3 s, more than ten fixes of ArduPilot's 4-5 Hz
# GLOBAL_POSITION_INT (one bad fix cannot make a maneuver) and far shorter than the shipped
# scenarios' shortest maneuver (20 s).
DEFAULT_RECORDING_TURN_RATE_DPS: Final = 1.0
DEFAULT_RECORDING_ACCELERATION_MPS2: Final = 1.0
DEFAULT_RECORDING_WINDOW_S: Final = 3.0
# The shortest window: 0.5 s, two fix intervals of ArduPilot's usual 4-5 Hz GLOBAL_POSITION_INT.
# A window within one interval sees the rounding of single fixes (1e-7 deg, 1 cm/s) as the
# velocity turning: at 0.1 s a 4 Hz recording of a straight flight shows a false maneuver every
# few seconds, at 0.25 s none (tests/sim/test_recorded_target.py); twice that for a margin.
MIN_RECORDING_WINDOW_S: Final = 0.5
# The most window centres (run.duration_s / (W/10)) a recorded target's maneuvers are looked for
# at: with the shortest window a run of 50,000 s (13.9 h), with the default 3 s of 300,000 s
# (83 h), longer than a UAV's recorded flight; each centre costs a few hundred bytes of work.
MAX_RECORDING_WINDOW_CENTRES: Final = 1_000_000


# The keys that give a synthetic target's motion, and those that only a recorded one takes.
_SYNTHETIC_MOTION_KEYS: Final = (
    "speed_mps",
    "course_deg",
    "pitch_deg",
    "maneuver",
    "maneuvers",
    "pitch_changes",
    "speed_changes",
)
_RECORDING_KEYS: Final = (
    "recording_system_id",
    "recording_start_s",
    "recording_maneuver_turn_rate_dps",
    "recording_maneuver_acceleration_mps2",
    "recording_maneuver_window_s",
)


class TargetConfig(_Model):
    """The target: placed at ``initial_*`` from the observer at t = 0, then either flying the
    synthetic motion of ``speed_mps``, ``course_deg``, ... or, with ``recording``, the
    GLOBAL_POSITION_INT flight path of a tlog (see :mod:`sim.recorded_target`)."""

    initial_range_m: float = Field(gt=0, le=MAX_DISTANCE_M)
    initial_bearing_deg: float = Field(ge=-360, le=360, description="clockwise from north")
    initial_elevation_deg: float = Field(
        ge=-90, le=90, description="above the observer's horizontal"
    )
    speed_mps: float | None = Field(
        default=None, ge=0, le=MAX_SPEED_MPS, description="required unless `recording`"
    )
    course_deg: float | None = Field(
        default=None, ge=-360, le=360, description="required unless `recording`"
    )
    pitch_deg: float = Field(
        default=90.0, ge=0, le=180, description="from the vertical: 90 = level"
    )
    velocity_noise_mps2: float = Field(
        default=0.0, ge=0, le=MAX_ACCELERATION_MPS2, description="truth plant noise, 1 sigma"
    )
    maneuver: ManeuverConfig | None = None
    maneuvers: tuple[ManeuverConfig, ...] = Field(
        default=(), description="further turns after `maneuver`, in time order"
    )
    pitch_changes: tuple[PitchChangeConfig, ...] = Field(
        default=(), description="climbs and descents, in time order"
    )
    speed_changes: tuple[SpeedChangeConfig, ...] = Field(
        default=(), description="accelerations and decelerations, in time order; none: constant"
    )
    recording: str | None = Field(
        default=None,
        min_length=1,
        max_length=4096,
        description="a tlog whose GLOBAL_POSITION_INT the target flies, relative to the "
        "scenario file's directory (or absolute); none: the synthetic motion above",
    )
    recording_system_id: int | None = Field(
        default=None,
        ge=1,
        le=255,
        description="whose fixes; none: the sender with the most, as for a recorded observer",
    )
    recording_start_s: float = Field(
        default=0.0,
        ge=0,
        le=MAX_DURATION_S,
        description="the scenario's t = 0, in s after the recording's first usable fix; "
        "0: the whole recorded flight from its start",
    )
    recording_maneuver_turn_rate_dps: float = Field(
        default=DEFAULT_RECORDING_TURN_RATE_DPS,
        gt=0,
        le=360,
        description="a maneuver: the velocity's direction turning faster (mean over the "
        "window); 1 deg/s, the slowest rate of the shipped scenarios' maneuvers",
    )
    recording_maneuver_acceleration_mps2: float = Field(
        default=DEFAULT_RECORDING_ACCELERATION_MPS2,
        gt=0,
        le=MAX_ACCELERATION_MPS2,
        description="or the velocity changing faster (mean over the window); 1 m/s^2, ten "
        "times the shipped scenarios' truth plant noise",
    )
    recording_maneuver_window_s: float = Field(
        default=DEFAULT_RECORDING_WINDOW_S,
        ge=MIN_RECORDING_WINDOW_S,
        le=3600,
        description="the window the rates are averaged over; 3 s, more than ten fixes at "
        "ArduPilot's 4-5 Hz, far shorter than the shipped scenarios' shortest maneuver (20 s); "
        "at least 0.5 s, two fix intervals at 4-5 Hz (a shorter window takes the rounding of "
        "single fixes for maneuvers), and long enough that the run has at most 1,000,000 "
        "window centres (run.duration_s x 10 / W)",
    )

    @field_validator("recording")
    @classmethod
    def _a_path(cls, recording: str | None) -> str | None:
        if recording is not None and ("\0" in recording or not recording.strip()):
            raise ValueError("must be a file's path")
        return recording

    @model_validator(mode="after")
    def _recorded_or_synthetic(self) -> TargetConfig:
        # by value, not by presence: a dumped scenario (the truth file's) holds every key
        fields = type(self).model_fields
        if self.recording is not None:
            extra = [k for k in _SYNTHETIC_MOTION_KEYS if getattr(self, k) != fields[k].default]
            if extra:
                keys = ", ".join(f"target.{k}" for k in extra)
                raise ValueError(f"{keys}: not used with target.recording (it flies the recording)")
        else:
            extra = [k for k in _RECORDING_KEYS if getattr(self, k) != fields[k].default]
            if extra:
                keys = ", ".join(f"target.{k}" for k in extra)
                raise ValueError(f"{keys}: only used with target.recording")
            missing = [k for k in ("speed_mps", "course_deg") if getattr(self, k) is None]
            if missing:
                keys = ", ".join(f"target.{k}" for k in missing)
                raise ValueError(f"{keys}: required (unless target.recording is given)")
        return self

    def turns(self) -> tuple[ManeuverConfig, ...]:
        """Every course turn in time order: `maneuver` first, then `maneuvers`."""
        return ((self.maneuver,) if self.maneuver is not None else ()) + self.maneuvers


class SensorConfig(_Model):
    range_sigma_m: float = Field(gt=0, le=MAX_DISTANCE_M)
    bearing_sigma_deg: float = Field(gt=0, le=180)
    elevation_sigma_deg: float = Field(gt=0, le=90)


class ImmConfig(_Model):
    """The IMM's own values; see :class:`mavtrack.filter.ImmParams` for the reasons (and the
    defaults, which are taken from it: written once)."""

    turn_rate_dps: float = Field(
        default=_IMM.turn_rate_dps, gt=0, le=360, description="the turning modes' rate"
    )
    turn_sigma_w_mps2: float = Field(
        default=_IMM.turn_sigma_w_mps2,
        ge=0,
        le=MAX_ACCELERATION_MPS2,
        description="turning modes' plant noise",
    )
    # a sojourn shorter than 0.1 s switches faster than any sensor measures (and 1/sojourn
    # in the generator's exponential would overflow near 0)
    sojourn_cv_s: float = Field(
        default=_IMM.sojourn_cv_s,
        ge=0.1,
        le=MAX_DURATION_S,
        description="mean time flying straight",
    )
    sojourn_turn_s: float = Field(
        default=_IMM.sojourn_turn_s, ge=0.1, le=MAX_DURATION_S, description="mean time in a turn"
    )
    modes: tuple[Literal["cv", "right", "left", "maneuver"], ...] = Field(
        default=cast(tuple[Literal["cv", "right", "left", "maneuver"], ...], _IMM.modes),
        description="'cv' first, then the maneuvering modes",
    )
    maneuver_sigma_w_mps2: float = Field(
        default=_IMM.maneuver_sigma_w_mps2,
        ge=0,
        le=MAX_ACCELERATION_MPS2,
        description="the 'maneuver' mode's noise",
    )

    @field_validator("modes")
    @classmethod
    def _cv_first_each_once(cls, modes: tuple[str, ...]) -> tuple[str, ...]:
        if len(modes) < 2 or modes[0] != "cv" or len(set(modes)) != len(modes):
            raise ValueError(
                "'cv' first, then one or more of 'right', 'left', 'maneuver', each once"
            )
        return modes


class FilterConfig(_Model):
    """The estimator; see :class:`mavtrack.filter.FilterParams` for what each value means (and
    the defaults, which are taken from it: written once).

    ``method`` picks the estimator: "paper" (the paper's EKF), "imm" (the interacting multiple
    model, which shares the measurement model, gate, window and initiation above, takes its
    straight mode's plant noise from ``sigma_w_mps2`` and the rest from ``[filter.imm]``) or
    "vsimm" (the straight model alone, switching the IMM's model group on and off). It is read
    in one place, :meth:`estimator`.
    """

    method: Literal["paper", "imm", "vsimm"] = "paper"
    sigma_w_mps2: float = Field(default=_FP.sigma_w_mps2, ge=0, le=MAX_ACCELERATION_MPS2)
    window: int = Field(default=_FP.window, ge=1, le=100)
    confidence: float = Field(default=_FP.confidence, gt=0, lt=1)
    fudge_factor: float = Field(
        default=_FP.fudge_factor, ge=1, le=1e4, description="Q x this: 100x sigma"
    )
    gate_confidence: float = Field(default=_FP.gate_confidence, gt=0, lt=1)
    initiation: Literal["two_point", "single_point"] = _FP.initiation
    init_speed_sigma_mps: float = Field(default=_FP.init_speed_sigma_mps, gt=0, le=MAX_SPEED_MPS)
    imm: ImmConfig = ImmConfig()

    def params(self) -> FilterParams:
        return FilterParams(**self.model_dump(exclude={"method", "imm"}))

    def imm_params(self) -> ImmParams:
        return ImmParams(base=self.params(), **self.imm.model_dump())

    def estimator(self) -> Estimator[Any]:
        """The estimator ``method`` names: the one place the method is read."""
        if self.method == "imm":
            return Imm(self.imm_params())
        if self.method == "vsimm":
            return Vsimm(self.imm_params())
        return PaperFilter(self.params())


class EvaluationConfig(_Model):
    """The acceptance criterion of Table 2 (course and speed from the paper; elevation and the
    vertical speed ours)."""

    course_tolerance_deg: float = Field(default=3.0, gt=0)
    speed_tolerance_mps: float = Field(default=1.0, gt=0)
    elevation_tolerance_deg: float = Field(default=0.33, gt=0)
    vertical_speed_tolerance_mps: float = Field(
        default=1.0,
        gt=0,
        description="ours (the paper scores no vertical): the paper's speed tolerance, 1 m/s, "
        "applied to the up component of the target's velocity; not part of Table 2's total",
    )


class PaperSegment(_Model):
    course_s: float
    speed_s: float
    elevation_s: float
    total_s: float


class PaperResults(_Model):
    """Table 2's single-run convergence times, for printing beside ours (never for tuning)."""

    before: PaperSegment
    after: PaperSegment


class OriginConfig(_Model):
    """A geodetic point (WGS-84): where a local east-north-up frame is tied to the Earth."""

    latitude_deg: float = Field(ge=-90, le=90)
    longitude_deg: float = Field(ge=-180, le=180)
    altitude_m: float = Field(ge=-1000, le=100_000, description="height above the ellipsoid")


# ArduPilot SITL's default home (Canberra Model Aircraft Club), 1000 m up.
DEFAULT_ORIGIN = OriginConfig(latitude_deg=-35.363261, longitude_deg=149.165230, altitude_m=1000.0)


class ScenarioConfig(_Model):
    name: str
    description: str = ""
    origin: OriginConfig = DEFAULT_ORIGIN  # the observer's position at t = 0
    run: RunConfig
    observer: ObserverConfig
    target: TargetConfig
    sensor: SensorConfig
    filter: FilterConfig = FilterConfig()
    evaluation: EvaluationConfig = EvaluationConfig()
    paper: PaperResults | None = None

    @model_validator(mode="after")
    def _maneuver_inside_run(self) -> ScenarioConfig:
        m = self.target.maneuver
        if m is not None and m.start_s >= self.run.duration_s:
            raise ValueError(
                f"target.maneuver.start_s ({m.start_s}) must be before run.duration_s "
                f"({self.run.duration_s})"
            )
        t, o = self.target, self.observer
        if t.course_deg is not None:  # else a recording: no synthetic maneuvers
            turn_keys = ["target.maneuver"] if t.maneuver is not None else []
            turn_keys += [f"target.maneuvers.{i}" for i in range(len(t.maneuvers))]
            _check_in_order("target turns", t.course_deg, t.turns(), turn_keys)
        _check_in_order("observer.maneuvers", o.course_deg, o.maneuvers)
        _check_in_order("target.pitch_changes", t.pitch_deg, t.pitch_changes)
        _check_in_order("observer.pitch_changes", o.pitch_deg, o.pitch_changes)
        if t.speed_mps is not None:
            _check_in_order("target.speed_changes", t.speed_mps, t.speed_changes)
        _check_in_order("observer.speed_changes", o.speed_mps, o.speed_changes)
        if t.recording is not None:
            window = min(t.recording_maneuver_window_s, self.run.duration_s)
            if self.run.duration_s * 10.0 / window > MAX_RECORDING_WINDOW_CENTRES:
                raise ValueError(
                    f"target.recording_maneuver_window_s ({t.recording_maneuver_window_s:g} s) "
                    f"over run.duration_s ({self.run.duration_s:g} s): more than "
                    f"{MAX_RECORDING_WINDOW_CENTRES:,} window centres (one every W/10 s); "
                    f"take a window of at least "
                    f"{self.run.duration_s * 10.0 / MAX_RECORDING_WINDOW_CENTRES:g} s"
                )
        changes: dict[str, Sequence[ManeuverConfig | PitchChangeConfig | SpeedChangeConfig]] = {
            "target turns": t.turns(),
            "target.pitch_changes": t.pitch_changes,
            "target.speed_changes": t.speed_changes,
            "observer.maneuvers": o.maneuvers,
            "observer.pitch_changes": o.pitch_changes,
            "observer.speed_changes": o.speed_changes,
        }
        late = [k for k, v in changes.items() if any(c.start_s >= self.run.duration_s for c in v)]
        if late:
            raise ValueError(
                f"every maneuver must start before run.duration_s ({self.run.duration_s}): "
                f"not so in {', '.join(late)}"
            )
        if not math.isfinite(self.run.duration_s / self.run.measurement_interval_s):
            raise ValueError("run.duration_s / run.measurement_interval_s is not finite")
        return self


def _check_in_order(
    what: str,
    initial: float,
    changes: Sequence[ManeuverConfig | PitchChangeConfig | SpeedChangeConfig],
    keys: Sequence[str] | None = None,
) -> None:
    """Each change must begin after the previous one has ended (turns the shorter way), and
    end within :data:`MAX_DURATION_S` of its start (a slower ramp, 1e-310 deg/s say, would end
    at infinity: no maneuver of any run). ``keys``: each change's key (default ``what.i``)."""
    value, end_s = initial, -math.inf
    for i, c in enumerate(changes):
        if c.start_s < end_s:
            raise ValueError(
                f"{what}: the one at {c.start_s} s begins before the last ends ({end_s:g} s)"
            )
        if isinstance(c, ManeuverConfig):
            delta = 180.0 - (180.0 - (c.course_deg - value)) % 360.0
            value, rate, rate_key, unit = c.course_deg, c.turn_rate_dps, "turn_rate_dps", "deg"
        elif isinstance(c, PitchChangeConfig):
            delta = c.pitch_deg - value
            value, rate, rate_key, unit = c.pitch_deg, c.pitch_rate_dps, "pitch_rate_dps", "deg"
        else:
            delta = c.speed_mps - value
            value, rate, unit = c.speed_mps, c.acceleration_mps2, "m/s"
            rate_key = "acceleration_mps2"
        length_s = abs(delta) / rate
        if not length_s <= MAX_DURATION_S:  # also inf: 180 / 1e-310 overflows
            key = keys[i] if keys is not None else f"{what}.{i}"
            raise ValueError(
                f"{key}.{rate_key} ({rate:g}): the change of {abs(delta):g} {unit} would take "
                f"{length_s:g} s, longer than {MAX_DURATION_S:g} s (a year)"
            )
        end_s = c.start_s + length_s


M = TypeVar("M", bound=BaseModel)


def _describe(err: ValidationError, model: type[BaseModel]) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        if e["type"] == "extra_forbidden":
            lines.append(f"{loc}: unknown key{_suggest(e['loc'], model)}")
        elif isinstance(e.get("input"), dict):  # a whole table: the message says what is wrong
            lines.append(f"{loc}: {e['msg']}")
        else:
            lines.append(f"{loc}: {e['msg']} (got {e.get('input')!r})")
    return "; ".join(lines)


def _suggest(loc: tuple[Any, ...], model: type[BaseModel]) -> str:
    """'; did you mean ...?' for a misspelled key or a key with the wrong unit suffix."""
    fields: dict[str, Any] = dict(model.model_fields)
    for part in loc[:-1]:
        info = fields.get(str(part))
        sub = getattr(info, "annotation", None) if info is not None else None
        sub = next((a for a in getattr(sub, "__args__", (sub,)) if isinstance(a, type)), sub)
        if not (isinstance(sub, type) and issubclass(sub, BaseModel)):
            return ""
        fields = dict(sub.model_fields)
    key = str(loc[-1])
    stem = key.rsplit("_", 1)[0]
    same_stem = [f for f in fields if f.rsplit("_", 1)[0] == stem]
    close = same_stem or difflib.get_close_matches(key, list(fields), n=1)
    return f"; did you mean {close[0]!r}?" if close else f"; expected one of {sorted(fields)}"


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Set ``dotted.key=value`` in parsed TOML data; the value is read as TOML (1, 0.5, "x")."""
    key, sep, raw = assignment.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"override {assignment!r}: expected KEY=VALUE, e.g. filter.window=7")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word: take it as a string
    *parents, leaf = key.strip().split(".")
    node = data
    for part in parents:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"override {assignment!r}: {part!r} is not a table")
        node = child
    node[leaf] = value


def _validate(data: dict[str, Any], model: type[M], overrides: Sequence[str], where: str) -> M:
    """``data`` with ``overrides`` (KEY=VALUE) applied, validated; problems say ``where``."""
    for assignment in overrides:
        apply_override(data, assignment)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{where}: {_describe(exc, model)}") from exc


def from_overrides(model: type[M], overrides: Sequence[str]) -> M:
    """The model's defaults with ``overrides`` (KEY=VALUE) applied and validated."""
    return _validate({}, model, overrides, "--set")


def load(path: str | Path, model: type[M], overrides: Sequence[str] = ()) -> M:
    """Read and validate a TOML file, after ``overrides`` (KEY=VALUE); problems name the file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    return _validate(data, model, overrides, str(path))


class OwnshipConfig(_Model):
    """The observer's GLOBAL_POSITION_INT: whose, how much is kept, and what is plausible.

    Defaults, each on a stated principle (none tuned on a result):
    ``position_tolerance_m`` is ArduPilot EKF3's GPS glitch radius (EK3_GLITCH_RAD, 25 m);
    ``max_acceleration_mps2`` 5 g, more than a multirotor or a UAV airframe pulls;
    ``confirm_s`` ArduPilot EKF3's time before it falls back to a GPS it has been rejecting
    (10 s, gpsRetryTimeUseTAS_ms); ``max_step_ahead_s`` is ``track.lost_after_s``: a longer
    step forward would lose every track, so it must be confirmed before it is acted on.
    """

    component_id: int = Field(
        default=1, ge=0, le=255, description="whose fixes are the ownship: 1 = the autopilot"
    )
    max_fixes: int = Field(
        default=256, ge=2, le=100_000, description="ownship fixes kept for interpolation"
    )
    max_gap_s: float = Field(
        default=2.0, gt=0, le=3600, description="longest gap to interpolate across"
    )
    max_extrapolation_s: float = Field(
        default=0.5, ge=0, le=60, description="how far past the last fix a measurement may be"
    )
    position_tolerance_m: float = Field(
        default=25.0, gt=0, le=MAX_DISTANCE_M, description="off the motion its neighbours imply"
    )
    max_acceleration_mps2: float = Field(default=49.0, gt=0, le=MAX_ACCELERATION_MPS2)
    max_step_ahead_s: float = Field(
        default=10.0, gt=0, le=MAX_DURATION_S, description="a clock this far ahead: unconfirmed"
    )
    confirm_s: float = Field(
        default=10.0, gt=0, le=3600, description="a new timeline must hold this long"
    )


class ValidationConfig(_Model):
    """What the tracker refuses, beyond the plainly invalid (NaN, range <= 0, ...)."""

    max_future_s: float = Field(
        default=5.0, gt=0, le=3600, description="a measurement this far past the newest fix"
    )
    restart_jump_s: float = Field(
        default=5.0,
        gt=0,
        le=3600,
        description="an ownship clock this far back: a restart, once its new timeline holds",
    )
    # What the sensor and the wire can carry: a range beyond the line of sight of two points
    # 80 km up (2 x 1,010 km) is a "no return" value (FLT_MAX, 1e22), not a target.
    max_range_m: float = Field(default=2_000_000.0, gt=0, le=MAX_DISTANCE_M)
    # Finer than any sensor (1 mm, 0.2 arcsec): a smaller sigma is a unit error, not a sensor.
    min_range_sigma_m: float = Field(default=1e-3, gt=0)
    min_angle_sigma_rad: float = Field(default=1e-6, gt=0)


# Where a geolocated fix can be: below the Dead Sea's shore (-430 m) with a margin, up to the
# Karman line. Beyond either it is a unit error or a "no data" value, not a target.
MIN_TARGET_ALTITUDE_M: Final = -1000.0
MAX_TARGET_ALTITUDE_M: Final = 100_000.0


class InputsConfig(_Model):
    """The standard MAVLink inputs (common.xml): CAMERA_TRACKING_GEO_STATUS and ADSB_VEHICLE,
    fused as position fixes (see :mod:`mavtrack.service.standard_inputs`).

    Defaults, each on a stated principle (none tuned on a result):
    ``max_fix_age_s`` is ``ownship.max_extrapolation_s``: neither message carries a time, so it
    is placed on the vehicle's clock by its newest ownship fix plus the receiver's time since
    that fix arrived, and that is not extrapolated further than the ownship itself is;
    ``min_accuracy_m`` 1 cm, finer than any geolocation (a smaller value is a unit error);
    ``max_accuracy_m`` 10 km, where a fix no longer says which target it is.
    ADSB_VEHICLE carries no accuracy in common.xml, so it is assumed at the least that ADS-B
    Out must meet (FAA 14 CFR 91.227): NACp 8, 95 % of fixes within 0.05 NM (92.6 m)
    horizontally, which for a circular Gaussian is 2.448 sigma: 37.8 m per axis; a geometric
    altitude at GVA 2 (45 m at 95 %, 1.96 sigma): 23 m; a pressure (QNH) altitude at RVSM's
    bound on the altimetry system error (200 ft, 61 m), taken as one sigma (conservative:
    non-RVSM aircraft are bound by no tighter figure). ``adsb_max_tslc_s`` is
    ``track.coast_after_s``: an older report could not keep a track from coasting anyway.

    The pointing inputs (ATTITUDE, GIMBAL_DEVICE_ATTITUDE_STATUS with DISTANCE_SENSOR or
    LANDING_TARGET; :mod:`mavtrack.service.pointing_inputs`): ``max_attitude_age_s`` is one
    period of the 5 Hz GIMBAL_DEVICE_ATTITUDE_STATUS common.xml recommends. None of these
    messages states its angle accuracy, and LANDING_TARGET no range accuracy either: the
    defaults are the paper's sensor (Table 1: 10 m, 0.33 deg), the one this filter is
    specified for; set your sensor's. A DISTANCE_SENSOR is not known to be on the gimbal unless
    ``gimbal_rangefinder_id`` says so (ArduPilot's first rangefinder, id 0, usually looks down
    for the altitude): None by default.
    """

    max_fix_age_s: float = Field(
        default=0.5, gt=0, le=60, description="the newest ownship fix older than this: refused"
    )
    min_accuracy_m: float = Field(
        default=0.01, gt=0, le=1000, description="1 sigma, finer: refused"
    )
    max_accuracy_m: float = Field(
        default=10_000.0, gt=0, le=MAX_DISTANCE_M, description="1 sigma, wider: refused"
    )
    adsb_horizontal_sigma_m: float = Field(
        default=37.8, gt=0, le=MAX_DISTANCE_M, description="per axis: NACp 8 (92.6 m, 95 %)"
    )
    adsb_geometric_altitude_sigma_m: float = Field(
        default=23.0, gt=0, le=MAX_DISTANCE_M, description="GVA 2 (45 m, 95 %)"
    )
    adsb_pressure_altitude_sigma_m: float = Field(
        default=61.0, gt=0, le=MAX_DISTANCE_M, description="RVSM's 200 ft, as one sigma"
    )
    adsb_max_tslc_s: int = Field(
        default=3, ge=0, le=255, description="a report older than this (tslc): refused"
    )
    max_attitude_age_s: float = Field(
        default=0.2, gt=0, le=10, description="an attitude sample stands for this long"
    )
    gimbal_component_id: int | None = Field(
        default=None, ge=0, le=255, description="the gimbal ranges pair with; None: the one heard"
    )
    gimbal_device_id: int | None = Field(
        default=None, ge=0, le=255, description="its gimbal_device_id; None: any"
    )
    max_gimbals_per_vehicle: int = Field(
        default=8, ge=1, le=256, description="beyond, the least recently heard is dropped"
    )
    gimbal_rangefinder_id: int | None = Field(
        default=None, ge=0, le=255, description="the DISTANCE_SENSOR id boresighted on the gimbal"
    )
    rangefinder_sigma_m: float = Field(
        default=10.0, gt=0, le=MAX_DISTANCE_M, description="when its covariance is unknown"
    )
    gimbal_angle_sigma_rad: float = Field(
        default=math.radians(0.33), gt=0, le=math.pi / 2, description="pointing, 1 sigma"
    )
    landing_target_camera: Literal["body", "gimbal"] = Field(
        default="body", description="LANDING_TARGET's camera: fixed looking down, or on the gimbal"
    )
    landing_target_distance_sigma_m: float = Field(
        default=10.0, gt=0, le=MAX_DISTANCE_M, description="LANDING_TARGET distance, 1 sigma"
    )
    landing_target_angle_sigma_rad: float = Field(
        default=math.radians(0.33), gt=0, le=math.pi / 2, description="its angles, 1 sigma"
    )

    @model_validator(mode="after")
    def _ordered(self) -> InputsConfig:
        if self.min_accuracy_m >= self.max_accuracy_m:
            raise ValueError("inputs.min_accuracy_m must be less than inputs.max_accuracy_m")
        for name in (
            "adsb_horizontal_sigma_m",
            "adsb_geometric_altitude_sigma_m",
            "adsb_pressure_altitude_sigma_m",
        ):
            if not self.min_accuracy_m <= getattr(self, name) <= self.max_accuracy_m:
                raise ValueError(f"inputs.{name} must be within inputs.min/max_accuracy_m")
        return self


class TrackLifeConfig(_Model):
    """When a track stops being trusted (on the sender's clock, not the wall clock), and how
    many there may be. ``max_tracks_per_vehicle`` x ``service.max_vehicles`` (4,096) is about
    what the service sustains at 1 Hz each (3,262 measurements/s measured by ``mavtrack
    bench``): more tracks than that could not all be served live anyway. The bound holds per
    key space (the project's target ids, and each standard input's: ADS-B, camera, gimbal,
    LANDING_TARGET), so that a flood in one (spoofed ADS-B) evicts only its own tracks."""

    coast_after_s: float = Field(
        default=3.0, gt=0, le=86_400, description="no fused measurement: coasting"
    )
    lost_after_s: float = Field(
        default=10.0, gt=0, le=86_400, description="and then: lost, deleted"
    )
    max_tracks_per_vehicle: int = Field(
        default=256, ge=1, le=1_000_000, description="beyond, the stalest track is evicted"
    )

    @model_validator(mode="after")
    def _ordered(self) -> TrackLifeConfig:
        if self.lost_after_s <= self.coast_after_s:
            raise ValueError("track.lost_after_s must be greater than track.coast_after_s")
        return self


class SourcesConfig(_Model):
    """Who may feed the tracker: "SYSTEM/COMPONENT" strings, each optionally bound to an
    address ("1/1@127.0.0.1" or "1/1@127.0.0.1:14555"); empty means anyone. A source without
    a configured address is bound to the one it is first heard from; it may move after
    ``rebind_after_s`` of silence there (a restarted router or sender)."""

    allowed: tuple[str, ...] = ()
    rebind_after_s: float = Field(default=10.0, gt=0, le=86_400)

    @model_validator(mode="after")
    def _well_formed(self) -> SourcesConfig:
        for s in self.allowed:
            try:
                parse_source(s)
            except ValueError as exc:
                raise ValueError(f"sources.allowed: {exc}") from None
        return self

    def ids(self) -> frozenset[tuple[int, int]]:
        return frozenset(parse_source(s)[0] for s in self.allowed)

    def addresses(self) -> dict[tuple[int, int], FixedAddress]:
        return {k: a for k, a in (parse_source(s) for s in self.allowed) if a is not None}


class FrameConfig(_Model):
    """The tracker's ENU frame: tied to ``origin``, or to the first ownship fix without one."""

    origin: OriginConfig | None = None


class ServiceConfig(_Model):
    """The service's own ids and rates, and the bounds on what input can make it hold.

    Intervals are bounded below where a shorter one only burns a core (a heartbeat is 1 Hz in
    MAVLink; 10 Hz is the most any peer makes use of).
    """

    system_id: int = Field(default=1, ge=1, le=255, description="the UAV's system")
    component_id: int = Field(default=191, ge=1, le=255, description="191: onboard computer")
    heartbeat_interval_s: float = Field(default=1.0, ge=0.1, le=3600)
    counters_interval_s: float = Field(default=10.0, ge=0.1, le=86_400)
    queue_size: int = Field(
        default=4096, ge=1, le=1_000_000, description="datagrams waiting; oldest dropped"
    )
    log_interval_s: float = Field(
        default=5.0, ge=0.1, le=86_400, description="one log line per reason"
    )
    adsb_icao_base: int = Field(
        default=0xA7C000, ge=0, le=0xFFFFFF - 0xFFFF, description="ADSB_VEHICLE address + target id"
    )
    max_vehicles: int = Field(
        default=16, ge=1, le=256, description="beyond, one silent for lost_after_s makes room"
    )
    # Each source counted on its own in the counters (the rest summed as "other"): 32 x the
    # reasons is a line of a few kB, while one vehicle has a handful of components.
    max_sources: int = Field(default=32, ge=1, le=65_536)


class TrackerConfig(_Model):
    """config/tracker.toml: the tracker service."""

    filter: FilterConfig = FilterConfig()
    ownship: OwnshipConfig = OwnshipConfig()
    frame: FrameConfig = FrameConfig()
    validation: ValidationConfig = ValidationConfig()
    inputs: InputsConfig = InputsConfig()
    track: TrackLifeConfig = TrackLifeConfig()
    sources: SourcesConfig = SourcesConfig()
    service: ServiceConfig = ServiceConfig()


def load_tracker(path: str | Path | None, overrides: Sequence[str] = ()) -> TrackerConfig:
    """The tracker's file (None: the built-in defaults, which are config/tracker.toml's), then
    ``overrides``."""
    if path is None:
        return from_overrides(TrackerConfig, overrides)
    return load(path, TrackerConfig, overrides)


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> ScenarioConfig:
    """Read and validate a scenario; a relative ``target.recording`` (also one given in
    ``overrides``) is taken relative to the file's directory and made absolute, so the loaded
    scenario (and the truth file that carries it) names the recording wherever it is used."""
    cfg = load(path, ScenarioConfig, overrides)
    recording = cfg.target.recording
    if recording is not None and not Path(recording).is_absolute():
        resolved = str((Path(path).parent / recording).resolve())
        cfg = cfg.model_copy(
            update={"target": cfg.target.model_copy(update={"recording": resolved})}
        )
    return cfg
