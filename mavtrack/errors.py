"""The error a command's option gets when its value cannot work: found at start, not after the run.

:class:`OptionError` names the option as the command line spells it (``--in``, ``--out``,
``--truth``) and the value given, then says what is wrong; ``mavtrack.cli`` prints it as one
line, ``mavtrack COMMAND: --option VALUE: what is wrong``, and exits 2, as for a bad argument.
"""

from __future__ import annotations

__all__ = ["OptionError"]


class OptionError(ValueError):
    """``--option VALUE: problem`` (a ValueError: every caller that reports those reports it)."""

    def __init__(self, option: str, value: object, problem: str) -> None:
        super().__init__(f"{option} {value}: {problem}")
        self.option = option
        self.value = str(value)
        self.problem = problem
