"""When a checkpoint is taken, and what goes into it.

After every tick the :class:`Checkpointer` looks at the mission log: once a dig cycle,
an inspection or a base move has finished since the last checkpoint, it waits for the
first *quiet* tick (no task leaf running, :func:`.tree_state.busy_leaves`) and saves the
run there — so a resume starts the next cycle from its beginning, and none that finished
is done again. What is saved: the loop's counts, every node's state, the blackboard, the
tree context's log and localisation, each plugin's learnt state, the backend's snapshot
and the executive's recorders of the truth (:class:`.store.Checkpoint`).
"""

from __future__ import annotations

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


class Checkpointer:
    """Called by the runner after each tick (``checkpoint=``); writes ``checkpoint.pkl`` when one is due."""

    def __init__(self, folder: Path, root: Behaviour, backend: Backend, context: MissionContext,
                 plugins: dict[str, Any], recorders: dict[str, Any], identity: RunIdentity,
                 wall_clock: Callable[[], float] = time.perf_counter):
        self.folder = folder
        self.root = root
        self.paths = node_paths(root)
        self.backend = backend
        self.context = context
        self.plugins = plugins
        self.recorders = recorders
        self.identity = identity
        self.wall_clock = wall_clock
        self._saved = progress_mark(context.log)  # a resumed run's progress is in its checkpoint already
        self.written = 0
        self.last: dict[str, Any] | None = None  # the last checkpoint: for the report
        self.failed: str | None = None

    def __call__(self, runner_state: Callable[[], RunnerState]) -> None:
        mark = progress_mark(self.context.log)
        if mark == self._saved or busy_leaves(self.root):
            return
        self.write(runner_state(), mark)

    def write(self, runner: RunnerState, mark: tuple[int, int, int]) -> None:
        """Save the run now; a failure to write is reported and the run goes on (it loses only resumability)."""
        start = self.wall_clock()
        marks = {"capture": start}
        checkpoint = store.Checkpoint(
            mission_file=self.identity.mission_file, mission_digest=self.identity.mission_digest,
            options=self.identity.options, resumed=self.identity.resumed, started_at=self.identity.started_at,
            machine_time=self.backend.now(), cycles_done=mark[0], runner=runner,
            tree=capture(self.root, self.paths),
            blackboard=dict(py_trees.blackboard.Blackboard.storage),
            context={name: getattr(self.context, name) for name in CONTEXT_FIELDS},
            plugins={family: plugin.state_dict() for family, plugin in self.plugins.items()},
            backend_state=self.backend.snapshot(), recorders=self.recorders)
        marks["write"] = self.wall_clock()
        try:
            size = store.write(self.folder, checkpoint, shared_objects(self.backend, self.context, self.plugins))
        except Exception as exc:  # noqa: BLE001 - a full disk or an unpicklable value must not end the mission
            if self.failed is None:
                print(f"warning: no checkpoint written ({type(exc).__name__}: {exc}); the run goes on, but "
                      f"cannot be resumed from here", file=sys.stderr)
            self.failed = f"{type(exc).__name__}: {exc}"
            self._saved = mark  # tried for this progress; the next progress tries again
            return
        self._saved = mark
        self.written += 1
        end = self.wall_clock()
        self.last = {"machine_time_s": checkpoint.machine_time, "cycles_done": mark[0], "bytes": size,
                     "write_ms": (end - start) * 1e3, "capture_ms": (marks["write"] - start) * 1e3,
                     "written": self.written}

    def report(self) -> dict[str, Any] | None:
        if self.last is None and self.failed is None:
            return None
        return {**(self.last or {}), "failed": self.failed}
