"""Run a task over items serially, in local worker processes or on Dask, and hand each result to
a finishing step in this process (the one writer, :mod:`objchange.run.writer`).

A runner's :meth:`~Runner.map` calls ``fn(shared, item)`` for every item (``shared``: one value
every task gets; Dask and local worker processes get it once per worker), passes each result to
``finish`` here, in completion order, and returns what ``finish`` returned; the first failure is
raised. Only ``window`` tasks are in flight at a time, so items (e.g. a pair with its components
read from the store) are made when a task can take them and results are written as they come. A
progress bar counts finished items.

Local worker processes (:func:`local_pool`) end when their parent does, also when it is killed
with SIGKILL and cleans nothing up; the multiprocessing resource tracker then ends too (its pipe
closes).
"""

from __future__ import annotations

import ctypes
import os
import pickle
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor
from concurrent.futures import wait as wait_first
from itertools import islice
from typing import Any, Protocol, TypeVar

from objchange.io.progress import Progress

R = TypeVar("R")
Task = Callable[[Any, Any], Any]


class Runner(Protocol):
    def map(self, fn: Task, items: Iterable[Any], *, shared: Any, finish: Callable[[Any], R],
            total: int, label: str, progress: bool = True) -> list[R]: ...


def _windowed(submit: Callable[[Any], Any], wait: Callable[[set[Any]], tuple[Any, Any]],
              items: Iterable[Any], window: int, finish: Callable[[Any], R]) -> Iterator[R]:
    """``finish(result)`` of every item's future, in completion order, with at most ``window``
    futures (from ``submit(item)``) pending; ``wait`` returns (done, not done) of a set."""
    source = iter(items)
    pending = {submit(item) for item in islice(source, window)}
    while pending:
        done, rest = wait(pending)
        pending = set(rest)
        for future in done:
            result = future.result()
            pending.update(submit(item) for item in islice(source, 1))
            yield finish(result)


#: The most local worker processes: each loads its own models (hundreds of MB).
MAX_WORKERS = 256
#: prctl(2) option: the signal this process gets when its parent ends (Linux).
_PR_SET_PDEATHSIG = 1
#: Seconds between checks that the parent is still there.
_PARENT_POLL_S = 0.5


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(_PARENT_POLL_S)
    os._exit(1)


def watch_parent(parent: int) -> None:
    """Initializer of a local worker process whose parent is process ``parent``: end this
    process when the parent ends. On Linux the kernel sends SIGKILL at once
    (``prctl(PR_SET_PDEATHSIG)``: when the parent's thread that started the worker ends, so a
    pool is to be used in the thread that made it, as :func:`local_pool`'s callers do);
    everywhere a daemon thread checks the parent id twice a second."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:  # it ended before the line above
        os._exit(1)
    threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True,
                     name="objchange-watch-parent").start()


def local_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` (1 to :data:`MAX_WORKERS`) fresh ("spawn") worker processes that
    end when this process ends (:func:`watch_parent`); submit to it from the thread that made
    it (its workers are started on submission)."""
    import multiprocessing as mp

    if not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"workers: expected 1 to {MAX_WORKERS}, got {workers}")
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                               initializer=watch_parent, initargs=(os.getpid(),))


class SerialRunner:
    """One after another in this process."""

    def map(self, fn: Task, items: Iterable[Any], *, shared: Any, finish: Callable[[Any], R],
            total: int, label: str, progress: bool = True) -> list[R]:
        return [finish(fn(shared, item))
                for item in Progress(items, total=total, label=label, enabled=progress)]


#: The value a worker process last read from a shared file: (path, value).
_SHARED: list[tuple[str, Any]] = []


def _with_shared(fn: Task, path: str, item: Any) -> Any:
    """In a worker: ``fn(shared, item)`` with ``shared`` unpickled from ``path`` once per
    worker and map."""
    if not _SHARED or _SHARED[0][0] != path:
        with open(path, "rb") as f:
            _SHARED[:] = [(path, pickle.load(f))]
    return fn(_SHARED[0][1], item)


class ExecutorRunner:
    """On a concurrent.futures executor of local worker processes, ``window`` tasks in flight.
    ``shared`` is pickled once into a private temporary file that each worker reads once (sent
    with every task it was: the store's entry keys, for instance, grow with the store)."""

    def __init__(self, executor: Executor, *, window: int) -> None:
        self.executor, self.window = executor, max(1, window)

    def map(self, fn: Task, items: Iterable[Any], *, shared: Any, finish: Callable[[Any], R],
            total: int, label: str, progress: bool = True) -> list[R]:
        with tempfile.TemporaryDirectory(prefix="objchange-shared-") as folder:
            path = os.path.join(folder, "shared.pickle")
            with open(path, "wb") as f:
                pickle.dump(shared, f, protocol=pickle.HIGHEST_PROTOCOL)
            results = _windowed(lambda item: self.executor.submit(_with_shared, fn, path, item),
                                lambda futures: wait_first(futures, return_when=FIRST_COMPLETED),
                                items, self.window, finish)
            return list(Progress(results, total=total, label=label, enabled=progress))


class DaskRunner:
    """On a Dask distributed client: ``shared`` is scattered to every worker once; twice as many
    tasks as the cluster has threads are in flight."""

    def __init__(self, client: Any) -> None:
        self.client = client

    def map(self, fn: Task, items: Iterable[Any], *, shared: Any, finish: Callable[[Any], R],
            total: int, label: str, progress: bool = True) -> list[R]:
        from distributed import wait

        handle = self.client.scatter(shared, broadcast=True)
        window = 2 * max(1, sum(self.client.nthreads().values()))
        results = _windowed(lambda item: self.client.submit(fn, handle, item, pure=False),
                            lambda futures: wait(futures, return_when="FIRST_COMPLETED"),
                            items, window, finish)
        return list(Progress(results, total=total, label=label, enabled=progress))
