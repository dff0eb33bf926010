"""A real-time backend's checkpoints are pickled and written by a forked child, not in the run's process: the file is
the one the run's own process would write, byte for byte; a writer that fails is reported and the run goes on."""

from __future__ import annotations

import os

import py_trees
import pytest

from earthcut.behaviours.context import MissionContext
from earthcut.executive.checkpoint import store
from earthcut.executive.checkpoint.writer import Checkpointer, RunIdentity
from earthcut.executive.runner import RunnerState
from task_world import KinematicBackend, SoilLevel

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the background writer forks")


def checkpointer(machine, folder, background: bool) -> Checkpointer:
    backend = KinematicBackend(machine, SoilLevel(0.0), machine.mid_stroke())
    context = MissionContext(machine=machine)
    context.bind(backend, {})
    root = py_trees.behaviours.Success(name="Done")
    identity = RunIdentity("mission.yaml", "0" * 64, {"backend": "kinematic"}, 0, "2026-12-18T00:00:00")
    return Checkpointer(folder, root, backend, context, {}, {"truth": [1.0, 2.0]}, identity, background=background)


def runner_state() -> RunnerState:
    return RunnerState(ticks=42, machine_start=0.0, wall_s=4.2, stats={}, last={}, history=[],
                       history_truncated=False, tick_wall_ms=[1.0, 2.0])


def test_the_child_writes_the_file_the_process_would(machine, tmp_path):
    py_trees.blackboard.Blackboard.clear()
    py_trees.blackboard.Blackboard.set("/mission/answer", list(range(1000)))
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    in_process = checkpointer(machine, here, background=False)
    in_process.write(runner_state(), (1, 0, 0))
    forked = checkpointer(machine, there, background=True)
    forked.write(runner_state(), (1, 0, 0))
    assert forked._writer is not None and forked._writer.pid != os.getpid()
    report = forked.report()  # waits for the child
    assert report["failed"] is None and report["written"] == 1 and report["background"] is True
    assert report["blocked_ms"] <= report["write_ms"]
    written = (there / store.FILE_NAME).read_bytes()
    assert written == (here / store.FILE_NAME).read_bytes()
    assert report["bytes"] == len(written)
    saved = store.peek(there)
    assert saved.cycles_done == 1 and saved.runner.ticks == 42 and saved.blackboard["/mission/answer"][-1] == 999
    py_trees.blackboard.Blackboard.clear()


def test_a_writer_that_fails_is_reported_and_the_next_progress_tries_again(machine, tmp_path, capfd):
    py_trees.blackboard.Blackboard.clear()
    py_trees.blackboard.Blackboard.set("/mission/unpicklable", lambda: None)
    forked = checkpointer(machine, tmp_path, background=True)
    forked.write(runner_state(), (1, 0, 0))
    report = forked.report()
    assert "ended with code 1" in report["failed"] and report.get("written") is None
    assert not (tmp_path / store.FILE_NAME).exists()
    assert "checkpoint writer:" in capfd.readouterr().err
    py_trees.blackboard.Blackboard.set("/mission/unpicklable", "now a string")
    forked.write(runner_state(), (2, 0, 0))
    assert forked.report()["written"] == 1 and store.peek(tmp_path).cycles_done == 2
    py_trees.blackboard.Blackboard.clear()
