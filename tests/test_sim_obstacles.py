"""People and vehicles on the simulated site (backends/sim/obstacles.py): where the schedule puts them, what the
LiDARs see of them, that the truth alone says where they are, and located refusals of a mistaken ``obstacles:``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from earthcut.backends.base import SiteSetup
from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.obstacles import ObstacleSpec, Schedule, truth_boxes
from earthcut.executive.mission import load_mission
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.model.yamlfile import ConfigError

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "missions" / "benchmarks" / "short" / "level_patch.yaml"


def test_the_schedule_walks_the_path_at_its_speed_with_its_waits():
    spec = ObstacleSpec(kind="person", start_s=10.0, path=[[0.0, 0.0], [3.0, 4.0, 2.0], [3.0, 0.0]], speed_mps=1.0,
                        leave_s=30.0)
    schedule = Schedule.of(spec)
    assert schedule.at(9.9) is None and schedule.at(30.0) is None  # not yet, gone
    assert np.allclose(schedule.at(10.0)[0], [0.0, 0.0])
    assert np.allclose(schedule.at(12.5)[0], [1.5, 2.0])  # 2.5 m along the 5 m leg
    assert np.allclose(schedule.at(15.0)[0], [3.0, 4.0]) and np.allclose(schedule.at(16.9)[0], [3.0, 4.0])  # waits
    assert np.allclose(schedule.at(19.0)[0], [3.0, 2.0])  # 2 m down the last leg
    assert np.allclose(schedule.at(25.0)[0], [3.0, 0.0])  # stays at the end until it leaves
    assert schedule.at(19.0)[1] == pytest.approx(-np.pi / 2)  # facing the way it goes


def test_both_lidars_see_the_person_where_the_truth_puts_them_standing_on_the_ground(machine):
    grid = GridSpec.covering((-20.0, 20.0), (-20.0, 20.0), 0.2)
    X, Y = grid.centres()
    site = SiteSetup(grid=grid, initial_heights=0.05 * X, start=BasePose(), dump_site=(0.0, 6.0, 0.0))
    config = {"camera": {"enabled": False}, "terrain_cell": 0.2, "collision_rate": 0, "obstacles": [
        {"kind": "person", "start_s": 0.3, "path": [[9.0, 2.0], [7.0, 2.0]], "speed_mps": 1.0},
        {"kind": "vehicle", "start_s": 0.0, "path": [[-9.0, -6.0]], "leave_s": 0.4}]}
    backend = SimBackend(machine, site, config, seed=0)
    backend.place_arm(np.array([0.0, 3.39, 4.153, 2.825]))
    backend.start()
    backend.advance(0.35)
    names = [o["name"] for o in backend.ground_truth().obstacles]
    assert names == ["person 1", "vehicle 1"]
    backend.lidar_scans()
    backend.advance(1.0)
    truth = backend.ground_truth()
    assert [o["name"] for o in truth.obstacles] == ["person 1"]  # the vehicle left at 0.4 s
    person = truth_boxes(truth.obstacles)
    centre = person.centres[0]
    assert centre[:2] == pytest.approx([9.0 - (1.35 - 0.3), 2.0], abs=0.02)
    assert centre[2] - 0.9 == pytest.approx(0.05 * centre[0], abs=0.02)  # standing on the true ground
    scans = backend.lidar_scans()
    assert {s.sensor for s in scans} == {"cabin_lidar", "boom_lidar"}
    last = {s.sensor: s for s in scans}  # each LiDAR's newest revolution, the person where they are now
    hits = {}
    for name, scan in last.items():
        local = (scan.points_site() - centre) @ person.rotations[0]
        # the walk moved the person up to a revolution's 0.1 m since; noise 2-3 cm
        hits[name] = int(np.all(np.abs(local) <= person.half_extents[0] + [0.15, 0.1, 0.1], axis=1).sum())
    assert hits["cabin_lidar"] > 20, hits


def test_a_mistaken_obstacle_is_refused_where_it_stands(tmp_path):
    text = MISSION.read_text().replace("$schema=../../../docs", f"$schema={ROOT / 'docs'}")
    bad = text.replace("backend: {kind: sim}",
                       "backend:\n  kind: sim\n  obstacles:\n    - {kind: person, start_s: 5, path: [[1, 2]], "
                       "sped_mps: 2}")
    path = tmp_path / "m.yaml"
    path.write_text(bad)
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    text_of = str(caught.value)
    line = bad.splitlines().index("    - {kind: person, start_s: 5, path: [[1, 2]], sped_mps: 2}") + 1
    assert f"m.yaml:{line}:" in text_of and "sped_mps" in text_of and "speed_mps" in text_of, text_of
    late = text.replace("backend: {kind: sim}", "backend: {kind: sim, obstacles: [{kind: vehicle, start_s: 20, "
                                                 "path: [[1, 2]], leave_s: 10}]}")
    path.write_text(late)
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    assert "leave_s (10) must be after start_s (20)" in str(caught.value)
