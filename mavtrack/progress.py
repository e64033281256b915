"""A progress line for long runs: one line on a terminal's stderr, rewritten in place.

:class:`ProgressLine` writes ``\\r`` + the text (padded over the line before it) at most once
per ``interval_s``, and nothing before ``delay_s`` have passed since ``start_s``: a run that ends
sooner shows no line at all. It writes only when its stream is a terminal (``isatty()``), so a
log file, a pipe or a test's captured output never gets one; ``MAVTRACK_PROGRESS=1`` forces it
on (``0`` off). :meth:`ProgressLine.clear` blanks the line before other output goes to the same
terminal (a table on stdout), :meth:`ProgressLine.close` at the end.

Time is an argument: every call takes ``now_s`` (the caller's monotonic clock), so the line's
schedule is tested with plain numbers, and the text may be a function called only when a line
is due (a command may report every record of a replay at no cost).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from types import TracebackType
from typing import Final, TextIO

__all__ = ["FORCE_ENV", "ProgressLine", "wanted"]

FORCE_ENV: Final = "MAVTRACK_PROGRESS"  # "1": always a progress line, "0": never
DEFAULT_WIDTH: Final = 80  # a terminal whose width cannot be read


def wanted(stream: TextIO, environ: Mapping[str, str] | None = None) -> bool:
    """Whether a progress line goes to ``stream``: ``MAVTRACK_PROGRESS`` if it is 1 or 0, else
    whether ``stream`` is a terminal."""
    forced = (os.environ if environ is None else environ).get(FORCE_ENV, "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    try:
        return bool(stream.isatty())
    except (AttributeError, OSError, ValueError):  # no isatty, or a closed stream
        return False


def _width(stream: TextIO) -> int:
    try:
        return os.get_terminal_size(stream.fileno()).columns or DEFAULT_WIDTH
    except (AttributeError, OSError, ValueError):  # not a terminal (forced), a StringIO
        return DEFAULT_WIDTH


class ProgressLine:
    """One status line on ``stream``, updated in place (see the module docstring).

    ``enabled`` None: :func:`wanted` decides. ``width``: the terminal's columns (read from the
    stream by default); a longer text is cut to ``width - 1`` so that it never wraps (a
    wrapped line cannot be rewritten with ``\\r``). ``elapsed``: each line ends with the
    seconds since ``start_s``, ``[12 s]``.
    """

    def __init__(
        self,
        stream: TextIO,
        start_s: float,
        *,
        delay_s: float = 1.0,
        interval_s: float = 1.0,
        enabled: bool | None = None,
        width: int | None = None,
        elapsed: bool = False,
    ) -> None:
        if not delay_s >= 0.0 or not interval_s > 0.0:
            raise ValueError(f"need delay_s >= 0 and interval_s > 0, got {delay_s}, {interval_s}")
        self.stream = stream
        self.start_s = start_s
        self.elapsed = elapsed
        self.enabled = wanted(stream) if enabled is None else enabled
        self.interval_s = interval_s
        if width is None:
            width = _width(stream) if self.enabled else DEFAULT_WIDTH
        self.width = max(2, width)
        self._due_s = start_s + delay_s
        self._shown = 0  # characters of the line on screen now; 0: none
        self.lines_written = 0

    def update(self, now_s: float, text: str | Callable[[], str]) -> bool:
        """Show ``text`` (or what it returns) if a line is due at ``now_s``; True if shown."""
        if not self.enabled or now_s < self._due_s:
            return False
        line = (text() if callable(text) else text).replace("\n", " ")
        if self.elapsed:
            line += f" [{now_s - self.start_s:.0f} s]"
        line = line[: self.width - 1]
        self.stream.write("\r" + line + " " * max(0, self._shown - len(line)))
        self.stream.flush()
        self._shown = len(line)
        self._due_s = now_s + self.interval_s
        self.lines_written += 1
        return True

    def clear(self) -> None:
        """Blank the line (the cursor back at its start), if one is shown; the schedule goes on."""
        if self._shown:
            self.stream.write("\r" + " " * self._shown + "\r")
            self.stream.flush()
            self._shown = 0

    def close(self) -> None:
        """The end of the run: the line is cleared (what follows is the command's own output)."""
        self.clear()

    def __enter__(self) -> ProgressLine:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
