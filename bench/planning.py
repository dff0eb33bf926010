"""Planning benchmark: digging-profile and A* phase times, and bucket fill, over a suite of landscapes.

The suite (:func:`landscape_suite`, shared with ``tests/test_planning_*.py``) has 57
landscapes: pits in flat ground, bank cuts (the paper's 45 deg slope among them), slopes
with craters, uneven ground and nearly finished ground, each seen from three base poses
and swing angles. Figures (milliseconds are medians / 99th percentiles over the cases,
each case timed as the median of a few repeats):

* ``planning.profile_median_ms`` / ``_p99_ms``: phase-2 path generation (plane sampling,
  profile selection, DFS or tip grading) — the paper's 0.3 s figure;
* ``planning.astar_phase_median_ms`` / ``_p99_ms``: one A* phase (1, 3, 4 or 5) of a cycle;
* ``planning.astar_search_median_ms``: A* phases whose straight segment is blocked, so the
  lattice search runs (a mound between the cut and the dump);
* ``planning.cycle_median_ms``: a whole ``plan_cycle``;
* ``planning.volume_ratio_median``: removed volume / bucket capacity of normal digging where
  the pass's stretch holds enough soil to aim at a full bucket (``_all_``: every normal cut,
  including stretches that hold less).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from earthcut.bench import timed
from earthcut.model import BasePose, GridSpec, load_machine
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import (PlaneTerrain, SlopeCraterTerrain, SlopeTerrain, UnevenTerrain, heights,
                                    rasterize)


# ---------------------------------------------------------------------- the landscape suite


@dataclass
class Case:
    name: str
    current: object
    target: object
    base: BasePose
    swing: float
    dump: tuple[float, float]
    family: str
    grid: GridSpec

    def height_map(self) -> HeightMap:
        return HeightMap(self.grid, rasterize(self.current, self.grid))

    def start_q(self, machine) -> np.ndarray:
        """A carry pose turned toward the dump, as after a previous cycle."""
        heading = np.arctan2(self.dump[1] - self.base.y, self.dump[0] - self.base.x) - self.base.yaw
        return machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), float(heading))


def _site_grid(base: BasePose) -> GridSpec:
    return GridSpec.covering((base.x - 14.0, base.x + 14.0), (base.y - 14.0, base.y + 14.0), 0.1)


def _dump_for(base: BasePose, heading: float) -> tuple[float, float]:
    side = heading + np.radians(90.0)
    return float(base.x + 6.5 * np.cos(side)), float(base.y + 6.5 * np.sin(side))


def landscape_suite() -> list[Case]:
    """At least 50 landscapes: pits in flat ground, bank cuts, slopes with craters, uneven ground.

    Each feature is laid out along the base's digging heading, so the same family is
    seen from several base positions, headings and swing angles.
    """
    bases = [(BasePose(0.0, 0.0, 0.0, 0.0), 0.0), (BasePose(3.0, -2.0, 0.0, np.radians(20.0)), np.radians(-15.0)),
             (BasePose(-2.0, 4.0, 0.0, np.radians(-40.0)), np.radians(30.0))]
    cases: list[Case] = []
    for b, (base, swing) in enumerate(bases):
        heading = base.yaw + swing
        deg = float(np.degrees(heading))
        toe_of = lambda r: base.x * np.cos(heading) + base.y * np.sin(heading) + r  # noqa: E731
        def add(name, current, target, family):
            z = float(heights(current, base.x, base.y))  # the crawler stands on the current ground
            on_ground = dataclasses.replace(base, z=z if abs(z) > 1e-9 else 0.0)
            cases.append(Case(f"{name}-b{b}", current, target, on_ground, swing, _dump_for(base, heading), family,
                              _site_grid(base)))
        flat = PlaneTerrain(kind="plane", height=0.0)
        # pits in flat ground
        for depth in (0.5, 0.9, 1.4):
            add(f"flat-pit{depth}", flat, PlaneTerrain(kind="plane", height=-depth), "flat")
        # cutting a bank back to a gentler slope (the paper's 45 deg slope among them)
        for steep, gentle, toe, rise in ((75.0, 45.0, 6.0, 2.0), (60.0, 30.0, 5.5, 1.5), (80.0, 55.0, 7.0, 2.5),
                                         (50.0, 20.0, 5.0, 1.2), (65.0, 45.0, 8.0, 1.8)):
            add(f"bank{steep:.0f}to{gentle:.0f}",
                SlopeTerrain(kind="slope", angle=steep, direction=deg, toe=toe_of(toe), height=rise),
                SlopeTerrain(kind="slope", angle=gentle, direction=deg, toe=toe_of(toe), height=rise), "slope")
        # a slope lowered into a flat floor, and a sloped floor
        add("slope-floor", SlopeTerrain(kind="slope", angle=25.0, direction=deg, toe=toe_of(4.0), height=2.0),
            PlaneTerrain(kind="plane", height=-0.3), "slope")
        add("ramp-down", flat, SlopeTerrain(kind="slope", angle=8.0, direction=deg + 180.0, toe=-toe_of(4.0),
                                            height=1.5, base_height=-1.5), "slope")
        # slopes with craters (the crater in the current ground and in the target)
        cx, cy = base.x + 8.0 * np.cos(heading), base.y + 8.0 * np.sin(heading)
        add("crater-current",
            SlopeCraterTerrain(kind="slope_crater", angle=30.0, direction=deg, toe=toe_of(5.0), height=2.0,
                               crater_centre=(cx, cy), crater_radius=1.5, crater_depth=0.6),
            SlopeTerrain(kind="slope", angle=20.0, direction=deg, toe=toe_of(5.0), height=1.0), "crater")
        add("crater-target", flat,
            SlopeCraterTerrain(kind="slope_crater", angle=20.0, direction=deg + 180.0, toe=-toe_of(12.0),
                               height=0.5, base_height=-0.3, crater_centre=(cx, cy), crater_radius=2.0,
                               crater_depth=0.8), "crater")
        # uneven ground over a pit and over a bank cut
        for seed, amp in ((1, 0.15), (2, 0.3), (3, 0.2)):
            add(f"uneven{seed}", UnevenTerrain(kind="uneven", base=flat, amplitude=amp, wavelength=3.0, seed=seed),
                PlaneTerrain(kind="plane", height=-0.8), "uneven")
        add("uneven-bank", UnevenTerrain(kind="uneven", amplitude=0.15, wavelength=2.5, seed=7,
                                         base=SlopeTerrain(kind="slope", angle=60.0, direction=deg,
                                                           toe=toe_of(6.0), height=2.0)),
            SlopeTerrain(kind="slope", angle=35.0, direction=deg, toe=toe_of(6.0), height=2.0), "uneven")
        # nearly done: within the grading threshold, and done
        add("flat-grade", flat, PlaneTerrain(kind="plane", height=-0.18), "grade")
        add("uneven-grade", UnevenTerrain(kind="uneven", base=PlaneTerrain(kind="plane", height=-0.12),
                                          amplitude=0.04, wavelength=2.0, seed=11),
            PlaneTerrain(kind="plane", height=-0.3), "grade")
        add("flat-done", flat, PlaneTerrain(kind="plane", height=-0.02), "done")
    return cases


# ---------------------------------------------------------------------- the benchmark


#: the site of the mound cases, around a base at the origin
MOUND_GRID = GridSpec.covering((-6.0, 14.0), (-8.0, 8.0), 0.1)


def _mound_cases(machine) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Swings past a mound that blocks the straight segment: (heights on :data:`MOUND_GRID`, start, goal)."""
    xs, ys = MOUND_GRID.centres()
    kin = machine.kinematics
    cases = []
    for height, r in ((2.2, 7.0), (1.8, 6.5), (2.5, 6.8)):
        mound = height * np.exp(-((xs - r) ** 2 + ys**2) / 1.2)
        start = kin.ik_one(r, 1.0, np.radians(-165.0), np.radians(-40.0))
        goal = kin.ik_one(r, 1.0, np.radians(-165.0), np.radians(40.0))
        cases.append((mound, start, goal))
    return cases


def _steep_face_cases() -> list[tuple[HeightMap, SlopeTerrain]]:
    """A 60 deg face (toe 6.5 m out, 1 m high) with what normal digging left on it: a shelf 0.8 m high, and
    later a mound in the toe (tests/test_planning_steep_face.py's scenes)."""
    target = SlopeTerrain(kind="slope", angle=60.0, direction=0.0, toe=6.5, height=1.0)
    bank = SlopeTerrain(kind="slope", angle=68.0, direction=0.0, toe=6.2, height=1.3)
    grid = GridSpec.covering((-4.0, 12.0), (-4.0, 4.0), 0.1)
    xs, ys = grid.centres()
    z = heights(target, xs, ys)
    shelf = np.maximum(z, np.where(xs < 7.1, np.minimum(heights(bank, xs, ys), 0.8), z))
    mound = np.where(xs < 6.9, np.maximum(z, 0.62 * (xs - 6.0)), z)
    return [(HeightMap(grid, shelf), target), (HeightMap(grid, mound), target)]


def run(quick: bool = False) -> dict[str, float]:
    from earthcut.plugins.planning.planner import ExcavationPlanner
    from earthcut.plugins.planning.results import ProfileKind

    machine = load_machine()
    planner = ExcavationPlanner(machine)
    cases = landscape_suite()
    if quick:
        cases = cases[::4]
    repeats = 1 if quick else 3
    profile_ms, cycle_ms, phase_ms, ratios, full_ratios = [], [], [], [], []
    for case in cases:
        hm = case.height_map()

        def profile() -> None:
            plane = planner.excavation_plane(hm, case.target, case.base, case.swing)
            selection = planner.select(plane)
            if selection.kind is not None:
                planner.plan_profile(plane, selection)

        profile_ms.append(timed(profile, repeats, warmup=0)[0])
        start = time.perf_counter()
        plan = planner.plan_cycle(hm, case.target, case.base, case.swing, case.start_q(machine), case.dump)
        cycle_ms.append((time.perf_counter() - start) * 1e3)
        if plan.ok:
            phase_ms += [plan.timings_ms[f"{p.name}_ms"] for p in plan.paths]
            if plan.kind is not None and plan.kind.value == "normal_digging":
                ratios.append(plan.expected_volume / machine.bucket_capacity)
                if plan.profile.aim >= machine.bucket_capacity - 1e-9:  # enough soil: aiming at a full bucket
                    full_ratios.append(ratios[-1])
    steep_ms = []
    for current, target in _steep_face_cases():  # the shelf and the toe mound of a 60 deg face (turning passes)
        def steep() -> None:
            plane = planner.excavation_plane(current, target, BasePose(), 0.0)
            selection = planner.select(plane, kind=ProfileKind.TIP_GRADING)
            planner.plan_profile(plane, selection)
        steep_ms.append(timed(steep, repeats, warmup=0)[0])
    search_ms = []
    for mound, q0, q1 in _mound_cases(machine):
        def search() -> None:
            field = planner.collision_field(mound, MOUND_GRID, BasePose(), float(q0[0]))
            planner.plan_phase(q0, q1, field, spill=True)
        search_ms.append(timed(search, repeats, warmup=0)[0])
    return {
        "planning.profile_median_ms": float(np.median(profile_ms)),
        "planning.profile_p99_ms": float(np.percentile(profile_ms, 99)),
        "planning.astar_phase_median_ms": float(np.median(phase_ms)),
        "planning.astar_phase_p99_ms": float(np.percentile(phase_ms, 99)),
        "planning.astar_search_median_ms": float(np.median(search_ms)),
        "planning.steep_face_profile_median_ms": float(np.median(steep_ms)),
        "planning.cycle_median_ms": float(np.median(cycle_ms)),
        "planning.volume_ratio_median": float(np.median(full_ratios)),
        "planning.volume_ratio_all_median": float(np.median(ratios)),
        "planning.cases": float(len(cases)),
    }
