"""The scenarios shipped with mavtrack, found by name wherever mavtrack is installed.

They are the package's ``scenarios/`` folder (the tree's ``config/``, through the link
``mavtrack/scenarios``), read through :mod:`importlib.resources`, so ``scenario2`` names the
same file in the source tree, in an editable install and in an installed wheel, from any
working directory. A command that takes a scenario takes a shipped NAME (the file's name
without ``.toml``: ``scenario2``) or a path to a scenario TOML; an existing path wins over a
name, and anything else is a :class:`ScenarioNotFound` that lists the shipped names.
"""

from __future__ import annotations

import atexit
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

DEFAULT_SCENARIO: Final = "scenario2"  # what every command runs when given none
# the tracker's own configuration ships beside the scenarios, but it is not one
_NOT_SCENARIOS: Final = frozenset({"tracker"})
_SUFFIX: Final = ".toml"

# a resource that is not a file on disk (a zipped install) is copied out once, kept until exit
_extracted = ExitStack()
atexit.register(_extracted.close)


class ScenarioNotFound(ValueError):
    """Neither an existing file nor a shipped scenario's name; the message lists the names."""


def _folder() -> Traversable:
    from importlib.resources import files  # here: ``mavtrack --help`` does not need it

    return files("mavtrack") / "scenarios"


def scenario_names() -> list[str]:
    """The shipped scenarios' names, sorted: ``scenario1``, ``scenario2``, ..."""
    return sorted(
        entry.name.removesuffix(_SUFFIX)
        for entry in _folder().iterdir()
        if entry.name.endswith(_SUFFIX) and entry.name.removesuffix(_SUFFIX) not in _NOT_SCENARIOS
    )


def shipped_scenario(name: str) -> Path:
    """The file of the shipped scenario ``name`` (ScenarioNotFound for any other name)."""
    if name not in scenario_names():
        raise ScenarioNotFound(f"{name}: not a shipped scenario ({_listing()})")
    resource = _folder() / f"{name}{_SUFFIX}"
    if isinstance(resource, Path):
        return resource
    from importlib.resources import as_file

    return _extracted.enter_context(as_file(resource))


def resolve_scenario(name_or_path: str | Path) -> Path:
    """The scenario file that ``name_or_path`` means: an existing path as it is, else the
    shipped scenario of that name; ScenarioNotFound (a ValueError) naming the shipped ones."""
    path = Path(name_or_path)
    if path.exists():
        return path
    if str(name_or_path) in scenario_names():
        return shipped_scenario(str(name_or_path))
    raise ScenarioNotFound(
        f"{name_or_path}: no such file, and not the name of a shipped scenario ({_listing()})"
    )


def _listing() -> str:
    return "shipped: " + ", ".join(scenario_names())


__all__ = [
    "DEFAULT_SCENARIO",
    "ScenarioNotFound",
    "resolve_scenario",
    "scenario_names",
    "shipped_scenario",
]
