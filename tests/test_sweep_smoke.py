"""The smoke benchmark on a local Ray, killed midway with SIGKILL and resumed; and a sweep with a broken run.

``missions/benchmarks/smoke.yaml`` (two short missions; here with its first seed alone: 2 runs) is started as
its own process, as a user starts it. Once its first run has finished and before the last has started,
the driver is killed with SIGKILL — no handler runs, nothing is flushed, and its local Ray goes
with it. ``earthcut sweep --resume`` then runs only what was left: the runs finished before the
kill keep their folders untouched, and the sweep ends with every run a success.

The second test is docs/sweeps.md's tiny sweep with a fourth run whose MPC plugin raises (a
third-party plugin, ``tests/data/broken_plugin``, installed by ``PYTHONPATH``), run twice into two
folders: the broken run is recorded with its reason while the others end as they do without
it, and the two ``results.csv`` agree in every column but the wall times.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import pytest

from earthcut.executive.sweep.results import CSV_FILE, SUMMARY_FILE
from earthcut.executive.sweep.runner import RECORD_FILE, REPORT_FILE, finished, read_json

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "missions" / "benchmarks" / "smoke.yaml"
QUICK = ROOT / "missions" / "quick.yaml"
BROKEN_PLUGIN = Path(__file__).resolve().parent / "data" / "broken_plugin"
WALL_COLUMNS = {"wall_time_s", "run_wall_s"}

pytestmark = [pytest.mark.slow(wall_s=200)]  # the smoke benchmark killed and resumed, a tiny sweep twice


def start_sweep(sweep: Path, out: Path, *extra: str, plugins: Path | None = None, workers: int = 2) -> subprocess.Popen:
    """``earthcut sweep`` in its own process (PYTHONPATH gets ``plugins``, as installing a package would)."""
    env = dict(os.environ)
    if plugins is not None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(plugins), env.get("PYTHONPATH", "")) if p)
    return subprocess.Popen([sys.executable, "-m", "earthcut.executive.cli", "sweep", str(sweep), "--out", str(out),
                             "--workers", str(workers), *extra], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)


def records(out: Path) -> dict[str, dict]:
    """run id -> its sweep.json, for the runs that have one."""
    found = {}
    for path in sorted((out / "runs").glob(f"*/{RECORD_FILE}")):
        record = read_json(path)
        if record is not None:
            found[path.parent.name] = record
    return found


def run_processes_of(out: Path) -> list[int]:
    """Pids of live processes whose command line names ``out`` (the sweep's runs and workers)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            command = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
            state = next(line for line in (proc / "status").read_text().splitlines() if line.startswith("State:"))
        except (OSError, StopIteration):
            continue
        if str(out) in command and "zombie" not in state:
            pids.append(int(proc.name))
    return pids


def table_of(out: Path) -> list[dict[str, str]]:
    with open(out / CSV_FILE) as f:
        return list(csv.DictReader(f))


def smoke_one_seed(folder: Path) -> Path:
    """The smoke benchmark with seed 0 alone (2 runs, its two missions), written into ``folder``: half the runs of the
    shipped file, which is all a kill midway and a resume need (one run done before the kill, one killed)."""
    text = SMOKE.read_text().replace("seed: [0, 1]", "seed: [0]")
    for mission in ("short/level_patch.yaml", "short/level_patch_inspected.yaml"):
        text = text.replace(f"  - {mission}\n", f"  - {SMOKE.parent / mission}\n")
    assert "seed: [0]" in text and str(SMOKE.parent) in text, "the smoke benchmark's file changed: update this"
    path = folder / "smoke.yaml"
    path.write_text(text)
    return path


def test_the_smoke_benchmark_killed_midway_resumes_and_runs_only_what_was_left(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "smoke"
    sweep = smoke_one_seed(tmp_path)
    driver = start_sweep(sweep, out, workers=1)  # one run at a time: the least run twice (the one killed)
    deadline = time.monotonic() + 600
    try:
        while not any(r["status"] == "success" for r in records(out).values()):
            assert driver.poll() is None, driver.stdout.read().decode()
            assert time.monotonic() < deadline, "no run finished within 10 min"
            time.sleep(0.2)
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=30)
    finally:
        if driver.poll() is None:
            driver.kill()
    killed_at = time.time()
    # the killed sweep's runs went with it (each run is told to stop when its worker dies)
    deadline = time.monotonic() + 60
    while run_processes_of(out):
        assert time.monotonic() < deadline, f"left running after the kill: {run_processes_of(out)}"
        time.sleep(0.5)
    run_ids = sorted(p.name for p in (out / "runs").iterdir())
    done_before = [run for run in run_ids if finished(out / "runs" / run)]  # ended by themselves before the kill
    assert len(run_ids) == 2 and len(done_before) == 1  # midway: one finished, one not
    kept = {run: (out / "runs" / run / REPORT_FILE).stat().st_mtime_ns for run in done_before}
    recorded = records(out)

    resumed = start_sweep(sweep, out, "--resume", workers=1)
    output = resumed.communicate(timeout=900)[0].decode()
    assert resumed.returncode == 0, output
    assert f"2 runs ({len(done_before)} already done): 2 success" in output
    after = records(out)
    for run in done_before:  # not run again: the same report file (and record, where the sweep wrote one)
        assert (out / "runs" / run / REPORT_FILE).stat().st_mtime_ns == kept[run]
        assert run not in recorded or after[run] == recorded[run]
    for run in set(run_ids) - set(done_before):  # run (again) by the resumed sweep, after the kill
        started = datetime.fromisoformat(after[run]["started_at"]).timestamp()
        assert started >= killed_at - 1.0, (run, after[run]["started_at"])  # whole seconds
    table = table_of(out)
    assert sorted(r["run_id"] for r in table) == run_ids
    assert all(r["status"] == "success" for r in table)
    for row in table:  # each run left its mission within tolerance on the simulator's true terrain
        assert float(row["final_mean_abs_m"]) <= 0.10 and float(row["final_within"]) >= 0.95, row
    inspected = [r for r in table if "inspected" in r["mission"]]
    assert len(inspected) == 1 and all(r["inspections_passed"] == "1" for r in inspected)
    assert "2 success" in (out / SUMMARY_FILE).read_text()


TINY_WITH_A_BROKEN_RUN = f"""\
name: tiny
missions: [{QUICK}]
combine: list
axes:
  seed: [0, 1, 2, 3]
  wall_limit_s: [300, 300, 1, 300]
  plugins.mpc: [osqp, osqp, osqp, broken]
max_duration_s: 10
run_log: false
"""


def test_a_sweep_with_a_broken_run_finishes_the_others_and_repeats_to_the_same_results(tmp_path):
    """quick.yaml for 10 s of machine time: two runs that end stopped by that limit, one killed by its
    1 s wall-clock limit, one whose MPC plugin raises. Run twice: ~70 s on two cores."""
    pytest.importorskip("ray")
    sweep = tmp_path / "tiny.yaml"
    sweep.write_text(TINY_WITH_A_BROKEN_RUN)
    tables = []
    for name in ("first", "second"):
        driver = start_sweep(sweep, tmp_path / name, plugins=BROKEN_PLUGIN)
        output = driver.communicate(timeout=600)[0].decode()
        assert driver.returncode == 1, output  # every run recorded, not every one a success
        tables.append(table_of(tmp_path / name))
    first, second = tables
    assert [r["plugins.mpc"] for r in first] == ["osqp", "osqp", "osqp", "broken"]
    for row in first[:2]:
        assert row["status"] == "stopped" and "after 10 s of machine time" in row["reason"], row
        assert float(row["machine_time_s"]) == pytest.approx(10, abs=0.2)
    assert first[2]["status"] == "timeout" and "wall-clock limit of 1 s" in first[2]["reason"]
    broken = first[3]
    assert broken["status"] == "stopped", broken
    assert "fault 750 from mpc:broken" in broken["reason"] and "deliberately broken" in broken["reason"]
    report = json.loads((tmp_path / "first" / broken["folder"] / REPORT_FILE).read_text())
    assert any(f["code"] == 750 for f in report["faults"])
    # the same sweep again: the same table but for the wall times
    for a, b in zip(first, second):
        assert {k: v for k, v in a.items() if k not in WALL_COLUMNS} == \
            {k: v for k, v in b.items() if k not in WALL_COLUMNS}
