"""End to end: missions/faults/bedrock.yaml — the quick mission over bedrock 0.35 m under the ground.

The uphill part of the ROI cannot be cut to the target. Judged on the simulator (its own
bedrock and true terrain, which the executive never reads): the run ends by itself,
cleanly, without a traceback; the spots where cuts stalled lie on the real rock; the
area the report leaves above the target is the area where the rock really stands above
it; and everywhere else the ground was cut to the target within tolerance.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from earthcut.executive.cli import main
from earthcut.executive.grids import read_grids
from earthcut.executive.mission import load_mission
from earthcut.model.terrain import heights

MISSION = Path(__file__).resolve().parents[1] / "missions" / "faults" / "bedrock.yaml"
BEDROCK_DEPTH = 0.35  # as the mission's backend section says

pytestmark = pytest.mark.slow(wall_s=130)


@pytest.fixture(scope="module")
def bedrock(tmp_path_factory):
    out = tmp_path_factory.mktemp("bedrock") / "run"
    status = main(["run", str(MISSION), "--out", str(out), "--no-log"])
    return status, json.loads((out / "report.json").read_text()), out


def test_the_bedrock_mission_ends_by_itself_with_the_hard_ground_reported(bedrock):
    status, report, _ = bedrock
    assert report["status"] in ("success", "failure"), (report["reason"], report["stopped_at"])
    assert report["error"] is None and status in (0, 1)
    hard = report["hard_ground"]
    assert hard is not None and hard["spots"]
    assert hard["undiggable_area_m2"] > 0.0


def test_each_stall_is_on_the_real_rock(bedrock):
    _, report, _ = bedrock
    mission = load_mission(MISSION)
    for spot in report["hard_ground"]["spots"]:
        rock = float(heights(mission.spec.site.ground, spot["x"], spot["y"])) - BEDROCK_DEPTH
        assert abs(spot["z"] - rock) <= 0.08, spot  # the edge stopped on the rock, not in soil above it


def test_the_area_left_is_where_the_rock_stands_above_the_target_and_the_rest_is_cut(bedrock):
    _, report, out = bedrock
    mission = load_mission(MISSION)
    grids = read_grids(out)
    roi, target, truth = grids["roi_mask"].astype(bool), grids["target"], grids["true_terrain"]
    x, y = grids["grid"].centres()
    dx = grids["grid"].cell
    rock = heights(mission.spec.site.ground, x, y) - BEDROCK_DEPTH
    tolerance = mission.spec.tolerances.final
    really_left = roi & (rock > target + tolerance)
    reported = report["hard_ground"]["undiggable_area_m2"]
    true_area = float(really_left.sum() * dx * dx)
    assert abs(reported - true_area) <= 0.5 * max(true_area, 0.5), (reported, true_area)
    diggable = roi & (rock < target - 0.05)  # rock well below the target: the bucket could cut these cells
    error = np.abs(truth[diggable] - target[diggable])
    assert error.mean() <= 0.10 and np.mean(error <= tolerance) >= 0.9
