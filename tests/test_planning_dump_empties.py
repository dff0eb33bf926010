"""The dump pose lets go of the whole load: a bucket that comes back part-full spills it on the work.

The map is the one a slope45 finishing run (slope45's site cut down to 22 cm over the target) planned
its fifth cycle on, with the pile in the dump area grown; the base location is slope45's third. The
best landing place there is reached only in a carry pose whose opened bucket tilts to 104 deg, where
the simulator's bucket keeps 0.23 m^3 (in the run, a pose like it kept all of a 0.12 m^3 load, and the
next cycle spilled it over the ROI as the bucket tilted on its way in). Among the places tried, one whose
dump pose empties the bucket is chosen first.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from earthcut.backends.sim.soil import SoilModel
from earthcut.backends.sim.terrain import Terrain
from earthcut.executive.mission import load_mission
from earthcut.model import GridSpec
from earthcut.plugins.planning.planner import ExcavationPlanner

ROOT = Path(__file__).resolve().parents[1]


def test_the_dump_pose_chosen_empties_the_bucket_in_the_simulator():
    mission = load_mission(ROOT / "missions" / "slope45.yaml")
    planner = ExcavationPlanner(mission.machine)
    with np.load(ROOT / "tests" / "data" / "slope45_dump_map.npz") as data:
        grid = GridSpec((float(data["origin"][0]), float(data["origin"][1])), float(data["cell"]),
                        data["heights"].shape)
        heights = np.nan_to_num(data["heights"].astype(float), nan=0.0)
    base = mission.base_poses()[2]
    field = planner.collision_field(heights, grid, base, 0.0)
    load = 0.12
    goals = planner.dump_goals(field, base, mission.dump_area(), load, load / 1.016)
    assert not hasattr(goals, "outcome"), goals.message
    (_, dump), _ = goals
    bucket = mission.machine.spec.bucket
    sim = SoilModel(Terrain(grid, heights), bucket.capacity, 1.25, math.radians(bucket.spill_angle), 0.7)
    tilt = math.acos(float(np.clip(planner.arm.opening_up(planner.arm.pose_of(dump[None]).bucket_angle)[0], -1, 1)))
    assert sim.holding_capacity(tilt) == 0.0, math.degrees(tilt)  # the simulator's bucket holds nothing opened so
