"""Local worker processes end when their parent dies (issue 19, H4): a parent killed with SIGKILL
(no clean-up of its own) leaves no worker nor resource tracker behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PARENT = """
import json, os, sys, time
from multiprocessing import resource_tracker
from objchange.run.experiment import runner
with runner(workers=2) as run:
    futures = [run.executor.submit(time.sleep, 0.2) for _ in range(2)]
    [f.result() for f in futures]
    print(json.dumps({"workers": sorted(run.executor._processes),
                      "tracker": resource_tracker._resource_tracker._pid}), flush=True)
    time.sleep(600)
"""


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (an ended process not yet reaped)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_and_resource_tracker_end_when_the_parent_is_killed() -> None:
    import objchange

    env = {**os.environ, "PYTHONPATH": str(Path(objchange.__file__).resolve().parents[1])}
    # stderr: the tracker of the killed parent warns of the semaphores it then cleans up.
    with subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, text=True, env=env) as parent:
        assert parent.stdout is not None
        pids = json.loads(parent.stdout.readline())
        children = [*pids["workers"], pids["tracker"]]
        assert len(pids["workers"]) == 2 and all(alive(p) for p in children), pids
        parent.send_signal(signal.SIGKILL)
    deadline = time.monotonic() + 60  # a bound on the wait, not a measurement
    while any(alive(p) for p in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [p for p in children if alive(p)]
    for pid in left:  # leave nothing behind when the test fails
        os.kill(pid, signal.SIGKILL)
    assert left == [], f"still running after their parent was killed: {left} of {pids}"
