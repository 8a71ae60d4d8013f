"""Run plain callables over items serially, on a concurrent.futures executor or on Dask.

Each runner calls ``fn(item)`` for every item, raises the first failure and returns the results
(in completion order); a progress bar counts finished items. Tasks are plain callables (e.g.
``functools.partial(image_task, spec)``), so the three give the same results.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor, as_completed
from typing import Any

from objchange.run.progress import Progress

Task = Callable[[Any], object]


def run_serial(fn: Task, items: Sequence[Any], *, label: str,
               progress: bool = True) -> list[object]:
    """One after another in this process."""
    return [fn(item) for item in Progress(items, total=len(items), label=label,
                                          enabled=progress)]


def run_executor(executor: Executor, fn: Task, items: Sequence[Any], *, label: str,
                 progress: bool = True) -> list[object]:
    """On a concurrent.futures executor (e.g. local worker processes)."""
    futures = [executor.submit(fn, item) for item in items]
    return [future.result() for future in Progress(as_completed(futures), total=len(futures),
                                                   label=label, enabled=progress)]


def run_dask(client: Any, fn: Task, items: Sequence[Any], *, label: str,
             progress: bool = True) -> list[object]:
    """On a Dask distributed client."""
    from distributed import as_completed as dask_completed

    futures = client.map(fn, list(items), pure=False)
    return [future.result() for future in Progress(dask_completed(futures),
                                                   total=len(futures), label=label,
                                                   enabled=progress)]
