"""The errors a command reports as one line and exit 2: found at start, not after the run.

:class:`OptionError` names the option as the command line spells it (``--in``, ``--out``,
``--truth``) and the value given, then says what is wrong; ``mavtrack.cli`` prints it as one
line, ``mavtrack COMMAND: --option VALUE: what is wrong``, and exits 2, as for a bad argument.
:class:`ConfigError` is a configuration file's (raised by :mod:`mavtrack.config`, which exports
it); it is defined here, beside the other, so that ``mavtrack.cli`` can catch it without
importing pydantic and the estimators (``mavtrack --help`` imports neither).
"""

from __future__ import annotations

__all__ = ["ConfigError", "OptionError"]


class ConfigError(ValueError):
    """A configuration file that cannot be used, with the file, field and reason."""


class OptionError(ValueError):
    """``--option VALUE: problem`` (a ValueError: every caller that reports those reports it)."""

    def __init__(self, option: str, value: object, problem: str) -> None:
        super().__init__(f"{option} {value}: {problem}")
        self.option = option
        self.value = str(value)
        self.problem = problem
