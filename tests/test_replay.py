"""`earthcut replay RUN`: a run's summary and its tree at a machine time, from run.mcap (executive/replay.py).

The log is written by the real RunLog while the quick mission's tree works the scripted
world (tests/task_world.py: no simulator), with one warning fault raised on the way.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from task_world import KinematicBackend, ScriptedInspection, ScriptedMapper, ScriptedPlanner, SoilLevel, TrackingMpc

from earthcut.executive.cli import main
from earthcut.executive.mission import load_mission
from earthcut.executive.mission.runtime import seed_blackboard
from earthcut.executive.replay import depth_of, summarise
from earthcut.executive.run_log import RunLog
from earthcut.executive.runner import RunSettings, run_tree
from earthcut.executive.tree import build_tree
from earthcut.model.grid import GridSpec
from earthcut.model.messages import Fault, FaultSeverity


class FaultyBackend(KinematicBackend):
    """The scripted machine, with a warning from the hydraulics at 5 s."""

    def faults(self) -> list[Fault]:
        if self.t >= 5.0 - 1e-9:
            return [Fault(42, "hydraulics", "oil temperature high", 5.0, FaultSeverity.WARNING)]
        return []


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    import py_trees

    out = tmp_path_factory.mktemp("replay")
    mission = load_mission("missions/quick.yaml")
    py_trees.blackboard.Blackboard.clear()
    world = SoilLevel(excess=0.5)  # two normal cuts (0.3 each): two cycles, then the inspection
    machine = mission.machine
    backend = FaultyBackend(machine, world, machine.mid_stroke())
    plugins = {"mapping": ScriptedMapper(machine, world, GridSpec((-6.0, -7.0), 0.5, (28, 36))),
               "planning": ScriptedPlanner(machine, world, backend), "mpc": TrackingMpc(machine),
               "inspection": ScriptedInspection(machine, world)}
    context = mission.context()
    built = build_tree(mission.tree, context)
    context.bind(backend, plugins)
    log = RunLog(out / "run.mcap", mission, built.root, backend, context,
                 metadata={"mission": mission.name, "backend": "kinematic", "seed": 0})
    outcome = run_tree(built.root, backend, RunSettings(10.0, 300.0), handle_signals=False,
                       before_first_tick=lambda: seed_blackboard(mission), after_tick=log)
    log.close({"status": outcome.status, "reason": outcome.reason, "ticks": outcome.ticks,
               "wall_s": outcome.wall_s, "stopped_at": ""}, now=backend.now())
    assert outcome.status == "success", outcome.reason
    return out, outcome, context.log


def replay(capsys, *argv) -> tuple[int, str, str]:
    rc = main(["replay", *map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_the_summary_tells_how_it_ended_the_timeline_the_cycles_and_the_faults(run_folder, capsys):
    out, outcome, log = run_folder
    rc, text, err = replay(capsys, out)
    assert rc == 0, err
    assert "mission 'quick' on kinematic" in text
    assert "ended: success: the tree succeeded" in text and f"{outcome.ticks} ticks logged" in text
    assert f"dig cycles: {len(log.cycles)} ended, {len(log.cycles)} completed" in text
    assert len(log.cycles) == 2
    for cycle in log.cycles:
        assert f"{cycle.start:.1f}-{cycle.end:.1f} s  success" in text
    assert "faults: 1" in text and "42 from hydraulics: oil temperature high" in text
    assert "inspections: 1" in text
    timeline = text.split("timeline", 1)[1].split("dig cycles", 1)[0]
    assert "Mission/Task/Preflight" in timeline and "-> SUCCESS" in timeline
    assert "Approach" not in timeline  # the phases are far below the top levels


def test_the_timeline_holds_status_changes_of_the_top_levels_only(run_folder):
    out, outcome, _ = run_folder
    summary = summarise(out, depth=4)
    assert summary.complete and summary.ticks == outcome.ticks
    assert summary.transitions and all(depth_of(t.node) <= 4 for t in summary.transitions)
    assert all(t.new != "INVALID" and t.new != t.old for t in summary.transitions)
    assert summary.transitions[-1].node == "Mission" and summary.transitions[-1].new == "SUCCESS"
    deeper = summarise(out, depth=30).transitions
    assert any(t.node.endswith("/Cut") for t in deeper)
    times = [t.time for t in deeper]
    assert times == sorted(times)


def test_at_prints_every_node_with_its_status_and_feedback_then(run_folder, capsys):
    out, _, log = run_folder
    cut = next(p for p in log.cycles[0].phases if p.phase == "cut")
    at = cut.start + 0.05  # the cut is under way
    rc, text, err = replay(capsys, out, "--at", f"{at:.2f}")
    assert rc == 0, err
    first = text.splitlines()[0]
    assert first.startswith("tree after tick") and f"at {np.floor(at * 10) / 10:.1f} s" in first
    running = [line for line in text.splitlines() if line.strip().startswith("* ")]
    names = [line.split()[1] for line in running]
    assert names[0] == "Mission" and "Cut" in names and "Approach" not in names
    assert "machine at" in text and "q = [" in text
    rc, shallow, _ = replay(capsys, out, "--at", f"{at:.2f}", "--depth", "2")
    assert rc == 0 and "Cut" not in shallow and "EstimateState" in shallow
    rc, early, _ = replay(capsys, out, "--at", "0.01")
    assert rc == 0 and "no tick at or before 0.01 s" in early


def test_a_log_cut_short_replays_to_its_last_chunk(run_folder, tmp_path, capsys):
    out, _, _ = run_folder
    cut = tmp_path / "cut.mcap"
    shutil.copy(out / "run.mcap", cut)
    with open(cut, "r+b") as f:
        f.truncate(int(cut.stat().st_size * 0.7))
    rc, text, err = replay(capsys, cut)
    assert rc == 0, err
    assert "ended: unknown, the log is cut short" in text and "ticks logged" in text


def test_a_folder_without_a_log_or_a_file_that_is_not_one_is_a_plain_error(tmp_path, capsys):
    rc, _, err = replay(capsys, tmp_path)
    assert rc == 2 and "no run.mcap here" in err and "--no-log" in err
    (tmp_path / "run.mcap").write_text("not a log")
    rc, _, err = replay(capsys, tmp_path)
    assert rc == 2 and "not an MCAP file" in err
    rc, _, err = replay(capsys, tmp_path / "missing")
    assert rc == 2 and "no such run folder" in err
    assert "Traceback" not in err


def _write_part(path, ticks, cycles, outcome=None, label="first part"):
    """A log part as RunLog lays it out: /tree each tick (one node), /cycles as they end, the outcome at the end."""
    import json

    from mcap.writer import Writer

    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="test")
        schema = writer.register_schema("json", "jsonschema", b"{}")
        channels = {topic: writer.register_channel(topic, "json", schema) for topic in ("/tree", "/cycles")}
        for tick, time in ticks:
            data = {"tick": tick, "status": "RUNNING", "nodes": [{"path": "Mission", "name": "Mission",
                                                                  "status": "RUNNING", "feedback": f"{label} at {time:.1f}"}]}
            writer.add_message(channels["/tree"], log_time=int(time * 1e9), data=json.dumps(data).encode(),
                               publish_time=int(time * 1e9))
        for cycle in cycles:
            writer.add_message(channels["/cycles"], log_time=int(cycle["end"] * 1e9), data=json.dumps(cycle).encode(),
                               publish_time=int(cycle["end"] * 1e9))
        writer.add_metadata("run", {"mission": "quick", "backend": "sim", "seed": "0"})
        if outcome is not None:
            writer.add_metadata("outcome", outcome)
        writer.finish()


def test_a_resumed_run_replays_as_one_log_each_tick_once(tmp_path, capsys):
    """Killed at 4.6 s after a checkpoint at 3.0 s, resumed from it: the folder's two parts read as one log, the
    interrupted run's ticks and cycle after the checkpoint left out (the resumed run did them again)."""
    _write_part(tmp_path / "run.mcap", [(k, 0.1 * k) for k in range(1, 47)],
                [{"index": 1, "start": 0.5, "end": 2.9, "status": "success"},
                 {"index": 2, "start": 3.0, "end": 4.5, "status": "success"}])  # the kill's cycle: redone
    _write_part(tmp_path / "run.resume1.mcap", [(k, 0.1 * k) for k in range(31, 81)],
                [{"index": 2, "start": 3.1, "end": 6.0, "status": "success"}],
                outcome={"status": "success", "reason": "the tree succeeded", "wall_s": "9.0"}, label="resumed")
    summary = summarise(tmp_path)
    assert summary.parts == ["run.mcap", "run.resume1.mcap"]
    assert summary.ticks == 80 and (summary.first, summary.last) == pytest.approx((0.1, 8.0))
    assert [(c["index"], c["end"]) for c in summary.cycles] == [(1, 2.9), (2, 6.0)]
    assert summary.complete and summary.metadata["outcome"]["status"] == "success"
    rc, text, err = replay(capsys, tmp_path)
    assert rc == 0, err
    assert "resumed 1x" in text and "ended: success" in text
    rc, text, _ = replay(capsys, tmp_path, "--at", "4.0")  # after the checkpoint: the resumed run's tick
    assert rc == 0 and "tick 40 at 4.0 s" in text and "resumed at 4.0" in text and "first part" not in text
    # one part alone is still one log
    assert summarise(tmp_path / "run.mcap").ticks == 46
