"""Whole missions across landscapes, faces and soils: ``missions/landscapes/*.yaml`` run end to end.

Each mission runs in a fresh subprocess (``earthcut run FILE --out DIR``, one at a time, so
one mission's PyBullet client, caches and worker threads never touch the next one's) and its
``report.json`` gives the figures, judged against the slope issue's goal on the simulator's
true terrain over the ROI (:data:`GOALS`): ``final_error.mean_abs_m`` <= 0.03,
``final_error.p95_abs_m`` <= 0.06, ``within_tolerance_fraction`` >= 0.98 and the demanded
power and flow at most 1.01 of the machine's limits.

Figures, per mission ``NAME`` (the file's stem), as ``missions.NAME.<figure>``:

* ``status_ok`` (1 when the mission succeeded), ``machine_time_s``, ``wall_time_s``;
* ``cycles`` (completed dig cycles), ``cycles_normal``, ``cycles_grading``;
* ``final_mean_abs_m``, ``final_p95_abs_m``, ``final_max_abs_m``, ``final_within`` (share of
  the ROI's cells within ``tolerances.final``);
* ``max_power_ratio``, ``max_flow_ratio``;
* ``inspection_median_abs_m`` (the worst of the inspections' median |reconstruction - truth|;
  NaN when the mission did not inspect), ``inspections``, ``inspections_passed``;
* ``goal_met`` (1 when every figure of :data:`GOALS` is met).

``earthcut bench missions`` runs every mission (``--quick``: :data:`QUICK`, the smallest);
``python -m earthcut.bench.missions [MISSION or GLOB ...] [--quick] [--markdown] [--out DIR]``
does the same for the given missions and prints the figures, or with ``--markdown`` the table
of docs/results.md with a goal column; ``--reports DIR`` makes the table from the runs
already in DIR (``DIR/NAME/report.json``) without running anything.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from datetime import date
from pathlib import Path
from typing import Any

import yaml

import earthcut.missions

MISSIONS_DIR = Path(earthcut.missions.__file__).parent
LANDSCAPES = MISSIONS_DIR / "landscapes"
QUICK = ("flat",)
#: ``earthcut bench`` without names leaves this out (about 25 minutes of simulation): name it to run it
ON_REQUEST = True
"""The short subset (``--quick``, and CI's end-to-end test): the mission that runs shortest."""

# (figure, comparison, goal): the slope issue's "done when" on the true terrain
GOALS: tuple[tuple[str, str, float], ...] = (
    ("final_mean_abs_m", "<=", 0.03),
    ("final_p95_abs_m", "<=", 0.06),
    ("final_within", ">=", 0.98),
    ("max_power_ratio", "<=", 1.01),
    ("max_flow_ratio", "<=", 1.01),
)
GOAL_LABELS = {"final_mean_abs_m": "mean", "final_p95_abs_m": "p95", "final_within": "within",
               "max_power_ratio": "power", "max_flow_ratio": "flow"}
RUN_TIMEOUT_S = 3600.0


def mission_files(patterns: Iterable[str] = (), quick: bool = False) -> list[Path]:
    """The missions to run: files, globs or names of ``missions/landscapes/NAME.yaml``; none: all of them."""
    patterns = list(patterns)
    if not patterns:
        patterns = [str(LANDSCAPES / f"{name}.yaml") for name in QUICK] if quick else [str(LANDSCAPES / "*.yaml")]
    files: list[Path] = []
    for pattern in patterns:
        candidates = [pattern]
        if not pattern.endswith((".yaml", ".yml")) and os.sep not in pattern and "/" not in pattern:
            candidates.append(str(LANDSCAPES / f"{pattern}.yaml"))
        found: list[str] = []
        for candidate in candidates:
            found = sorted(glob.glob(candidate))
            if found:
                break
        if not found:
            raise FileNotFoundError(f"no mission matches {pattern!r}")
        files.extend(Path(f).resolve() for f in found if Path(f).resolve() not in files)
    return files


def run_one(mission: Path, out: Path, seed: int = 0, timeout_s: float = RUN_TIMEOUT_S) -> dict[str, Any]:
    """``earthcut run MISSION --out OUT --seed SEED`` in a fresh process; its report (or why there is none)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "earthcut.executive.cli", "run", str(mission), "--out", str(out),
               "--seed", str(seed)]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    start = time.perf_counter()
    log_path = out.parent / f"{out.name}.log"
    with open(log_path, "w") as log:
        try:
            rc = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, env=env, timeout=timeout_s).returncode
        except subprocess.TimeoutExpired:
            rc = None
    wall = time.perf_counter() - start
    report_path = out / "report.json"
    if report_path.exists():
        report = json.loads(report_path.read_text())
    else:
        tail = log_path.read_text()[-600:] if log_path.exists() else ""
        report = {"status": "no_report", "reason": f"exit status {rc}" if rc is not None
                  else f"killed after {timeout_s:.0f} s", "log_tail": tail}
    report["_exit_status"] = rc
    report["_process_wall_s"] = wall
    report["_out"] = str(out)
    return report


def _number(value: Any) -> float:
    return float("nan") if value is None else float(value)


def figures_of(report: dict[str, Any]) -> dict[str, float]:
    """The figures of one mission's report (see the module docstring)."""
    final = report.get("final_error") or {}
    limits = report.get("limits") or {}
    cycles = report.get("cycles") or {}
    kinds: dict[str, int] = {}
    for entry in (cycles.get("per_base_location") or {}).values():
        for kind, count in entry.items():
            kinds[kind] = kinds.get(kind, 0) + int(count)
    inspection = report.get("inspection") or {}
    inspections = inspection.get("list") or []
    medians = [((i.get("against_truth") or {}).get("median_abs_m")) for i in inspections]
    medians = [m for m in medians if m is not None]
    figures = {
        "status_ok": float(report.get("status") == "success"),
        "machine_time_s": _number(report.get("machine_time_s")),
        "wall_time_s": _number(report.get("wall_time_s", report.get("_process_wall_s"))),
        "cycles": _number(cycles.get("completed")),
        "cycles_normal": float(kinds.get("normal_digging", 0)),
        "cycles_grading": float(kinds.get("tip_grading", 0)),
        "final_mean_abs_m": _number(final.get("mean_abs_m")),
        "final_p95_abs_m": _number(final.get("p95_abs_m")),
        "final_max_abs_m": _number(final.get("max_abs_m")),
        "final_within": _number(final.get("within_tolerance_fraction")),
        "max_power_ratio": _number(limits.get("max_power_ratio")),
        "max_flow_ratio": _number(limits.get("max_flow_ratio")),
        "inspection_median_abs_m": max(medians) if medians else float("nan"),
        "inspections": float(len(inspections)),
        "inspections_passed": float(sum(1 for i in inspections if i.get("passed"))),
    }
    figures["goal_met"] = float(not missed(figures))
    return figures


def missed(figures: dict[str, float]) -> list[str]:
    """The goal figures a mission missed (a figure that is missing counts as missed)."""
    out = []
    for key, op, goal in GOALS:
        value = figures.get(key, float("nan"))
        ok = math.isfinite(value) and (value <= goal if op == "<=" else value >= goal)
        if not ok:
            out.append(key)
    return out


def describe(mission: Path) -> dict[str, str]:
    """What the table says about a mission: its name, one line and soil preset (from the file)."""
    data = yaml.safe_load(mission.read_text()) or {}
    backend = data.get("backend") or {}
    soil = backend.get("soil", "loam") if isinstance(backend, dict) else "loam"
    return {"name": str(data.get("name", mission.stem)), "description": str(data.get("description", "")),
            "soil": soil if isinstance(soil, str) else "custom"}


def run_missions(missions: Sequence[Path], out_dir: Path | None = None, seed: int = 0, progress: bool = True,
                 reuse: bool = False) -> list[tuple[Path, dict[str, Any]]]:
    """Run the missions one after another (each in its own process); ``reuse``: read ``out_dir/NAME``'s report."""
    results = []
    with tempfile.TemporaryDirectory(prefix="earthcut-missions-") as tmp:
        base = Path(out_dir) if out_dir is not None else Path(tmp)
        for index, mission in enumerate(missions, 1):
            out = base / mission.stem
            if reuse:
                path = out / "report.json"
                report = json.loads(path.read_text()) if path.exists() else {"status": "no_report",
                                                                               "reason": f"no {path}"}
            else:
                if progress:
                    print(f"missions: {index}/{len(missions)} {mission.stem} ...", file=sys.stderr, flush=True)
                report = run_one(mission, out, seed=seed)
            if progress:
                f = figures_of(report)
                print(f"missions: {mission.stem}: {report.get('status')}, {f['machine_time_s']:.0f} s machine / "
                      f"{f['wall_time_s']:.0f} s wall, mean {f['final_mean_abs_m'] * 100:.1f} cm, "
                      f"p95 {f['final_p95_abs_m'] * 100:.1f} cm, within {f['final_within'] * 100:.1f} %",
                      file=sys.stderr, flush=True)
            results.append((mission, report))
    return results


def run(quick: bool = False) -> dict[str, float]:
    """``earthcut bench missions``: every mission under missions/landscapes/ (``quick``: :data:`QUICK`)."""
    figures: dict[str, float] = {}
    for mission, report in run_missions(mission_files(quick=quick)):
        for key, value in figures_of(report).items():
            figures[f"missions.{mission.stem}.{key}"] = value
    return figures


def _cm(value: float, digits: int = 1) -> str:
    return "—" if not math.isfinite(value) else f"{value * 100:.{digits}f}"


def markdown(results: Sequence[tuple[Path, dict[str, Any]]]) -> str:
    """The table for docs/results.md: one row per mission, the goal column saying which figures missed."""
    lines = ["| mission | landscape | soil | status | machine / wall | cycles (normal + grading) | "
             "final error: mean / p95 / max [cm] | within 10 cm | power / flow of limit | "
             "inspection median vs truth | goal |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for mission, report in results:
        info = describe(mission)
        f = figures_of(report)
        status = str(report.get("status"))
        if status != "success":
            feedback = str((report.get("stopped_at") or {}).get("feedback", ""))
            code = re.search(r"\[(\d+) (\w+)\]", feedback)
            status = f"{status} ({code.group(1)} {code.group(2)})" if code else f"{status}: {report.get('reason', '')}"
        misses = missed(f)
        goal = "met" if not misses else "missed " + ", ".join(GOAL_LABELS[k] for k in misses)
        inspection = "—" if not f["inspections"] else (
            f"{f['inspection_median_abs_m'] * 1000:.1f} mm ({f['inspections_passed']:.0f}/{f['inspections']:.0f} "
            f"passed)")
        within = "—" if not math.isfinite(f["final_within"]) else f"{f['final_within'] * 100:.1f} %"
        limits = ("—" if not math.isfinite(f["max_power_ratio"])
                  else f"{f['max_power_ratio']:.2f} / {f['max_flow_ratio']:.2f}")
        times = ("—" if not math.isfinite(f["machine_time_s"])
                 else f"{f['machine_time_s']:.0f} s / {f['wall_time_s']:.0f} s")
        cycles = ("—" if not math.isfinite(f["cycles"])
                  else f"{f['cycles']:.0f} ({f['cycles_normal']:.0f} + {f['cycles_grading']:.0f})")
        lines.append(f"| `{mission.stem}` | {info['description']} | `{info['soil']}` | {status} | {times} | "
                     f"{cycles} | {_cm(f['final_mean_abs_m'])} / {_cm(f['final_p95_abs_m'])} / "
                     f"{_cm(f['final_max_abs_m'])} | {within} | {limits} | {inspection} | {goal} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m earthcut.bench.missions", description=__doc__.split("\n")[0])
    parser.add_argument("missions", nargs="*", metavar="MISSION",
                        help="mission files, globs or names under missions/landscapes/ (default: all of them)")
    parser.add_argument("--quick", action="store_true", help=f"only the short subset ({', '.join(QUICK)})")
    parser.add_argument("--markdown", action="store_true", help="print the docs/results.md table")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("--out", metavar="DIR", help="keep each run in DIR/NAME (default: a temporary folder)")
    parser.add_argument("--reports", metavar="DIR", help="make the table from DIR/NAME/report.json; run nothing")
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="the simulator's seed (default 0)")
    args = parser.parse_args(argv)
    missions = mission_files(args.missions, quick=args.quick)
    if args.reports:
        results = run_missions(missions, Path(args.reports), progress=False, reuse=True)
    else:
        results = run_missions(missions, Path(args.out) if args.out else None, seed=args.seed)
    if args.markdown:
        started = sorted({str(r.get("started_at", ""))[:10] for _, r in results if r.get("started_at")})
        seeds = sorted({str(r.get("seed", args.seed)) for _, r in results})
        print(f"Run {', '.join(started) or date.today().isoformat()}, seed {', '.join(seeds)}.\n")
        print(markdown(results))
    else:
        figures = {f"missions.{m.stem}.{k}": v for m, r in results for k, v in figures_of(r).items()}
        if args.json:
            print(json.dumps(figures))
        else:
            for key, value in figures.items():
                print(f"{key}\t{value:.6g}")
    return 0 if all(r.get("status") != "no_report" for _, r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
