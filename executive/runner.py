"""The tick loop: a built tree against a backend, at a fixed rate of machine time.

Each tick advances the backend by ``1 / tick_rate_hz`` (a simulator steps, a real
machine waits), checks for stopping faults, then ticks the tree. The run ends when the
tree succeeds or fails, when ``max_duration_s`` of machine time has passed, when a
stopping fault is raised, when the supervisor (the operator station) asks for a stop, or
on SIGINT/SIGTERM. However it ends, the tree is stopped
(every running leaf's ``terminate()`` runs) and then the backend (valves neutral).

Signals only set a flag (nothing else is safe in a handler); the loop checks it once
per tick. The wall clock is injectable for tests.
"""

from __future__ import annotations

import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from earthcut.backends.base import Backend
from earthcut.model.messages import ActuatorCommand, Fault, FaultSeverity

from .report import BehaviourStats, Transition
from .tree.nodes import node_type_of
from .tree.stop import stop_tree

#: status changes kept in the history; a longer run keeps the first ones and says so
MAX_HISTORY = 50_000


@dataclass(frozen=True)
class RunSettings:
    tick_rate_hz: float
    max_duration_s: float


#: wall seconds between looks at the supervisor while holding a simulator (whose clock waits)
HOLD_POLL_S = 0.02


class Supervisor(Protocol):
    """A stop and a hold from outside the process (:class:`~earthcut.executive.operator_station.OperatorStation`).

    ``check(machine_now)``: a stopping fault to act on now, once (the loop e-stops the backend and ends the run
    with it), or None. ``hold(machine_now)``: whether the loop holds this tick — the tree is not ticked; a real
    machine's backend still advances (its time passes and its faults are watched), a simulator's does not (its
    world waits, with its clock) and ``idle(seconds)`` waits a little wall time instead.
    """

    def check(self, machine_now: float) -> Fault | None: ...

    def hold(self, machine_now: float) -> bool: ...

    def idle(self, seconds: float) -> None: ...


@dataclass
class StopRequest:
    """Set from a signal handler, read by the loop."""

    signum: int | None = None

    def __call__(self, signum: int, frame: object) -> None:
        self.signum = signum


@contextmanager
def stop_on_signals(request: StopRequest) -> Iterator[StopRequest]:
    """SIGINT and SIGTERM set ``request`` for the duration (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    previous = {s: signal.signal(s, request) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield request
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@dataclass
class RunnerState:
    """What the loop itself has counted so far: saved in a checkpoint, given back to resume the run."""

    ticks: int
    machine_start: float
    wall_s: float  # wall time of the run so far (all its parts, when it was resumed before)
    stats: dict[str, BehaviourStats]  # by node path
    last: dict[str, str]  # each node's status after the last tick, by path
    history: list[Transition]
    history_truncated: bool
    tick_wall_ms: list[float]


@dataclass
class RunOutcome:
    status: str  # success | failure | stopped | error
    reason: str
    ticks: int
    machine_s: float
    wall_s: float
    signum: int | None = None
    behaviours: list[BehaviourStats] = field(default_factory=list)
    history: list[Transition] = field(default_factory=list)
    history_truncated: bool = False
    faults: list[Fault] = field(default_factory=list)
    stopped_running: list[str] = field(default_factory=list)
    stopped_at: dict[str, str] | None = None
    error: str | None = None
    tick_wall_ms: list[float] = field(default_factory=list)  # the executive's own work per tick (tree only)


class _Recorder:
    """Per-node statistics and the history of status changes."""

    def __init__(self, root: Behaviour, wall_clock: Callable[[], float]):
        self.root = root
        self.wall_clock = wall_clock
        self.nodes = list(root.iterate())  # the tree's shape is fixed; walked once, not every tick
        self.paths = node_paths(root)
        self.stats = {node.id: BehaviourStats(self.paths[node.id], type_name(node)) for node in self.nodes}
        self.last = {node.id: node.status for node in self.nodes}
        self.history: list[Transition] = []
        self.truncated = False

    def resume(self, state: RunnerState) -> None:
        """Carry on the counts of a resumed run (the tree itself is restored by the caller)."""
        for node in self.nodes:
            path = self.paths[node.id]
            if path in state.stats:
                self.stats[node.id] = state.stats[path]
            if path in state.last:
                self.last[node.id] = Status(state.last[path])
        self.history = list(state.history)
        self.truncated = state.history_truncated

    def state(self, ticks: int, machine_start: float, wall_s: float, tick_wall_ms: list[float]) -> RunnerState:
        return RunnerState(ticks=ticks, machine_start=machine_start, wall_s=wall_s,
                           stats={self.paths[i]: s for i, s in self.stats.items()},
                           last={self.paths[i]: s.value for i, s in self.last.items()},
                           history=list(self.history), history_truncated=self.truncated,
                           tick_wall_ms=list(tick_wall_ms))

    def tick(self, tick: int, now: float, dt: float) -> None:
        """Tick the tree once, timing each node between the yields of the tick generator."""
        last = self.last  # the statuses before this tick until the loop below updates them
        start = self.wall_clock()
        for node in self.root.tick():
            after = self.wall_clock()
            stats = self.stats[node.id]
            stats.ticks += 1
            stats.wall_ms += (after - start) * 1e3
            if last[node.id] != Status.RUNNING:
                stats.starts += 1
            start = after
        for node in self.nodes:
            status = node.status
            stats = self.stats[node.id]
            if status == Status.RUNNING:
                stats.running_s += dt
            old = last[node.id]
            if status != old:
                if status == Status.SUCCESS:
                    stats.successes += 1
                elif status == Status.FAILURE:
                    stats.failures += 1
                self._remember(Transition(tick, now, self.paths[node.id], old.value, status.value,
                                          node.feedback_message))
                last[node.id] = status

    def after_stop(self, tick: int, now: float) -> None:
        for node in self.nodes:
            if node.status != self.last[node.id]:
                self._remember(Transition(tick, now, self.paths[node.id], self.last[node.id].value,
                                          node.status.value, "stopped"))
                self.last[node.id] = node.status

    def _remember(self, transition: Transition) -> None:
        if len(self.history) < MAX_HISTORY:
            self.history.append(transition)
        else:
            self.truncated = True


def node_paths(root: Behaviour) -> dict[object, str]:
    """Each node's path of names from the root (``Mission/Task/Preflight``), made unique with ``#2``, ``#3``;
    the names report.json and the run log give the nodes."""
    paths: dict[object, str] = {}
    taken: set[str] = set()

    def walk(node: Behaviour, prefix: str) -> None:
        path = f"{prefix}/{node.name}" if prefix else node.name
        unique, n = path, 2
        while unique in taken:
            unique, n = f"{path}#{n}", n + 1
        taken.add(unique)
        paths[node.id] = unique
        for child in node.children:
            walk(child, unique)

    walk(root, "")
    return paths


def type_name(node: Behaviour) -> str:
    """A node's type as the tree file names it (``Sequence``, ``PlanCycle``)."""
    node_type = node_type_of(node)
    return node_type.name if node_type else getattr(node, "kind", type(node).__name__)


def _tip(root: Behaviour, paths: dict[object, str]) -> dict[str, str] | None:
    tip = root.tip()
    if tip is None:
        return None
    return {"node": paths.get(tip.id, tip.name), "status": tip.status.value, "feedback": tip.feedback_message}


def run_tree(root: Behaviour, backend: Backend, settings: RunSettings, *,
             wall_clock: Callable[[], float] = time.monotonic, handle_signals: bool = True,
             before_first_tick: Callable[[], None] | None = None,
             after_tick: Callable[[int, float], None] | None = None,
             resume: RunnerState | None = None,
             checkpoint: Callable[[Callable[[], RunnerState]], None] | None = None,
             tree_faults: Callable[[], list[Fault]] | None = None,
             supervisor: Supervisor | None = None) -> RunOutcome:
    """Run ``root`` against ``backend`` until it ends; the tree and the backend are always stopped.

    ``after_tick(tick, machine_time)`` is called after every tick of the tree (recording,
    progress display); it must not act on the machine. ``checkpoint(state)`` is called after
    it, with a function giving the loop's own counts should it decide to save them.
    ``resume``: the counts of a run resumed from a checkpoint (the backend, the blackboard and
    the tree are restored by the caller, the tree in ``before_first_tick``); machine time and
    ticks carry on from them. ``tree_faults()``: faults the leaves detected (a plugin that
    raised); a stopping one ends the run right after the tick that raised it, like a backend's.
    ``supervisor``: a stop and hold from outside the process (the operator station), asked before
    every advance of the backend and again before every tick of the tree: a stop e-stops the
    backend at once and ends the run; a hold skips the tree's tick (see :class:`Supervisor`).
    """
    dt = 1.0 / settings.tick_rate_hz
    recorder = _Recorder(root, wall_clock)
    request = StopRequest()
    wall_start = wall_clock()
    wall_before = 0.0 if resume is None else resume.wall_s
    ticks = 0 if resume is None else resume.ticks
    status, reason, error = "error", "not started", None
    machine_start = machine_now = 0.0
    faults_seen = tree_faults_seen = 0
    supervisor_faults: list[Fault] = []
    held = False  # the last tick was held (the supervisor's hold)
    tick_wall_ms: list[float] = [] if resume is None else list(resume.tick_wall_ms)

    def runner_state() -> RunnerState:
        return recorder.state(ticks, machine_start, wall_before + wall_clock() - wall_start, tick_wall_ms)

    signals = stop_on_signals(request) if handle_signals else _no_signals(request)
    with signals:
        try:
            backend.start()
            machine_start = machine_now = backend.now()
            root.setup_with_descendants()
            if before_first_tick is not None:
                before_first_tick()
            if resume is not None:
                machine_start = resume.machine_start
                recorder.resume(resume)
            while True:
                if request.signum is not None:
                    status, reason = "stopped", f"stopped by {signal.Signals(request.signum).name}"
                    break
                if supervisor is not None and (stop := _supervised_stop(supervisor, backend, machine_now)):
                    supervisor_faults.append(stop)
                    status, reason = "stopped", f"fault {stop.code} from {stop.source}: {stop.message}"
                    break
                if machine_now - machine_start >= settings.max_duration_s - 1e-9:
                    status, reason = "stopped", f"timed out after {settings.max_duration_s:g} s of machine time"
                    break
                holding = supervisor is not None and supervisor.hold(machine_now)
                if holding and not backend.realtime:  # a simulator's world waits with its clock
                    supervisor.idle(HOLD_POLL_S)
                    continue
                backend.advance(dt)
                machine_now = backend.now()
                stop, faults_seen = _first_stop(backend.faults(), faults_seen)
                if stop is not None:
                    status, reason = "stopped", f"backend fault {stop.code} from {stop.source}: {stop.message}"
                    break
                if supervisor is not None and (stop := _supervised_stop(supervisor, backend, machine_now)):
                    supervisor_faults.append(stop)
                    status, reason = "stopped", f"fault {stop.code} from {stop.source}: {stop.message}"
                    break
                if holding:  # a real machine's time passes: its faults are watched, the tree is not ticked
                    if not held:  # and its valves are told neutral, not left to the last command's expiry
                        backend.command(ActuatorCommand(machine_now, np.zeros(4), hold=dt))
                    held = True
                    continue
                held = False
                ticks += 1
                tick_start = wall_clock()
                recorder.tick(ticks, machine_now, dt)
                tick_wall_ms.append((wall_clock() - tick_start) * 1e3)
                if after_tick is not None:
                    after_tick(ticks, machine_now)
                if tree_faults is not None:
                    stop, tree_faults_seen = _first_stop(tree_faults(), tree_faults_seen)
                    if stop is not None:
                        status, reason = "stopped", f"fault {stop.code} from {stop.source}: {stop.message}"
                        break
                if checkpoint is not None:
                    checkpoint(runner_state)
                if root.status == Status.SUCCESS:
                    status, reason = "success", "the tree succeeded"
                    break
                if root.status == Status.FAILURE:
                    tip = root.tip()
                    why = tip.feedback_message if tip is not None else ""
                    status, reason = "failure", f"the tree failed: {why}" if why else "the tree failed"
                    break
        except Exception as exc:  # noqa: BLE001 - a bug in a behaviour or backend ends the run, reported
            status, reason = "error", f"{type(exc).__name__}: {exc}"
            error = traceback.format_exc()
        finally:
            tip = _tip(root, recorder.paths)
            stopped = stop_tree(root)
            recorder.after_stop(ticks, machine_now)
            try:
                backend.stop()
            except Exception as exc:  # noqa: BLE001 - the contract says never; report it if it happens
                error = (error or "") + f"\nbackend.stop() raised {type(exc).__name__}: {exc}"
            try:
                all_faults = backend.faults()
            except Exception:  # noqa: BLE001
                all_faults = []
            if tree_faults is not None or supervisor_faults:
                extra = [*(tree_faults() if tree_faults is not None else []), *supervisor_faults]
                all_faults = sorted([*all_faults, *extra], key=lambda f: f.time)
    return RunOutcome(
        status=status, reason=reason, ticks=ticks, machine_s=machine_now - machine_start,
        wall_s=wall_before + wall_clock() - wall_start, signum=request.signum,
        behaviours=list(recorder.stats.values()), history=recorder.history, history_truncated=recorder.truncated,
        faults=all_faults, stopped_running=[recorder.paths[n.id] for n in stopped], stopped_at=tip, error=error,
        tick_wall_ms=tick_wall_ms)


def _supervised_stop(supervisor: Supervisor, backend: Backend, machine_now: float) -> Fault | None:
    """The supervisor's stop, if it asks for one now: the backend is e-stopped before anything else happens."""
    stop = supervisor.check(machine_now)
    if stop is not None:
        backend.estop(stop.message)
    return stop


def _first_stop(faults: list[Fault], seen: int) -> tuple[Fault | None, int]:
    """The first stopping fault among those after the ``seen`` first, and how many there are now."""
    return next((f for f in faults[seen:] if f.severity >= FaultSeverity.STOP), None), len(faults)


@contextmanager
def _no_signals(request: StopRequest) -> Iterator[StopRequest]:
    yield request
