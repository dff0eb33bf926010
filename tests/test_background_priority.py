"""A background job (a cycle's planning, an inspection's reconstruction) runs below the tree's scheduling priority,
so on a real machine it cannot take the CPU from the control loop and the CAN I/O thread."""

from __future__ import annotations

import os
import sys
import threading

import pytest

from earthcut.behaviours.background import WORKER_NICENESS, BackgroundJob


def own_niceness() -> int:
    return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a thread has its own nice value on Linux only")
def test_a_worker_thread_runs_niced_below_the_tree():
    tree = own_niceness()
    job = BackgroundJob("priority-test", own_niceness, 0.0)
    worker = job.result()
    assert worker == min(tree + WORKER_NICENESS, 19)
    assert own_niceness() == tree  # the tree's own thread is left as it was
