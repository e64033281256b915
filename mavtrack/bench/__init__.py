"""``mavtrack bench``: mavtrack measured beside FilterPy, Stone Soup and bare pymavlink.

The peers come with the optional ``bench`` extra (``pip install -e '.[bench]'``) and are
imported only when a figure needs them. Every figure is a median over repeats with its ratio
to the peer measured in the same run; see :mod:`mavtrack.bench.harness`.

The names below are imported on first use (PEP 562): the bench's own server processes
(``python -m mavtrack.bench.bare``) import this package first, and must not load the harness
(numpy, the estimators, the configuration) with it, or their memory would not be theirs.
"""

import importlib
import typing

if typing.TYPE_CHECKING:
    from .harness import FIGURES, FULL, QUICK, BenchSizes, missing_peers, run_bench
    from .report import format_table

# each exported name and the module it comes from (the same as the imports above)
_FROM: dict[str, str] = {
    **dict.fromkeys(
        ["FIGURES", "FULL", "QUICK", "BenchSizes", "missing_peers", "run_bench"],
        "mavtrack.bench.harness",
    ),
    "format_table": "mavtrack.bench.report",
}

if not typing.TYPE_CHECKING:  # mypy sees the imports above: a misspelt name stays an error

    def __getattr__(name: str) -> object:
        """An exported name, imported from its module the first time it is asked for."""
        if name not in _FROM:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(_FROM[name]), name)
        globals()[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*globals(), *__all__})


__all__ = [
    "FIGURES",
    "FULL",
    "QUICK",
    "BenchSizes",
    "format_table",
    "missing_peers",
    "run_bench",
]
