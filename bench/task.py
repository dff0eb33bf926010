"""The whole task end to end: missions/quick.yaml in simulation with the real plugins in the loop.

Figures, from one run of the mission (``--quick``: the same mission, stopped after 120 s
of machine time):

* ``task.quick_rtf`` — machine time over wall time of the run, default sensors (both
  LiDARs, map updated at 5 Hz as in the paper); ``task.quick_status_ok`` 1 when the
  mission succeeded;
* ``task.tick_p99_ms``, ``task.tick_median_ms`` — wall time of the executive's own work in
  one tick (the tree: state estimate, map update, MPC step, checks), without the
  simulator's physics;
* ``task.cut_rmse_m`` — RMS distance of the true bucket tip from the cut's reference, over
  every cut tick; ``task.phase_rmse_max_m`` the worst RMS of any single phase;
  ``task.rmse_<phase>_m`` per phase;
* ``task.dump_offset_m`` — distance of the dumped soil's centroid from where the loads were aimed (the
  centroid of the landing points the planner chose in the dump area, weighted by each load);
* ``task.final_mean_abs_m``, ``task.final_within`` — the ROI against the target on the
  simulator's true terrain; ``task.max_power_ratio``, ``task.max_flow_ratio`` the
  demanded power and flow against the machine's limits; ``task.cycles``.
"""

from __future__ import annotations

import contextlib
import io
import json
import tempfile
from pathlib import Path

import earthcut.missions
from earthcut.executive.run import run_mission

MISSIONS_DIR = Path(earthcut.missions.__file__).parent


def run(quick: bool = False) -> dict[str, float]:
    mission = MISSIONS_DIR / "quick.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        path = mission
        if quick:
            text = mission.read_text().replace("max_duration_s: 900", "max_duration_s: 120")
            path = Path(tmp) / "quick.yaml"
            path.write_text(text)
        out = Path(tmp) / "run"
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            run_mission(path, out=out, handle_signals=False, progress_display=False)
        report = json.loads((out / "report.json").read_text())
    figures: dict[str, float] = {
        "task.quick_rtf": report["timing"]["real_time_factor"],
        "task.quick_status_ok": float(report["status"] == "success"),
        "task.tick_p99_ms": report["timing"]["tick_ms_p99"],
        "task.tick_median_ms": report["timing"]["tick_ms_median"],
        "task.machine_time_s": report["machine_time_s"],
        "task.cycles": float(report["cycles"]["completed"]),
    }
    tracking = report.get("tracking") or {}
    figures["task.cut_rmse_m"] = tracking.get("cut_rmse_m")
    figures["task.phase_rmse_max_m"] = tracking.get("phase_rmse_max_m")
    for phase, value in (tracking.get("per_phase_rmse_m") or {}).items():
        figures[f"task.rmse_{phase}_m"] = value
    dump = report.get("dump") or {}
    figures["task.dump_offset_m"] = dump.get("offset_m")
    final = report.get("final_error") or {}
    figures["task.final_mean_abs_m"] = final.get("mean_abs_m")
    figures["task.final_within"] = final.get("within_tolerance_fraction")
    limits = report.get("limits") or {}
    figures["task.max_power_ratio"] = limits.get("max_power_ratio")
    figures["task.max_flow_ratio"] = limits.get("max_flow_ratio")
    return {k: (float("nan") if v is None else float(v)) for k, v in figures.items()}
