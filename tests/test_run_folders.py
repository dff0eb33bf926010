"""Run folders never lose a run, a checkpoint is never half written, and a resume is refused with a reason.

The runs here are the quick mission cut to a few seconds of machine time (they end
"stopped: timed out"), so each takes seconds; the whole mission killed and resumed is
tests/test_resume_e2e.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from earthcut.executive import run as run_module
from earthcut.executive.checkpoint.store import FILE_NAME, Checkpoint, CheckpointError, file_digest, peek, read, write
from earthcut.executive.cli import main
from earthcut.executive.runner import RunnerState

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"


def short_mission(tmp: Path, seconds: float = 2.0) -> Path:
    text = (MISSIONS / "quick.yaml").read_text().replace("max_duration_s: 900", f"max_duration_s: {seconds:g}")
    path = tmp / "short.yaml"
    path.write_text(text)
    return path


def checkpoint_of(mission: Path, **changes) -> Checkpoint:
    fields = dict(mission_file=str(mission), mission_digest=file_digest(mission), options={"seed": 0}, resumed=0,
                  started_at="2026-12-17T10:00:00+00:00", machine_time=12.5, cycles_done=1,
                  runner=RunnerState(1, 0.0, 1.0, {}, {}, [], False, []), tree={}, blackboard={"/x": [1, 2]},
                  context={}, plugins={}, backend_state=None, recorders={})
    fields.update(changes)
    return Checkpoint(**fields)


# ----------------------------------------------------------------------------- the checkpoint file


def test_a_checkpoint_reads_back_with_its_references_bound_to_the_new_run(tmp_path):
    mission = short_mission(tmp_path)
    old_backend, new_backend = object(), object()
    checkpoint = checkpoint_of(mission, recorders={"truth": {"backend": old_backend, "times": [0.1, 0.2]}})
    size = write(tmp_path, checkpoint, {"backend": old_backend})
    assert size == (tmp_path / FILE_NAME).stat().st_size
    back = read(tmp_path, {"backend": new_backend})
    assert back.recorders["truth"]["backend"] is new_backend  # a reference, not a copy of the old object
    assert back.recorders["truth"]["times"] == [0.1, 0.2] and back.blackboard == {"/x": [1, 2]}
    assert peek(tmp_path).machine_time == 12.5


def test_a_write_cut_short_leaves_the_previous_checkpoint_whole(tmp_path, monkeypatch):
    mission = short_mission(tmp_path)
    write(tmp_path, checkpoint_of(mission, machine_time=10.0), {})

    def dies(src, dst):  # the process is killed after writing the new file, before the rename
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", dies)
    with pytest.raises(KeyboardInterrupt):
        write(tmp_path, checkpoint_of(mission, machine_time=20.0), {})
    monkeypatch.undo()
    assert peek(tmp_path).machine_time == 10.0


def test_a_damaged_or_missing_checkpoint_is_a_reason_not_a_traceback(tmp_path):
    with pytest.raises(CheckpointError, match="holds no checkpoint"):
        peek(tmp_path)
    (tmp_path / FILE_NAME).write_bytes(b"\x80\x05 not a pickle")
    with pytest.raises(CheckpointError, match="cannot be read"):
        peek(tmp_path)


# ----------------------------------------------------------------------------- run folders


def test_default_run_folders_are_unique_within_the_same_second(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(run_module, "default_out_dir", lambda name: Path("runs") / f"{name}-20261217-101010")
    first = run_module._claim_out(None, "quick", force=False)
    second = run_module._claim_out(None, "quick", force=False)
    assert first != second and first.is_dir() and second.is_dir()
    assert second.name == "quick-20261217-101010-2"


def test_an_out_folder_holding_a_run_is_refused_unless_forced(tmp_path, capsys):
    mission = short_mission(tmp_path)
    out = tmp_path / "run"
    out.mkdir()
    (out / "report.json").write_text('{"status": "success"}')
    assert main(["run", str(mission), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "already holds a run" in err and "--force" in err and "Traceback" not in err
    assert json.loads((out / "report.json").read_text()) == {"status": "success"}  # nothing lost

    (out / FILE_NAME).write_bytes(b"stale")
    status = main(["run", str(mission), "--out", str(out), "--force", "--no-log"])
    assert status == 1  # the short mission times out
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "stopped" and "timed out" in report["reason"]
    assert not (out / FILE_NAME).exists() or peek(out).mission_file == str(mission)  # the stale one is gone


def test_a_closed_output_pipe_keeps_the_report_and_the_exit_status(tmp_path):
    mission = short_mission(tmp_path)
    out = tmp_path / "run"
    reader = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.close()"], stdin=subprocess.PIPE)
    reader.wait()
    child = subprocess.run([sys.executable, "-m", "earthcut.executive.cli", "run", str(mission), "--out", str(out),
                            "--no-log"], cwd=ROOT, stdin=subprocess.DEVNULL, stdout=reader.stdin,
                           stderr=subprocess.PIPE, timeout=300)
    reader.stdin.close()
    assert child.returncode == 1, child.stderr.decode()[-2000:]  # timed out: a failed run, not 0
    assert "Traceback" not in child.stderr.decode()
    assert json.loads((out / "report.json").read_text())["status"] == "stopped"


# ----------------------------------------------------------------------------- resume refused


@pytest.mark.parametrize("case", ["changed", "ended", "other_mission", "with_options"])
def test_a_resume_that_cannot_be_done_says_why(tmp_path, capsys, case):
    mission = short_mission(tmp_path)
    out = tmp_path / "run"
    out.mkdir()
    write(out, checkpoint_of(mission), {})
    args = ["run", "--resume", str(out)]
    expected = {"changed": "changed since the checkpoint", "ended": "nothing is left to do",
                "other_mission": "not", "with_options": "drop --seed"}[case]
    if case == "changed":
        mission.write_text(mission.read_text() + "\n# edited\n")
    elif case == "ended":
        (out / "report.json").write_text('{"status": "success"}')
    elif case == "other_mission":
        args.insert(1, str(MISSIONS / "slope45.yaml"))
    else:
        args += ["--seed", "3"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err
