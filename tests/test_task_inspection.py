"""The inspection branch of the default tree against the scripted world (tests/task_world.py).

The mission is missions/quick.yaml (with a shorter sweep); the inspection plugin is
scripted to reconstruct the soil the world really has left, and the map can be made
blind to some of it — the case the inspection exists for: the LiDAR map says done, the
inspection finds soil left, its reconstruction is fused into the map and the tree digs
again where it shows the error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.executive.mission import load_mission
from task_world import KinematicBackend, SoilLevel, run_scripted


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    """missions/quick.yaml (which inspects) with a shorter sweep: 40 deg, 6 pairs."""
    text = open("missions/quick.yaml").read()
    for old, new in (("swing_range: 60", "swing_range: 40"), ("stereo_pairs: 12", "stereo_pairs: 6")):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path_factory.mktemp("mission") / "quick_inspect.yaml"
    path.write_text(text)
    return load_mission(path)


def run(mission, world: SoilLevel, max_duration: float = 600.0, inspection_bias: float = 0.0):
    r = run_scripted(mission, world, max_duration, inspection_bias=inspection_bias)
    return r.outcome, r.log, r.inspection, r.backend


def test_the_tree_inspects_after_digging_and_the_sweep_spans_the_share(mission):
    outcome, log, inspection, _ = run(mission, SoilLevel(excess=0.25))
    assert outcome.status == "success", outcome.reason
    assert len(log.inspections) == 1 and log.inspections[0].passed is True
    capture = inspection.captures[0]
    assert len(capture.pairs) == 6
    swings = np.array([p.q[0] for p in capture.pairs])
    # the ROI (6-8 m ahead, 2 m wide) is centred at swing 0: the sweep goes +-20 deg about it, evenly
    assert swings.min() == pytest.approx(-math.radians(20), abs=math.radians(1.5))
    assert swings.max() == pytest.approx(math.radians(20), abs=math.radians(1.5))
    steps = np.diff(np.sort(swings))
    assert steps.min() > 0.6 * steps.max()
    # the boom holds its angle during the sweep: one boom cylinder length for every pair
    boom = np.array([p.q[1] for p in capture.pairs])
    assert np.ptp(boom) < 0.02
    # the LiDAR scans handed over are the sweep's: from its first capture to its last, at 10 Hz
    times = np.array([scan.time for scan in capture.scans])
    first, last = capture.pairs[0].time, capture.pairs[-1].time
    assert times.min() >= first - 0.15 and times.max() <= last + 5.0
    assert len(capture.scans) >= 2 * 10 * (last - first) * 0.9  # two LiDARs


def test_soil_the_map_missed_is_found_by_the_inspection_and_dug(mission):
    # 0.3 m left of which the map sees none: the map says within tolerance at once
    world = SoilLevel(excess=0.30, map_blind=0.30)
    outcome, log, inspection, _ = run(mission, world)
    assert outcome.status == "success", outcome.reason
    assert [r.passed for r in log.inspections] == [False, True]
    # digging happened only after the first inspection, and brought the soil within tolerance
    first_end = log.inspections[0].end
    assert log.cycles and all(c.start > first_end for c in log.cycles)
    assert world.excess <= 0.1
    assert log.inspections[0].info["map_cells_fused"] > 0


def test_an_inspection_that_keeps_failing_ends_the_mission_after_max_inspections(mission):
    # the map says within tolerance and fusing the inspection does not change that (the map sees the
    # soil as it is), but the inspection keeps reporting 15 cm more: every inspection fails at once
    # after the map check passes, and the Retry gives up after the mission's max_inspections (3); the revisit
    # round tries the base location once more (3 again), then the mission fails saying why
    world = SoilLevel(excess=0.05)
    outcome, log, _, _ = run(mission, world, max_duration=900.0, inspection_bias=0.15)
    assert outcome.status == "failure"
    assert len(log.inspections) == 6 and not any(r.passed for r in log.inspections)
    assert "base location 1 unfinished" in outcome.stopped_at["feedback"]
    assert "InspectionPassed?" in outcome.stopped_at["feedback"]


def test_too_few_pairs_fails_the_inspection_with_its_code(mission, monkeypatch):
    monkeypatch.setattr(KinematicBackend, "capture_stereo", lambda self: None)  # a dead camera
    outcome, log, _, _ = run(mission, SoilLevel(excess=0.0), max_duration=300.0)
    assert outcome.status == "failure"
    assert log.inspections[0].code == 740 and log.inspections[0].status == "failure"
    assert "740" in outcome.stopped_at["feedback"]


def test_an_empty_share_has_nothing_to_inspect_and_passes(mission, monkeypatch):
    import earthcut.behaviours.inspection as inspection_leaf

    monkeypatch.setattr(inspection_leaf, "current_share", lambda leaf: None)  # no part of the ROI here
    outcome, log, inspection, _ = run(mission, SoilLevel(excess=0.0), max_duration=60.0)
    assert outcome.status == "success", outcome.reason
    assert [r.status for r in log.inspections] == ["skipped"] and log.inspections[0].passed is True
    assert inspection.captures == []
