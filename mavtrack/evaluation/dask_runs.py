"""Chunks of a study on a Dask cluster (the optional extra ``mavtrack[dask]``).

Each chunk is one task (``task(*arguments)``, a function importable on the workers: mavtrack
must be installed there, the same version); at most two tasks per worker thread are out at
once, so neither the workers nor this process hold more than a few chunks' results, and the
results are yielded in the order given, each as soon as it and those before it are done.
A chunk's numbers depend only on its runs (:mod:`.chunks`), so the cluster gives the bits a
single process gives, on workers with the same numpy on the same kind of CPU (a different
numpy or instruction set may round a transcendental function differently).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

R = TypeVar("R")

TASKS_PER_THREAD = 2


def missing_distributed() -> str | None:
    """Why a cluster cannot be used here, or None."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return (
            "--scheduler needs Dask's distributed, which is not installed "
            "(pip install 'mavtrack[dask]')"
        )
    return None


def on_cluster(
    task: Callable[..., R], arguments: Iterable[tuple[Any, ...]], scheduler: str
) -> Iterator[R]:
    """``task(*a)`` for each ``a`` on the cluster whose scheduler is at ``scheduler``, the
    results in order."""
    why = missing_distributed()
    if why is not None:
        raise ValueError(why)
    from distributed import Client

    try:
        client = Client(scheduler, timeout="10s")  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError) as exc:
        raise ValueError(
            f"--scheduler {scheduler}: no Dask scheduler answers there ({exc})"
        ) from exc
    return _ordered(client, task, arguments)


def _ordered(
    client: Any, task: Callable[..., R], arguments: Iterable[tuple[Any, ...]]
) -> Iterator[R]:
    with client:
        threads = sum(client.nthreads().values()) or 1
        todo = iter(arguments)
        out: deque[Any] = deque()

        def submit() -> None:
            a = next(todo, None)
            if a is not None:
                out.append(client.submit(task, *a, pure=False))

        for _ in range(TASKS_PER_THREAD * threads):
            submit()
        while out:
            future = out.popleft()
            result: R = future.result()
            future.release()
            submit()
            yield result
