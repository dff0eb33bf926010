"""End to end: a mission killed with SIGKILL in the middle of a dig cycle, then resumed.

`earthcut run` runs in its own process; once a checkpoint after the first finished cycle
is on disk and the next cycle is under way, the test kills it (no handler runs, nothing
is flushed), then `earthcut run --resume DIR` continues it. The mission is
``missions/benchmarks/short/level_patch_inspected.yaml``: two dig cycles (the second one
tip grading) and an inspection. Judged against the same mission run without interruption,
with the same seed, on the
simulator's true terrain: the resumed run succeeds, reports one resume, has every cycle
once (the interrupted one started again from its beginning, none lost, none finished
twice), and ends within 1 cm of the uninterrupted run's final error — in fact with the same one: the
resumed run is the uninterrupted run, cycle for cycle.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from earthcut.executive.checkpoint.store import FILE_NAME, peek
from earthcut.executive.cli import main

ROOT = Path(__file__).resolve().parents[1]

MISSION = ROOT / "missions" / "benchmarks" / "short" / "level_patch_inspected.yaml"

pytestmark = [pytest.mark.slow(wall_s=100)]


def _kill_mid_cycle(mission: Path, out: Path, timeout_s: float = 600.0) -> float:
    """Start the mission in a child process; SIGKILL it 4 s (wall) after its first checkpoint."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    child = subprocess.Popen([sys.executable, "-m", "earthcut.executive.cli", "run", str(mission), "--out", str(out),
                              "--no-log"], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + timeout_s
    try:
        while not (out / FILE_NAME).exists():
            assert child.poll() is None, child.stderr.read().decode() if child.stderr else ""
            assert time.monotonic() < deadline, "no checkpoint within the time limit"
            time.sleep(0.5)
        time.sleep(4.0)  # into the next cycle (the second takes about 30 s of machine time, over 10 s of wall)
        assert child.poll() is None, "the run ended before it could be killed"
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    return peek(out).machine_time


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict:
    """The same mission, seed 0, run without interruption: its report."""
    out = tmp_path_factory.mktemp("uninterrupted") / "run"
    assert main(["run", str(MISSION), "--out", str(out), "--no-log"]) == 0
    return json.loads((out / "report.json").read_text())


@pytest.fixture(scope="module")
def resumed(tmp_path_factory):
    out = tmp_path_factory.mktemp("resume") / "run"
    checkpoint_time = _kill_mid_cycle(MISSION, out)
    assert not (out / "report.json").exists()  # SIGKILL: the killed run wrote nothing more
    status = main(["run", "--resume", str(out)])
    report = json.loads((out / "report.json").read_text())
    return status, report, checkpoint_time, out


def test_a_killed_mission_resumes_and_succeeds_once_resumed(resumed):
    status, report, checkpoint_time, out = resumed
    assert status == 0 and report["status"] == "success", (report["reason"], report["stopped_at"])
    assert report["resumed"] == 1
    assert checkpoint_time > 0.0
    assert not (out / FILE_NAME).exists()  # the run ended by itself: nothing left to resume


def test_every_cycle_is_there_once_and_none_was_lost(resumed, uninterrupted):
    _, report, checkpoint_time, _ = resumed
    cycles = report["cycles"]["list"]
    assert [c["index"] for c in cycles] == list(range(1, len(cycles) + 1))
    assert all(c["status"] == "success" for c in cycles)
    starts = [c["start"] for c in cycles]
    assert starts == sorted(starts)  # machine time runs on through the resume, never back
    # the cycles finished before the checkpoint are the uninterrupted run's, kept and not done again
    before = [c for c in cycles if c["end"] <= checkpoint_time]
    assert before, "no cycle finished before the checkpoint"
    keys = ("index", "kind", "planned_kind", "start", "end", "expected_volume")
    assert [{k: c[k] for k in keys} for c in before] == [{k: c[k] for k in keys}
                                                          for c in uninterrupted["cycles"]["list"][:len(before)]]
    # the interrupted cycle began again at the checkpoint: the first one after it starts one tick later
    after = cycles[len(before)]
    assert checkpoint_time < after["start"] <= checkpoint_time + 0.11


def test_after_the_resume_the_run_is_the_uninterrupted_one(resumed, uninterrupted):
    """Everything that decides the run's course is in the checkpoint or starts afresh with each reference (the MPC's
    solver): the resumed run's cycles after the checkpoint are the uninterrupted run's too, to the tick."""
    _, report, _, _ = resumed
    keys = ("index", "kind", "planned_kind", "start", "end", "expected_volume", "status")
    assert [{k: c[k] for k in keys} for c in report["cycles"]["list"]] == [{k: c[k] for k in keys}
                                                                          for c in uninterrupted["cycles"]["list"]]
    assert report["machine_time_s"] == uninterrupted["machine_time_s"]
    assert report["final_error"] == uninterrupted["final_error"]


def test_the_resumed_run_ends_where_the_uninterrupted_one_does(resumed, uninterrupted):
    _, report, _, _ = resumed
    assert report["final_error"]["source"] == "true_terrain"
    assert abs(report["final_error"]["mean_abs_m"] - uninterrupted["final_error"]["mean_abs_m"]) <= 0.01
    assert report["final_error"]["mean_abs_m"] <= 0.10
    assert report["inspection"]["passed"] is True


def test_resuming_a_finished_run_is_refused_with_a_reason(resumed, capsys):
    _, _, _, out = resumed
    assert main(["run", "--resume", str(out)]) == 2
    assert "nothing" in capsys.readouterr().err
