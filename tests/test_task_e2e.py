"""End to end: `earthcut run missions/quick.yaml` in simulation with the real plugins, judged on the sim's truth.

Slow (minutes): the whole mission, then two short runs for determinism and two on a machine with
smaller pumps, with the unconstrained tracker and with the MPC. The checks use what the simulator says (its true terrain, the
pressures it measured) and recompute the report's figures from grids.npz.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from earthcut.executive import evaluation
from earthcut.executive.grids import read_grids
from earthcut.executive.run import run_mission

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
WALL_FIELDS = {"wall_time_s", "started_at", "timing", "behaviours", "duration", "files", "checkpoint"}

pytestmark = [pytest.mark.slow(wall_s=250)]  # the quick mission, two short runs, two on weak pumps


def _run(tmp_path: Path, name: str, replace: dict[str, str] | None = None, seed: int = 0) -> dict:
    text = (MISSIONS / "quick.yaml").read_text()
    for old, new in (replace or {}).items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    out = tmp_path / name
    run_mission(path, out=out, seed=seed, handle_signals=False, progress_display=False)
    report = json.loads((out / "report.json").read_text())
    report["_out"] = str(out)
    return report


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> dict:
    """missions/quick.yaml as shipped, seed 0: its report, ``_out`` its folder."""
    return _run(tmp_path_factory.mktemp("quick"), "quick")


def test_quick_mission_succeeds_within_tolerance_on_the_true_terrain(quick):
    assert quick["status"] == "success", (quick["reason"], quick["stopped_at"])
    final = quick["final_error"]
    assert final["source"] == "true_terrain"
    assert final["mean_abs_m"] <= 0.10
    assert quick["cycles"]["completed"] >= 1
    assert quick["limits"]["max_power_ratio"] <= 1.01 and quick["limits"]["max_flow_ratio"] <= 1.01
    assert quick["hard_ground"] is None  # no bedrock in this mission: no cut may take soil for rock


def test_the_inspection_sees_the_ground_to_a_centimetre_and_passes(quick):
    inspection = quick["inspection"]
    assert inspection is not None and inspection["passed"] is True
    first = inspection["list"][0]
    assert first["pairs"] == 12
    # the reconstruction against the simulator's true terrain under it, at the time it was made
    truth = first["against_truth"]
    assert truth["median_abs_m"] <= 0.01 and truth["coverage"] >= 0.9
    # and independently of the report's own scoring: the reconstruction written to grids.npz (on the
    # report's 10 cm grid) against the true terrain there, over the ROI
    grids = read_grids(Path(quick["_out"]) / "grids.npz")
    seen = grids["roi_mask"] & np.isfinite(grids["reconstruction"])
    assert seen.sum() >= 0.9 * grids["roi_mask"].sum()
    error = np.abs(grids["reconstruction"][seen] - grids["true_terrain"][seen])
    assert np.median(error) <= 0.015
    assert (Path(quick["_out"]) / first["plots"][0]).exists()


def test_grids_agree_with_the_report(quick):
    grids = read_grids(Path(quick["_out"]) / "grids.npz")
    recomputed = evaluation.final_error(grids["true_terrain"], grids["target"], grids["roi_mask"], 0.10,
                                        "true_terrain")
    assert recomputed == quick["final_error"]
    assert grids["roi_mask"].sum() == quick["final_error"]["cells"]
    # the ground really changed where the mission dug: less soil above the target than at the start
    mask = grids["roi_mask"]
    before = np.clip(grids["initial"] - grids["target"], 0, None)[mask].sum()
    after = np.clip(grids["true_terrain"] - grids["target"], 0, None)[mask].sum()
    assert after < 0.5 * before


def test_same_seed_same_report(tmp_path):
    short = {"max_duration_s: 900": "max_duration_s: 22"}  # the survey, the first plan and the cut begun
    first, second = _run(tmp_path, "a", short), _run(tmp_path, "b", short)
    for report in (first, second):
        for name in WALL_FIELDS | {"_out", "mission_file", "error"}:
            report.pop(name, None)
        for cycle in report["cycles"]["list"]:
            cycle.pop("plan_ms")
            for phase in cycle["phases"]:
                phase.pop("max_mpc_ms")
    assert first == second


def test_without_constraints_the_tracker_asks_more_than_the_pump_gives_and_with_them_it_does_not(tmp_path):
    """The paper's ablation (Fig. 10c) on the mission: a machine whose pumps give 160 L/min each, not 250, so
    the planner's references (timed with the cylinders' reference speeds, which the pumps no longer cover
    together) ask for more oil than there is. The first 40 s of the quick mission (its survey and first cycle)
    with the constraint-free tracker and with the MPC, judged on the simulator's own valve openings (the report's
    limit ratios)."""
    machine = (MISSIONS / "machines" / "hx300.yaml").read_text()
    assert "pump_flow_lpm: 250" in machine
    (tmp_path / "weak.yaml").write_text(machine.replace("pump_flow_lpm: 250", "pump_flow_lpm: 160"))
    weak = {"machine: hx300": f"machine: {tmp_path / 'weak.yaml'}", "max_duration_s: 900": "max_duration_s: 40"}
    free = _run(tmp_path, "unconstrained", {**weak, "mpc: osqp": "mpc: unconstrained"})
    assert max(free["limits"]["max_flow_ratio"], free["limits"]["max_power_ratio"]) > 1.05
    kept = _run(tmp_path, "constrained", weak)
    assert kept["limits"]["max_flow_ratio"] <= 1.01 and kept["limits"]["max_power_ratio"] <= 1.01
