"""The runners hand ``shared`` to every task; local worker processes get it once each, not once
per task (it holds the store's entry keys, which grow with the store)."""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from objchange.run.executors import ExecutorRunner, SerialRunner

PICKLED: list[int] = []


class Counted:
    """A shared value that counts how often it is pickled (in this process)."""

    def __init__(self, values: list[int]) -> None:
        self.values = values

    def __getstate__(self) -> dict[str, Any]:
        PICKLED.append(1)
        return {"values": self.values}


def task(shared: Counted, item: int) -> int:
    return shared.values[item] * 10


def test_worker_processes_get_the_shared_value_once_per_map() -> None:
    shared = Counted(list(range(12)))
    with ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as ex:
        runner = ExecutorRunner(ex, window=4)
        PICKLED.clear()
        done = runner.map(task, range(12), shared=shared, finish=lambda r: r, total=12,
                          label="t", progress=False)
        assert sorted(done) == [10 * k for k in range(12)]
        assert len(PICKLED) == 1  # the old runner pickled it with each of the 12 tasks
        again = runner.map(task, [3], shared=Counted([0, 0, 0, 7]), finish=lambda r: r,
                           total=1, label="t", progress=False)
        assert again == [70]  # a new map's value, not the one a worker read before
    assert SerialRunner().map(task, [1, 2], shared=shared, finish=lambda r: r, total=2,
                              label="t", progress=False) == [10, 20]
