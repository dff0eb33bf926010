"""Work that takes longer than a tick — planning a cycle, reconstructing an inspection — in a worker thread.

The tree keeps ticking (the arm holds, the map keeps updating) while the worker runs.
When its answer is *taken up* depends on the backend:

* on a real machine (``backend.realtime``) as soon as the worker is done, giving up
  after ``max_time`` seconds;
* in simulation at exactly ``machine_time`` seconds of machine time after the start,
  waiting for the worker if it is slower — so the same mission and seed give the same
  run on any CPU.

One single-thread executor per worker name: a new job for a worker waits for its last. A worker thread
runs at a lower scheduling priority than the tree (:data:`WORKER_NICENESS`): planning must not take the CPU
from the control loop, the CAN I/O thread or, on one host, the machine's emulator.
"""

from __future__ import annotations

import enum
import os
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Generic, TypeVar

from earthcut.backends.base import Backend

T = TypeVar("T")

#: how much lower a worker thread's scheduling priority is than the process's (Linux nice steps; a thread's
#: own nice value, set through setpriority(2) on its thread id; elsewhere nothing is changed)
WORKER_NICENESS = 10


def _lower_priority() -> None:
    """Lower the calling thread's scheduling priority by :data:`WORKER_NICENESS` where the OS lets a thread have
    its own (Linux); raising niceness needs no privilege. Where it cannot, the worker runs as before."""
    if not sys.platform.startswith("linux"):
        return
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(os.getpriority(os.PRIO_PROCESS, tid) + WORKER_NICENESS, 19))
    except OSError:
        pass

_EXECUTORS: dict[str, ThreadPoolExecutor] = {}


class JobState(enum.Enum):
    WAITING = "waiting"  #: not yet due or not yet done
    READY = "ready"  #: the answer may be taken up now
    TIMED_OUT = "timed_out"  #: a real machine waited longer than ``max_time``


class BackgroundJob(Generic[T]):
    """``fn(**kwargs)`` running in the ``worker`` thread, started at machine time ``start``."""

    def __init__(self, worker: str, fn: Callable[..., T], start: float, /, **kwargs: Any) -> None:
        executor = _EXECUTORS.get(worker)
        if executor is None:
            executor = _EXECUTORS[worker] = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"earthcut-{worker}",
                                                               initializer=_lower_priority)
        self.start = start
        self._future: Future[T] | None = executor.submit(fn, **kwargs)

    def state(self, backend: Backend, machine_time: float, max_time: float) -> JobState:
        """Whether the answer may be taken up now (see the module docstring)."""
        waited = backend.now() - self.start
        if backend.realtime:
            if self._future is not None and self._future.done():
                return JobState.READY
            return JobState.TIMED_OUT if waited > max_time else JobState.WAITING
        return JobState.READY if waited + 1e-9 >= machine_time else JobState.WAITING

    def result(self) -> T:
        """The worker's answer (blocks until it is there; re-raises the worker's exception)."""
        assert self._future is not None, "the job was cancelled"
        future, self._future = self._future, None
        return future.result()

    def cancel(self) -> None:
        """Abandon the job: its answer, when it comes, is dropped."""
        if self._future is not None:
            self._future.cancel()
            self._future = None
