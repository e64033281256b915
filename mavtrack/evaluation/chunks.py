"""How a Monte Carlo study is cut into chunks of runs, and where the chunks are run.

**Seeds.** Run i draws from the i-th child of ``SeedSequence(seed)`` (``spawn_key=(i,)``,
``sim.scenario.run_rngs``) and from nothing else, so a chunk of runs a..b draws exactly what
the whole study draws for them: no chunk boundary changes a run's random numbers.

**Chunk size**, on one principle: the arrays a chunk's runs hold at once take at most
:data:`CHUNK_BYTES` (64 MiB). Per run and step that is about :data:`FLOATS_PER_RUN_STEP`
float64 (truth 9, measurements 3, the estimator's states and statistics time-major and
run-major, 2 per mode probability, errors and their temporaries), plus
:data:`COVARIANCE_FLOATS` when the covariances are kept for NEES (6x6, twice). A chunk holds
whole blocks of :data:`~.tally.BLOCK_RUNS` runs (what the sums are defined by) and at least
one, whatever the budget. Scenario 2 (601 steps): 200 runs a chunk for ``mavtrack scenario``,
100 for ``compare``. Nothing here depends on the machine, so the chunks, and the numbers, are
the same wherever they run.

**Where**: in this process one after the other, or on a Dask cluster (:mod:`.dask_runs`);
either way the chunks' tallies come back in run order and are merged in it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from .tally import BLOCK_RUNS

CHUNK_BYTES = 64 * 2**20
FLOATS_PER_RUN_STEP = 52
COVARIANCE_FLOATS = 72

R = TypeVar("R")


def chunk_runs(steps: int, modes: int = 0, covariance: bool = False) -> int:
    """Runs per chunk for runs of ``steps`` steps (see the module's docstring)."""
    floats = FLOATS_PER_RUN_STEP + 2 * modes + (COVARIANCE_FLOATS if covariance else 0)
    per_run_bytes = 8 * floats * max(steps, 1)
    blocks = CHUNK_BYTES // (per_run_bytes * BLOCK_RUNS)
    return BLOCK_RUNS * max(1, blocks)


def chunk_bounds(runs: int, size: int) -> Iterator[tuple[int, int]]:
    """(first run, runs) of each chunk of ``size`` runs (a whole number of blocks), made as
    they are taken: a careless ``--runs 10**12`` costs no list of 5 * 10**9 bounds up front."""
    if size < 1 or size % BLOCK_RUNS:
        raise ValueError(f"a chunk holds whole blocks of {BLOCK_RUNS} runs, not {size}")
    return ((first, min(size, runs - first)) for first in range(0, runs, size))


def run_in_order(
    task: Callable[..., R], arguments: Iterable[tuple[Any, ...]], scheduler: str | None = None
) -> Iterator[R]:
    """``task(*a)`` for each ``a``, yielded in order: here, or on the Dask scheduler at
    ``scheduler`` (an address such as ``tcp://10.0.0.5:8786``)."""
    if scheduler is None:
        return (task(*a) for a in arguments)
    from .dask_runs import on_cluster

    return on_cluster(task, arguments, scheduler)
