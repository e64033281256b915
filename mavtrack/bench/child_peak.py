"""``python -m mavtrack.bench.child_peak OUT ARGS...``: run ``mavtrack ARGS...`` and write this
process's own peak RSS (``VmHWM`` of /proc/self/status, in kB) to OUT when it is done.

Why not ``wait4``'s ``ru_maxrss``: Linux carries a process's high-water mark across
``exec``, so a child forked from a large parent (the bench, after its in-process Monte Carlo:
700 MB) reports the parent's size. ``VmHWM`` is the high-water mark of the memory the child
itself mapped after ``exec``.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path


def peak_kb() -> int:
    """This process's VmHWM in kB (0 where /proc is not there)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print("usage: python -m mavtrack.bench.child_peak OUT [mavtrack ARGS...]", file=sys.stderr)
        return 2
    from mavtrack.cli import main as mavtrack_main

    try:
        return mavtrack_main(args[1:])
    finally:  # also when the command exits through SystemExit (argparse's --help, errors)
        Path(args[0]).write_text(f"{peak_kb()}\n", encoding="ascii")


if __name__ == "__main__":
    raise SystemExit(main())
