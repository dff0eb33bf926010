"""Stopping: every running leaf's terminate() runs, then the backend stops; signals and faults end a run.

Trees are written inline; leaves that record their initialise/terminate calls and a
fake backend that records start/stop come from ``executive_fakes``.
"""

from __future__ import annotations

import signal

import py_trees
import pytest
from py_trees.common import Status

from executive_fakes import FakeBackend, Recorder, fake_backend, fake_registry

from earthcut.behaviours.context import MissionContext
from earthcut.executive.registry import using
from earthcut.executive.runner import RunSettings, run_tree
from earthcut.executive.tree import build_tree, parse_tree, stop_tree
from earthcut.model.yamlfile import parse_yaml

NESTED = """
tree:
  root:
    Parallel:
      name: Top
      policy: success_on_all
      children:
        - Recorder: {name: Background}
        - Sequence:
            children:
              - Succeed
              - Retry:
                  num_failures: 3
                  child:
                    EternalGuard:
                      conditions: [EstopClear]
                      child:
                        Timeout:
                          duration: 100
                          child:
                            ForEach:
                              source: /demo/items
                              target: /demo/item
                              child: {Recorder: {name: Deep}}
        - Selector:
            children:
              - Fail
              - Recorder: {name: Fallback}
"""


@pytest.fixture(autouse=True)
def registry():
    py_trees.blackboard.Blackboard.storage.clear()
    Recorder.calls.clear()
    FakeBackend.instances.clear()
    with using(fake_registry()) as reg:
        yield reg


def build(text: str, registry, machine, backend=None):
    context = MissionContext(machine=machine)
    if backend is not None:
        context.bind(backend)
    return build_tree(parse_tree(parse_yaml(text, "tree.yaml"), ("tree",), registry), context, registry).root


def test_stop_terminates_every_running_leaf(registry, machine):
    backend = fake_backend(machine)
    root = build(NESTED, registry, machine, backend)
    py_trees.blackboard.Blackboard.set("/demo/items", [1, 2, 3])
    for _ in range(3):
        backend.advance(0.1)
        root.tick_once()
    running = {n.name for n in root.iterate() if n.status == Status.RUNNING}
    assert {"Background", "Deep", "Fallback"} <= running
    stopped = stop_tree(root)
    assert {n.name for n in stopped} == running
    assert sorted(Recorder.terminated()) == ["Background", "Deep", "Fallback"]
    assert all(n.status == Status.INVALID for n in root.iterate())


def test_py_trees_shutdown_alone_would_leave_leaves_running(registry, machine):
    """Why stop_tree exists: BehaviourTree.shutdown()/interrupt() call no terminate()."""
    backend = fake_backend(machine)
    root = build(NESTED, registry, machine, backend)
    py_trees.blackboard.Blackboard.set("/demo/items", [1])
    tree = py_trees.trees.BehaviourTree(root)
    tree.tick()
    tree.interrupt()
    tree.shutdown()
    assert Recorder.terminated() == []
    assert any(n.status == Status.RUNNING for n in root.iterate())
    stop_tree(root)
    assert sorted(Recorder.terminated()) == ["Background", "Deep", "Fallback"]


FOREVER = "tree:\n  root: {Sequence: {children: [BackendHealthy, {Recorder: {name: Digging}}]}}\n"


def test_a_run_that_times_out_stops_the_tree_then_the_backend(registry, machine):
    backend = fake_backend(machine)
    root = build(FOREVER, registry, machine, backend)
    events = []
    backend_stop = backend.stop
    backend.stop = lambda: (events.append(("backend.stop", list(Recorder.terminated()))), backend_stop())
    outcome = run_tree(root, backend, RunSettings(tick_rate_hz=10, max_duration_s=2.0), handle_signals=False)
    assert outcome.status == "stopped" and "timed out after 2 s of machine time" in outcome.reason
    assert outcome.ticks == 20 and outcome.machine_s == pytest.approx(2.0)
    assert backend.advanced == pytest.approx(2.0)
    assert events == [("backend.stop", ["Digging"])]  # the leaves first, then the backend
    assert backend.calls[0] == "start" and backend.calls[-1] == "stop"
    assert outcome.stopped_running == ["Sequence/Digging", "Sequence"]
    digging = next(s for s in outcome.behaviours if s.node == "Sequence/Digging")
    assert digging.starts == 1 and digging.ticks == 20 and digging.running_s == pytest.approx(2.0)


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_run(registry, machine, signame):
    backend = fake_backend(machine)
    text = ("tree:\n  root:\n    Parallel:\n      children:\n        - Recorder: {name: Digging}\n"
            f"        - SignalSelf: {{at_tick: 4, signal: {signame}}}\n")
    root = build(text, registry, machine, backend)
    before = signal.getsignal(getattr(signal, signame))
    outcome = run_tree(root, backend, RunSettings(10, 60.0))
    assert outcome.status == "stopped" and outcome.reason == f"stopped by {signame}"
    assert outcome.signum == getattr(signal, signame)
    assert outcome.ticks == 4  # checked at the start of the next tick
    assert Recorder.terminated() == ["Digging"]
    assert backend.calls.count("stop") == 1
    assert signal.getsignal(getattr(signal, signame)) is before  # handlers restored


def test_a_stopping_fault_ends_the_run(registry, machine):
    backend = fake_backend(machine, fault_at=1.0)
    root = build(FOREVER, registry, machine, backend)
    outcome = run_tree(root, backend, RunSettings(10, 60.0), handle_signals=False)
    assert outcome.status == "stopped"
    assert outcome.reason == "backend fault 7 from hydraulics: pressure sensor lost"
    assert outcome.ticks == 9 and Recorder.terminated() == ["Digging"]
    assert [f.code for f in outcome.faults] == [7]


def test_a_behaviour_that_raises_is_reported_and_everything_still_stops(registry, machine):
    backend = fake_backend(machine)
    text = ("tree:\n  root:\n    Parallel:\n      children:\n        - Recorder: {name: Digging}\n"
            "        - Sequence: {children: [{Wait: {duration: 0.3}}, Explode]}\n")
    root = build(text, registry, machine, backend)
    outcome = run_tree(root, backend, RunSettings(10, 60.0), handle_signals=False)
    assert outcome.status == "error" and outcome.reason == "RuntimeError: boom"
    assert "Traceback" in outcome.error and "boom" in outcome.error
    assert Recorder.terminated() == ["Digging"] and backend.calls[-1] == "stop"


def test_success_and_the_history(registry, machine):
    backend = fake_backend(machine)
    text = ("tree:\n  root:\n    Sequence:\n      name: Job\n      children:\n"
            "        - Wait: {duration: 0.5}\n        - SetBlackboard: {key: /demo/done, value: 3}\n"
            "        - CheckBlackboard: {key: /demo/done, op: '>=', value: 3}\n")
    root = build(text, registry, machine, backend)
    clock = iter(range(1000))
    outcome = run_tree(root, backend, RunSettings(10, 60.0), handle_signals=False,
                       wall_clock=lambda: float(next(clock)))
    assert outcome.status == "success" and outcome.ticks == 6  # the wait starts on tick 1 at 0.1 s
    assert outcome.stopped_running == []
    changes = [(t.tick, t.node, t.new) for t in outcome.history]
    assert (1, "Job/Wait", "RUNNING") in changes and (6, "Job/Wait", "SUCCESS") in changes
    assert (6, "Job", "SUCCESS") in changes
    assert (6, "Job/CheckBlackboard?", "SUCCESS") in changes
    assert outcome.wall_s == float(int(outcome.wall_s)) and outcome.wall_s > 0  # the injected clock was used
    wait = next(s for s in outcome.behaviours if s.node == "Job/Wait")
    assert wait.running_s == pytest.approx(0.5) and wait.successes == 1
