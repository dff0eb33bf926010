"""When a checkpoint is taken, and what goes into it.

After every tick the :class:`Checkpointer` looks at the mission log: once a dig cycle,
an inspection or a base move has finished since the last checkpoint, it waits for the
first *quiet* tick (no task leaf running, :func:`.tree_state.busy_leaves`) and saves the
run there — so a resume starts the next cycle from its beginning, and none that finished
is done again. What is saved: the loop's counts, every node's state, the blackboard, the
tree context's log and localisation, each plugin's learnt state, the backend's snapshot
and the executive's recorders of the truth (:class:`.store.Checkpoint`). On a real-time backend a forked
child pickles and writes it (:class:`Checkpointer`'s ``background``), so the run's process does not stall.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from earthcut.backends.base import Backend
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.telemetry import MissionLog

from ..runner import RunnerState, node_paths
from . import store
from .tree_state import busy_leaves, capture

#: the MissionContext fields a running tree changes (the rest come from the mission)
CONTEXT_FIELDS = ("log", "base_correction", "localised", "previous_kinds")


def progress_mark(log: MissionLog) -> tuple[int, int, int]:
    """Finished cycles, finished inspections and arrivals: a checkpoint is due when this changes."""
    return (sum(c.status != "running" for c in log.cycles), sum(r.status != "running" for r in log.inspections),
            len(log.arrivals))


def shared_objects(backend: Backend, context: MissionContext, plugins: dict[str, Any]) -> dict[str, Any]:
    """The run's objects that a checkpoint refers to by name (rebuilt from the mission on resume)."""
    machine = backend.machine
    shared: dict[str, Any] = {"backend": backend, "machine": machine, "kinematics": machine.kinematics,
                              "context": context}
    shared.update({f"plugin:{family}": plugin for family, plugin in plugins.items()})
    return shared


@dataclass
class RunIdentity:
    """What a checkpoint says of the run it belongs to."""

    mission_file: str
    mission_digest: str
    options: dict[str, Any]
    resumed: int
    started_at: str


@dataclass
class _Writer:
    """A checkpoint being written by a child process (a real-time backend's)."""

    pid: int
    mark: tuple[int, int, int]
    machine_time: float
    started: float  # wall clock when the checkpoint was taken
    blocked_ms: float  # what the tick spent on it: the capture and the fork


class Checkpointer:
    """Called by the runner after each tick (``checkpoint=``); writes ``checkpoint.pkl`` when one is due.

    ``background`` (a real-time backend): the checkpoint is pickled and written by a forked child, a copy of the
    process as it was at the quiet tick, while the tree goes on. Pickling a run's state holds the interpreter for
    50-140 ms, which in the process itself stalled the CAN I/O thread past the valve controller's 100 ms deadline
    (docs/can-protocol.md); the child holds only its own. One child at a time: a checkpoint that falls due while
    one is writing waits for the next quiet tick after it. :meth:`report` waits for the last.
    """

    def __init__(self, folder: Path, root: Behaviour, backend: Backend, context: MissionContext,
                 plugins: dict[str, Any], recorders: dict[str, Any], identity: RunIdentity,
                 wall_clock: Callable[[], float] = time.perf_counter, background: bool = False):
        self.folder = folder
        self.root = root
        self.paths = node_paths(root)
        self.backend = backend
        self.context = context
        self.plugins = plugins
        self.recorders = recorders
        self.identity = identity
        self.wall_clock = wall_clock
        self.background = background and hasattr(os, "fork")
        self._saved = progress_mark(context.log)  # a resumed run's progress is in its checkpoint already
        self._writer: _Writer | None = None
        self.written = 0
        self.last: dict[str, Any] | None = None  # the last checkpoint: for the report
        self.failed: str | None = None

    def __call__(self, runner_state: Callable[[], RunnerState]) -> None:
        self._reap(wait=False)
        mark = progress_mark(self.context.log)
        if mark == self._saved or self._writer is not None or busy_leaves(self.root):
            return
        self.write(runner_state(), mark)

    def write(self, runner: RunnerState, mark: tuple[int, int, int]) -> None:
        """Save the run now; a failure to write is reported and the run goes on (it loses only resumability)."""
        start = self.wall_clock()
        checkpoint = store.Checkpoint(
            mission_file=self.identity.mission_file, mission_digest=self.identity.mission_digest,
            options=self.identity.options, resumed=self.identity.resumed, started_at=self.identity.started_at,
            machine_time=self.backend.now(), cycles_done=mark[0], runner=runner,
            tree=capture(self.root, self.paths),
            blackboard=dict(py_trees.blackboard.Blackboard.storage),
            context={name: getattr(self.context, name) for name in CONTEXT_FIELDS},
            plugins={family: plugin.state_dict() for family, plugin in self.plugins.items()},
            backend_state=self.backend.snapshot(), recorders=self.recorders)
        shared = shared_objects(self.backend, self.context, self.plugins)
        if self.background:
            self._fork(checkpoint, shared, mark, start)
        else:
            self._write_here(checkpoint, shared, mark, start)

    # ------------------------------------------------------------------ the background writer

    def _fork(self, checkpoint: store.Checkpoint, shared: dict[str, Any], mark: tuple[int, int, int],
              start: float) -> None:
        try:
            pid = os.fork()
        except OSError as exc:  # no memory for a copy: write in the process, as a simulator does
            self.background = False
            print(f"warning: cannot fork a checkpoint writer ({exc}); checkpoints are written in the run's process "
                  f"from now on", file=sys.stderr)
            self._write_here(checkpoint, shared, mark, start)
            return
        if pid == 0:  # the child: the run as it was at this tick; it writes the file and ends, touching nothing else
            code = 1
            try:
                store.write(self.folder, checkpoint, shared)
                code = 0
            except BaseException as exc:  # noqa: BLE001 - reported by the exit code
                print(f"checkpoint writer: {type(exc).__name__}: {exc}", file=sys.stderr)
            finally:
                os._exit(code)
        self._writer = _Writer(pid, mark, checkpoint.machine_time, start, (self.wall_clock() - start) * 1e3)
        self._saved = mark  # being written: not due again until the next progress

    def _write_here(self, checkpoint: store.Checkpoint, shared: dict[str, Any], mark: tuple[int, int, int],
                    start: float) -> None:
        """Pickle and write in this process (a simulator's run: the tick waits for it)."""
        try:
            size = store.write(self.folder, checkpoint, shared)
        except Exception as exc:  # noqa: BLE001 - a full disk or an unpicklable value must not end the mission
            self._failure(f"{type(exc).__name__}: {exc}", mark)
            return
        elapsed = (self.wall_clock() - start) * 1e3
        self._success(mark, checkpoint.machine_time, size, elapsed, elapsed)

    def _reap(self, wait: bool) -> None:
        """Take up the background writer's result once it has ended (``wait``: wait for it)."""
        writer = self._writer
        if writer is None:
            return
        pid, status = os.waitpid(writer.pid, 0 if wait else os.WNOHANG)
        if pid == 0:
            return
        self._writer = None
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            self._failure(f"the checkpoint writer process ended with code {code}", writer.mark)
            return
        size = (self.folder / store.FILE_NAME).stat().st_size
        self._success(writer.mark, writer.machine_time, size, (self.wall_clock() - writer.started) * 1e3,
                      writer.blocked_ms)

    def _success(self, mark: tuple[int, int, int], machine_time: float, size: int, write_ms: float,
                 blocked_ms: float) -> None:
        self._saved = mark
        self.written += 1
        self.last = {"machine_time_s": machine_time, "cycles_done": mark[0], "bytes": size,
                     "write_ms": write_ms, "blocked_ms": blocked_ms, "background": self.background,
                     "written": self.written}

    def _failure(self, reason: str, mark: tuple[int, int, int]) -> None:
        if self.failed is None:
            print(f"warning: no checkpoint written ({reason}); the run goes on, but cannot be resumed from here",
                  file=sys.stderr)
        self.failed = reason
        self._saved = mark  # tried for this progress; the next progress tries again

    def report(self) -> dict[str, Any] | None:
        """What was written (``write_ms``: until the file was complete; ``blocked_ms``: what the tick spent on it),
        after waiting for a background writer still at work."""
        self._reap(wait=True)
        if self.last is None and self.failed is None:
            return None
        return {**(self.last or {}), "failed": self.failed}
