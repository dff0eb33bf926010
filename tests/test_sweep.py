"""``earthcut sweep``: the sweep file's located errors, expansion, run ids, results, resume, and a real tiny sweep.

Everything here runs without Ray and without simulating: results are made from run folders
written by hand, and the command is driven through ``InProcessEngine`` with a stand-in for
``earthcut run``. Real sweeps on a local Ray (the smoke benchmark killed and resumed, a broken
run, a sweep repeated) are in tests/test_sweep_smoke.py.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import re
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from earthcut.executive.cli import main
from earthcut.executive.sweep import command as sweep_command_module
from earthcut.executive.sweep.command import sweep_command
from earthcut.executive.sweep.expand import (MISSION_FILE, absolute_files, check_base_missions, combinations, plan,
                                             run_id, runs, set_at, write_missions)
from earthcut.executive.sweep.results import CSV_FILE, SUMMARY_FILE, row_of, summary_markdown, write_results
from earthcut.executive.sweep.runner import RECORD_FILE, REPORT_FILE, InProcessEngine, Job, execute, finished
from earthcut.executive.sweep.schema import load_sweep
from earthcut.model.yamlfile import ConfigError

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "missions" / "quick.yaml"


def sweep_file(tmp_path: Path, text: str, name: str = "sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text.replace("QUICK", str(QUICK)))
    return path


def line_of(path: Path, fragment: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if fragment in line)


def messages_of(path: Path, out: Path) -> list[str]:
    """The located messages a sweep file gets, through every check short of running."""
    sweep = load_sweep(path)
    with pytest.raises(ConfigError) as caught:
        check_base_missions(sweep)
        write_missions(sweep, plan(sweep, runs(sweep)), out)
    return [str(m) for m in caught.value.messages]


# ----------------------------------------------------------------------------- located errors


def test_a_bad_axis_path_names_the_key_the_mission_lacks(tmp_path):
    path = sweep_file(tmp_path, "missions: [QUICK]\naxes:\n  seed: [0, 1]\n  target.heigth: [0.0, 0.1]\n")
    messages = messages_of(path, tmp_path / "out")
    line = line_of(path, "target.heigth")
    assert len(messages) == 1, messages
    assert messages[0].startswith(f"{path}:{line}:3: axes.target.heigth: ")
    assert "has no target.heigth" in messages[0] and "did you mean 'height'?" in messages[0]


def test_a_path_into_a_value_or_past_a_list_is_located_at_the_axis(tmp_path):
    path = sweep_file(tmp_path, "missions: [QUICK]\naxes:\n  target.kind.x: [1]\n  base_locations.3.x: [1.0]\n")
    messages = messages_of(path, tmp_path / "out")
    assert messages[0].startswith(f"{path}:3:3: axes.target.kind.x: ") and "target.kind is 'plane'" in messages[0]
    assert messages[1].startswith(f"{path}:4:3: axes.base_locations.3.x: ") and "list of 1 item" in messages[1]


def test_a_bad_value_is_located_at_the_value(tmp_path):
    path = sweep_file(tmp_path, "missions: [QUICK]\naxes:\n  backend.soil: [loam, mud]\n  roi.depth: [2.0, -1]\n")
    messages = messages_of(path, tmp_path / "out")
    soil = [m for m in messages if "axes.backend.soil[1]" in m]
    depth = [m for m in messages if "axes.roi.depth[1]" in m]
    assert soil and soil[0].startswith(f"{path}:3:24: axes.backend.soil[1]: ") and "'mud'" in soil[0]
    assert depth and depth[0].startswith(f"{path}:4:20: ")
    assert all(m.startswith(str(path)) for m in messages), messages


def test_the_sweep_files_own_mistakes_are_located(tmp_path):
    path = sweep_file(tmp_path, "missions: [QUICK, nowhere/*.yaml]\ncombine: list\naxes:\n  seed: [0, -1]\n"
                                "  backend.soil: [loam]\nwall_limt_s: 5\n")
    with pytest.raises(ConfigError) as caught:
        load_sweep(path)
    assert [str(m) for m in caught.value.messages] == [
        f"{path}:6:1: wall_limt_s: unknown field 'wall_limt_s'; did you mean 'wall_limit_s'?"]
    path.write_text(path.read_text().replace("wall_limt_s: 5\n", ""))
    with pytest.raises(ConfigError) as caught:
        load_sweep(path)
    text = [str(m) for m in caught.value.messages]
    column = path.read_text().index("nowhere") + 1
    assert text[0].startswith(f"{path}:1:{column}: missions[1]: no mission file matches 'nowhere/*.yaml'")
    assert text[1].startswith(f"{path}:4:13: axes.seed[1]: Input should be greater than or equal to 0")
    assert text[2].startswith(f"{path}:5:3: axes.backend.soil: combine: list") and "has 1, seed has 2" in text[2]


def test_the_command_exits_2_with_located_messages(tmp_path, capsys):
    pytest.importorskip("ray")
    path = sweep_file(tmp_path, "missions: [QUICK]\naxes:\n  target.heigth: [0.0]\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert re.match(rf"^{re.escape(str(path))}:3:3: axes\.target\.heigth: ", err), err
    assert "Traceback" not in err


def test_without_ray_the_command_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    real = sweep_command_module.importlib.util.find_spec
    monkeypatch.setattr(sweep_command_module.importlib.util, "find_spec",
                        lambda name, *a: None if name == "ray" else real(name, *a))
    assert main(["sweep", str(ROOT / "missions" / "sweeps" / "soils.yaml"), "--out", str(tmp_path)]) == 3
    assert "pip install 'earthcut[sweep]'" in capsys.readouterr().err


def test_help_lists_sweep(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert re.search(r"^\s+sweep\s", capsys.readouterr().out, re.M)


# ----------------------------------------------------------------------------- expansion and run ids


def test_grid_is_every_combination_and_list_zips():
    axes = {"a": [1, 2], "b": ["x", "y", "z"]}
    assert combinations(axes, "grid") == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
    assert combinations({"a": [1, 2], "b": ["x", "y"]}, "list") == [(0, 0), (1, 1)]
    assert combinations({}, "grid") == [()]


def test_runs_cross_missions_with_the_axes(tmp_path):
    other = tmp_path / "m" / "other.yaml"
    other.parent.mkdir()
    other.write_text(QUICK.read_text())
    path = sweep_file(tmp_path, "missions: [QUICK, m/*.yaml]\naxes:\n  backend.soil: [loam, clay_loam]\n"
                                "  seed: [3, 4]\nwall_limit_s: 60\n")
    sweep = load_sweep(path)
    found = runs(sweep)
    assert len(found) == 8
    assert [(r.label, r.value("backend.soil"), r.seed) for r in found[:4]] == [
        (str(QUICK), "loam", 3), (str(QUICK), "loam", 4), (str(QUICK), "clay_loam", 3), (str(QUICK), "clay_loam", 4)]
    assert found[4].label == "m/other.yaml" and all(r.wall_limit_s == 60 for r in found)
    listed = load_sweep(sweep_file(tmp_path, "missions: [QUICK]\ncombine: list\naxes:\n  seed: [0, 1, 2]\n"
                                             "  wall_limit_s: [60, 60, 1]\n", "list.yaml"))
    assert [(r.seed, r.wall_limit_s) for r in runs(listed)] == [(0, 60.0), (1, 60.0), (2, 1.0)]


def test_run_ids_are_stable_unique_and_safe_in_a_file_name():
    values = (("backend.soil", "clay_loam"), ("seed", 1))
    assert run_id("../landscapes/face45.yaml", values) == "face45__soil=clay_loam__seed=1__" + \
        run_id("../landscapes/face45.yaml", values).rsplit("__", 1)[1]
    assert run_id("../landscapes/face45.yaml", values) == run_id("../landscapes/face45.yaml", values)
    ids = {run_id(label, ((axis, value),)) for label in ("a/x.yaml", "b/x.yaml")
           for axis, value in (("target.angle", 45), ("target.angle", 45.5), ("seed", 45), ("soil", {"k": "a/b"}))}
    assert len(ids) == 8
    for value in ids:
        assert re.fullmatch(r"[A-Za-z0-9._=+-]+", value) and not value.startswith("."), value
    # the digest is part of the format: a changed hash would orphan every sweep's finished runs
    assert run_id("quick.yaml", (("seed", 0),)) == "quick__seed=0__" + hashlib.sha1(
        b'["quick.yaml",[["seed",0]]]').hexdigest()[:8]


def test_values_are_set_at_their_paths_and_files_made_absolute(tmp_path):
    document: dict[str, Any] = {"plugins": {"mpc": "osqp"}, "machine": "../machines/hx300.yaml",
                                "site": {"ground": {"kind": "uneven", "base": {"kind": "heightmap", "file": "g.npy"}}}}
    set_at(document, ("plugins", "mpc", "config", "horizon"), 12)
    set_at(document, ("executive", "max_duration_s"), 20)
    assert document["plugins"]["mpc"] == {"name": "osqp", "config": {"horizon": 12}}
    assert document["executive"] == {"max_duration_s": 20}
    absolute_files(document, tmp_path / "missions")
    assert document["machine"] == str((tmp_path / "machines" / "hx300.yaml").resolve())
    assert document["site"]["ground"]["base"]["file"] == str((tmp_path / "missions" / "g.npy").resolve())
    builtin = {"machine": "hx300"}
    absolute_files(builtin, tmp_path)
    assert builtin == {"machine": "hx300"}


def test_the_sample_sweep_makes_valid_missions_that_repeat_with_earthcut_run(tmp_path):
    sweep = load_sweep(ROOT / "missions" / "sweeps" / "soils.yaml")
    planned = plan(sweep, runs(sweep))
    assert len(planned) == 6 and len({p.run.run_id for p in planned}) == 6
    write_missions(sweep, planned, tmp_path)  # raises on any mistake
    for entry in planned:
        text = (tmp_path / entry.run.run_id / MISSION_FILE).read_text()
        document = yaml.safe_load(text)
        assert document["backend"]["soil"] == entry.run.value("backend.soil")
        assert Path(document["machine"]).is_absolute()
        assert f"--seed {entry.run.seed}" in text.splitlines()[1]


def test_an_axis_into_a_named_machine_sets_its_value_in_the_machine_inlined(tmp_path):
    """``machine.hydraulics.pump_flow_lpm``: the run's mission holds the built-in machine's whole file with that
    one value changed, and loads as a mission with that machine (the pumps' limit is what the MPC is given)."""
    from earthcut.executive.mission import load_mission

    path = sweep_file(tmp_path, "missions: [QUICK]\naxes:\n  machine.hydraulics.pump_flow_lpm: [160]\n")
    sweep = load_sweep(path)
    planned = plan(sweep, runs(sweep))
    write_missions(sweep, planned, tmp_path / "runs")
    (entry,) = planned
    file = tmp_path / "runs" / entry.run.run_id / MISSION_FILE
    machine = yaml.safe_load(file.read_text())["machine"]
    shipped = yaml.safe_load((ROOT / "missions" / "machines" / "hx300.yaml").read_text())
    assert machine["hydraulics"] == {**shipped["hydraulics"], "pump_flow_lpm": 160}
    assert {k: v for k, v in machine.items() if k != "hydraulics"} == \
        {k: v for k, v in shipped.items() if k != "hydraulics"}
    loaded = load_mission(file)
    assert loaded.machine.hydraulics.pump_flow_max == pytest.approx(2 * 160 / 60000)  # two pumps, m^3/s


def test_a_wrong_key_inside_a_named_machine_is_located_at_the_axis(tmp_path):
    path = sweep_file(tmp_path, "missions: [QUICK]\naxes:\n  machine.hydraulics.pump_flw_lpm: [160]\n")
    (message,) = messages_of(path, tmp_path / "out")
    assert message.startswith(f"{path}:{line_of(path, 'pump_flw_lpm')}:3: axes.machine.hydraulics.pump_flw_lpm:")
    assert "did you mean 'pump_flow_lpm'" in message


# ----------------------------------------------------------------------------- results from run folders


def fake_report(status: str, mean: float | None, reason: str = "") -> dict[str, Any]:
    return {"status": status, "reason": reason, "machine_time_s": 100.0, "wall_time_s": 50.0,
            "final_error": None if mean is None else {"mean_abs_m": mean, "p95_abs_m": 2 * mean,
                                                      "max_abs_m": 3 * mean, "within_tolerance_fraction": 0.99},
            "limits": {"max_power_ratio": 0.9, "max_flow_ratio": 1.0},
            "cycles": {"completed": 7, "per_base_location": {"0": {"normal_digging": 5, "tip_grading": 2}}},
            "inspection": {"list": [{"passed": True, "against_truth": {"median_abs_m": 0.004}}]}}


def write_run(folder: Path, report: dict[str, Any] | None, record: dict[str, Any] | None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    if report is not None:
        (folder / REPORT_FILE).write_text(json.dumps(report))
    if record is not None:
        (folder / RECORD_FILE).write_text(json.dumps(record))


SOILS = "missions: [QUICK]\naxes:\n  backend.soil: [loam, clay_loam]\n  seed: [0, 1]\n"


def test_results_csv_and_summary_from_run_folders(tmp_path):
    sweep = load_sweep(sweep_file(tmp_path, SOILS))
    found = runs(sweep)
    out = tmp_path / "out"
    outcomes = [("success", 0.02), ("success", 0.04), ("failure", 0.08), ("timeout", None)]
    for run, (status, mean) in zip(found, outcomes):
        report = fake_report(status, mean) if mean is not None else None
        write_run(out / "runs" / run.run_id, report, {"status": status, "reason": f"why {status}", "wall_s": 61.5,
                                                      "exit_status": 0 if status == "success" else 1})
    rows = [row_of(run, out / "runs" / run.run_id, out) for run in found]
    written = write_results(sweep, rows, out)
    assert {p.name for p in written} == {CSV_FILE, SUMMARY_FILE, "error_by_backend.soil.png", "error_by_seed.png"}
    with open(out / CSV_FILE) as f:
        table = list(csv.DictReader(f))
    assert [r["status"] for r in table] == ["success", "success", "failure", "timeout"]
    assert [r["backend.soil"] for r in table] == ["loam", "loam", "clay_loam", "clay_loam"]
    assert [r["seed"] for r in table] == ["0", "1", "0", "1"]
    assert table[0]["run_id"] == found[0].run_id and table[0]["mission"] == str(QUICK)
    assert float(table[1]["final_mean_abs_m"]) == 0.04 and float(table[1]["final_p95_abs_m"]) == 0.08
    assert table[0]["cycles"] == "7" and table[0]["cycles_grading"] == "2" and table[0]["max_flow_ratio"] == "1"
    assert table[0]["inspection_median_abs_m"] == "0.004" and table[0]["run_wall_s"] == "61.5"
    assert table[3]["final_mean_abs_m"] == "" and table[3]["reason"] == "why timeout"
    assert table[0]["folder"] == f"runs/{found[0].run_id}"
    summary = (out / SUMMARY_FILE).read_text()
    assert "4 runs of 1 mission" in summary and "2 success, 1 failure, 1 timeout" in summary
    # loam: 2 runs, both succeeded, errors 2 and 4 cm: median 3, p95 3.9, spread across the seeds 2 cm
    assert "| `loam` | 2 | 2 | 100 % | 2 | 3.0 | 3.9 | 2.0 |" in summary
    assert "| `clay_loam` | 2 | 0 | 0 % | 1 | 8.0 | 8.0 | — |" in summary
    assert "| `0` | 2 | 1 | 50 % | 2 | 5.0 |" in summary  # by seed: no seed spread column
    assert "![final mean error by backend.soil](error_by_backend.soil.png)" in summary


def test_the_summary_gives_the_figures_the_sweep_names_by_axis(tmp_path):
    text = SOILS + "summary_figures: [inspection_median_abs_m, max_power_ratio]\n"
    sweep = load_sweep(sweep_file(tmp_path, text))
    found = runs(sweep)
    out = tmp_path / "out"
    for run, (power, inspection) in zip(found, [(0.9, 0.004), (1.2, 0.002), (0.5, 0.010), (None, None)]):
        report = fake_report("success", 0.02)
        if power is None:
            report["limits"], report["inspection"] = None, None
        else:
            report["limits"]["max_power_ratio"] = power
            report["inspection"]["list"][0]["against_truth"]["median_abs_m"] = inspection
        write_run(out / "runs" / run.run_id, report, None)
    summary = summary_markdown(sweep, [row_of(run, out / "runs" / run.run_id, out) for run in found])
    assert "| inspection median error [mm]: median / max | peak power / limit: median / max |" in summary
    # loam: 4 and 2 mm (median 3, max 4), power 0.9 and 1.2; clay loam: one run has neither figure
    assert "| `loam` | 2 | 2 | 100 % | 2 | 2.0 | 2.0 | 0.0 | 3.0 / 4.0 | 1.050 / 1.200 |" in summary
    assert "| `clay_loam` | 2 | 2 | 100 % | 2 | 2.0 | 2.0 | 0.0 | 10.0 / 10.0 | 0.500 / 0.500 |" in summary
    assert "| `1` | 2 | 2 | 100 % | 2 | 2.0 | 2.0 | 2.0 / 2.0 | 1.200 / 1.200 |" in summary


def test_a_summary_figure_the_results_do_not_have_is_located(tmp_path):
    path = sweep_file(tmp_path, SOILS + "summary_figures: [inspection_median, max_power_ratio]\n")
    with pytest.raises(ConfigError) as caught:
        load_sweep(path)
    (message,) = [str(m) for m in caught.value.messages]
    assert message.startswith(f"{path}:{line_of(path, 'summary_figures')}:") and "summary_figures[0]" in message
    assert "inspection_median_abs_m" in message  # the figures it could be


def test_a_run_not_run_yet_is_missing_in_the_results(tmp_path):
    sweep = load_sweep(sweep_file(tmp_path, "missions: [QUICK]\n"))
    (run,) = runs(sweep)
    row = row_of(run, tmp_path / "nowhere", tmp_path)
    assert row.status == "missing" and math.isnan(row.error)


# ----------------------------------------------------------------------------- one run under its limit


def job(tmp_path: Path, code: str, limit: float = 30.0) -> Job:
    folder = tmp_path / "run"
    folder.mkdir(exist_ok=True)
    (folder / MISSION_FILE).write_text("name: x\n")
    (folder / "stale.png").write_text("from an earlier attempt")
    return Job("r", str(folder), wall_limit_s=limit, command=(sys.executable, "-c", code))


def test_a_run_that_kills_itself_is_recorded_as_crashed(tmp_path):
    record = execute(job(tmp_path, "import os, signal; print('about to die'); os.kill(os.getpid(), signal.SIGKILL)"))
    assert record["status"] == "crashed" and "killed by SIGKILL" in record["reason"]
    assert "about to die" in record["reason"]  # its last output
    assert json.loads((tmp_path / "run" / RECORD_FILE).read_text())["status"] == "crashed"
    assert not (tmp_path / "run" / "stale.png").exists() and (tmp_path / "run" / MISSION_FILE).exists()


def test_a_run_past_its_wall_clock_limit_is_killed_and_recorded_as_a_timeout(tmp_path):
    start = time.perf_counter()
    record = execute(job(tmp_path, "import time; time.sleep(60)", limit=0.5))
    assert time.perf_counter() - start < 10
    assert record["status"] == "timeout" and "wall-clock limit of 0.5 s" in record["reason"]
    assert not finished(tmp_path / "run")


def test_a_run_with_a_report_takes_its_status(tmp_path):
    code = ("import json, os, sys; json.dump({'status': 'failure', 'reason': 'the tree failed'}, "
            "open('report.json', 'w')); print(os.environ['OMP_NUM_THREADS']); sys.exit(1)")
    record = execute(job(tmp_path, code))
    assert (record["status"], record["reason"], record["exit_status"]) == ("failure", "the tree failed", 1)
    assert (tmp_path / "run" / "run.log").read_text().strip() == "1"  # one BLAS thread
    assert finished(tmp_path / "run")


# ----------------------------------------------------------------------------- the command, resume


def stand_in(job: Job) -> dict[str, Any]:
    """Instead of earthcut run: a report with an error figure from the seed."""
    folder = Path(job.folder)
    (folder / REPORT_FILE).write_text(json.dumps(fake_report("success", 0.01 * (job.seed + 1))))
    record = {"run_id": job.run_id, "status": "success", "reason": "the tree succeeded", "wall_s": 1.0}
    (folder / RECORD_FILE).write_text(json.dumps(record))
    return record


def test_resume_skips_finished_runs_and_runs_the_rest(tmp_path, capsys):
    path = sweep_file(tmp_path, SOILS)
    out = tmp_path / "out"
    sweep = load_sweep(path)
    found = runs(sweep)
    first = InProcessEngine(stand_in)
    assert sweep_command(path, out, engine=first, live=False) == 0
    assert [j.run_id for j in first.submitted] == [r.run_id for r in found]

    # a sweep that was stopped: one run timed out, one was stopped by a signal, one's mission changed since
    folders = [out / "runs" / r.run_id for r in found]
    (folders[1] / RECORD_FILE).write_text(json.dumps({"status": "timeout", "reason": "killed"}))
    (folders[2] / REPORT_FILE).write_text(json.dumps(fake_report("stopped", 0.1, "stopped by SIGTERM")))
    (folders[3] / MISSION_FILE).write_text((folders[3] / MISSION_FILE).read_text() + "# changed\n")
    before = (folders[0] / REPORT_FILE).stat().st_mtime_ns

    assert sweep_command(path, out, engine=InProcessEngine(stand_in), live=False) == 2  # no --resume: refused
    assert "--resume" in capsys.readouterr().err
    again = InProcessEngine(stand_in)
    assert sweep_command(path, out, engine=again, live=False, resume=True) == 0
    assert [j.run_id for j in again.submitted] == [r.run_id for r in found[1:]]
    assert (folders[0] / REPORT_FILE).stat().st_mtime_ns == before
    with open(out / CSV_FILE) as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["success"] * 4
    assert "4 runs (1 already done): 4 success" in capsys.readouterr().out


def test_a_run_the_engine_loses_is_recorded_and_the_sweep_goes_on(tmp_path):
    path = sweep_file(tmp_path, "missions: [QUICK]\naxes:\n  seed: [0, 1, 2]\n")

    def sometimes(job: Job) -> dict[str, Any]:
        if job.seed == 1:
            raise RuntimeError("the node died")
        return stand_in(job)

    assert sweep_command(path, tmp_path / "out", engine=InProcessEngine(sometimes), live=False) == 1
    with open(tmp_path / "out" / CSV_FILE) as f:
        table = list(csv.DictReader(f))
    assert [r["status"] for r in table] == ["success", "lost", "success"]
    assert "RuntimeError: the node died" in table[1]["reason"]


def test_the_summary_goes_into_a_document_as_the_sweeps_block_replaced_each_time(tmp_path, capsys):
    path = sweep_file(tmp_path, SOILS, name="soils.yaml")
    doc = tmp_path / "results.md"
    doc.write_text("# Results\n\nBefore.\n\n## Later section\n\nAfter.\n")
    assert sweep_command(path, tmp_path / "out", engine=InProcessEngine(stand_in), live=False, into=doc) == 0
    first = doc.read_text()
    assert first.startswith("# Results\n\nBefore.\n\n## Later section\n\nAfter.\n")  # appended, nothing lost
    assert first.count("<!-- begin earthcut sweep soils:") == 1 and first.count("<!-- end earthcut sweep soils -->") == 1
    block = first.split("<!-- begin earthcut sweep soils:")[1]
    assert "#### Sweep soils" in block and "##### backend.soil" in block  # under the document's headings
    assert "![" not in block  # the plots stay in the sweep's folder
    assert f"`earthcut sweep {path} --into {doc}`" in block
    assert "| `loam` | 2 | 2 | 100 % | 2 | 1.5 | 1.9 | 1.0 |" in block  # stand-in errors 1 and 2 cm: p95 1.95
    # moved by hand into the middle of the document, then made again from the finished runs: replaced in place
    top, rest = first.split("<!-- begin earthcut sweep soils:")
    moved = top.replace("## Later section", "<!-- begin earthcut sweep soils:" + rest.rstrip("\n") + "\n\n## Later section")
    doc.write_text(moved.replace("| `loam` | 2 | 2 | 100 % |", "| `loam` | 9 | 9 | 100 % |"))
    assert sweep_command(path, tmp_path / "out", engine=InProcessEngine(stand_in), live=False, resume=True,
                         into=doc) == 0
    again = doc.read_text()
    assert again.count("<!-- begin earthcut sweep soils:") == 1 and "| `loam` | 9 |" not in again
    assert again.index("<!-- end earthcut sweep soils -->") < again.index("## Later section")
    assert again.rstrip().endswith("After.")


def test_into_a_document_that_is_not_there_is_refused_before_anything_runs(tmp_path, capsys):
    path = sweep_file(tmp_path, SOILS)
    engine = InProcessEngine(stand_in)
    assert sweep_command(path, tmp_path / "out", engine=engine, live=False, into=tmp_path / "nowhere.md") == 2
    assert not engine.submitted and "--into" in capsys.readouterr().err
