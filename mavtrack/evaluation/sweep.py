"""One setting over several values, every method on the same runs at each: ``compare --sweep``.

``--sweep filter.imm.sojourn_cv_s=120,1200,12000`` reruns :func:`.compare.compare` with the
setting overridden by each value in turn (as ``--set`` would) and the same seed: for a filter
setting the measurements are the same at every value and only the filters differ (a setting of
the run, the target or the sensor changes the measurements too). ``filter.method`` cannot be
swept: compare runs every method anyway. The values are a TOML
array's elements without the brackets: numbers, booleans, quoted strings or lists of them
(``filter.imm.modes=["cv","right","left"],["cv","right","left","maneuver"]``).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from typing import Any

from .compare import Comparison, comparison_json, summary_lines


@dataclass(frozen=True)
class Sweep:
    key: str  # a dotted config key, as --set takes it
    values: tuple[Any, ...]  # parsed TOML values, in the order given

    def override(self, value: Any) -> str:
        """The ``--set`` text that gives ``key`` this value."""
        return f"{self.key}={_toml_literal(value)}"


def parse_sweep(text: str) -> Sweep:
    """``KEY=V1,V2,...`` -> :class:`Sweep`; a ValueError that says what is wrong otherwise."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or not raw.strip():
        raise ValueError(f"--sweep wants KEY=V1,V2,..., got {text!r}")
    if key == "filter.method":
        raise ValueError("--sweep filter.method: compare runs every method; sweep another setting")
    try:
        values = tomllib.loads(f"v = [{raw}]")["v"]
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(
            f"--sweep {key}: the values {raw!r} are not TOML values ({exc}); "
            'strings go in quotes, e.g. filter.initiation=\'"two_point","single_point"\''
        ) from exc
    if not values:
        raise ValueError(f"--sweep {key}: no values")
    for v in values:
        if isinstance(v, dict) or (
            isinstance(v, list) and any(isinstance(e, (list, dict)) for e in v)
        ):
            raise ValueError(
                f"--sweep {key}: each value must be a number, boolean, string or a list of them"
            )
    return Sweep(key, tuple(values))


def _toml_literal(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_literal(v) for v in value) + "]"
    return repr(value)


def label(value: Any) -> str:
    """How a value is shown: strings as they are, lists joined by commas."""
    if isinstance(value, list):
        return ",".join(label(v) for v in value)
    return value if isinstance(value, str) else _toml_literal(value)


def format_sweep(sweep: Sweep, comparisons: list[Comparison]) -> str:
    """The summary table of every value, a block of method lines per value."""
    first = comparisons[0]
    width = max(len("value"), *(len(label(v)) for v in sweep.values)) + 2
    lines = [
        f"=== sweep of {sweep.key} on {first.cfg.name} ({first.runs} runs, seed {first.seed})",
    ]
    for i, (value, comp) in enumerate(zip(sweep.values, comparisons, strict=True)):
        block = summary_lines(comp, prefix=f"{label(value):<{width}}")
        if i == 0:
            lines.append(f"{'value':<{width}}" + block[0][width:])
        lines += block[1:]
    return "\n".join(lines)


def sweep_json(sweep: Sweep, comparisons: list[Comparison]) -> list[dict[str, Any]]:
    """``compare --json``'s objects for every value, each with ``"sweep": {key, value}``."""
    return [
        {**report, "sweep": {"key": sweep.key, "value": value}}
        for value, comp in zip(sweep.values, comparisons, strict=True)
        for report in comparison_json(comp)
    ]
