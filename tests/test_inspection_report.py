"""The report's inspection block: figures of the latest reconstruction, the verdict per base location, plots."""

from __future__ import annotations

import numpy as np
from pydantic import TypeAdapter

from earthcut.backends.base import GroundTruth
from earthcut.behaviours.telemetry import MissionLog
from earthcut.executive.inspection_report import InspectionScorer, inspection_section, reconstruction_on
from earthcut.model.frames import Transform
from earthcut.model.grid import GridSpec
from earthcut.model.terrain import TerrainSpec
from earthcut.plugins.inspection.base import Reconstruction

TARGET = TypeAdapter(TerrainSpec).validate_python({"kind": "plane", "height": 0.0})
ROI = np.array([[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]])


def reconstruction(height: float) -> Reconstruction:
    grid = GridSpec.covering((0.8, 2.2), (-0.7, 0.7), 0.05)
    shape = grid.shape
    return Reconstruction(grid, np.full(shape, height), np.full(shape, 1e-6), np.zeros(shape),
                          np.ones(shape, dtype=np.int64), [Transform(np.eye(3), np.zeros(3))], {"total_s": 1.5})


class Truth:
    """A backend whose true ground is level at ``height``."""

    def __init__(self, height: float):
        self.height = height

    def ground_truth(self) -> GroundTruth:
        grid = GridSpec.covering((0.0, 3.0), (-1.0, 1.0), 0.1)
        return GroundTruth(0.0, grid, np.full(grid.shape, self.height), None, 0.0)  # type: ignore[arg-type]


def judged(log: MissionLog, base: int, height: float, passed: bool) -> None:
    log.base_index = base
    record = log.begin_inspection(10.0 * base)
    record.status, record.pairs, record.passed = "success", 12, passed
    record.stats = {"mean_abs": height, "coverage": 1.0, "area_m2": 1.0}
    record.reconstruction, record.roi = reconstruction(height), ROI


def test_the_block_scores_each_reconstruction_on_the_truth_of_its_time(tmp_path):
    log = MissionLog()
    backend = Truth(0.03)
    scorer = InspectionScorer(backend, log)  # type: ignore[arg-type]
    judged(log, 0, 0.034, passed=True)
    scorer(1, 10.0)
    backend.height = 0.0  # the ground changes later (digging): the first score stands
    skipped = log.begin_inspection(20.0)
    skipped.status, skipped.passed = "skipped", True
    scorer(2, 20.0)
    block = inspection_section(log, scorer, TARGET, tmp_path)
    assert block["count"] == 2 and block["reconstructed"] == 1 and block["passed"] is True
    assert abs(block["median_abs_m"] - 0.004) < 1e-9  # |0.034 - 0.030|, not the later ground
    assert block["mean_abs_m"] == 0.034 and block["compute_s"] == 1.5
    assert (tmp_path / block["list"][0]["plots"][0]).is_file()


def test_a_failed_last_inspection_leaves_the_mission_not_passed(tmp_path):
    log = MissionLog()
    judged(log, 0, 0.02, passed=True)
    failed = log.begin_inspection(30.0)  # the same base location inspected again, and the plugin failed
    failed.status, failed.code, failed.reason = "failure", 741, "ValueError: no pairs"
    block = inspection_section(log, None, TARGET, tmp_path)
    assert block["passed"] is False and block["list"][-1]["code"] == 741
    assert block["mean_abs_m"] == 0.02  # the figures are the latest that were judged


def test_reconstruction_on_the_report_grid_is_the_mean_of_its_cells():
    log = MissionLog()
    judged(log, 0, 0.25, passed=False)
    grid = GridSpec.covering((0.0, 3.0), (-1.0, 1.0), 0.1)
    on_grid = reconstruction_on(grid, log)
    xs, ys = grid.centres()
    inside = (xs > 0.85) & (xs < 2.15) & (np.abs(ys) < 0.65)
    assert np.allclose(on_grid[inside], 0.25) and np.isnan(on_grid[(xs > 2.5)]).all()
