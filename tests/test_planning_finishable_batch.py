"""``ExcavationPlanner.finishable`` in one pass over all its planes answers as the plane-by-plane loop did, to the bit.

The batched check stacks the planes of every swing bin (:func:`target_plane` with an array of swings), finds the
grading line only at the bins that hold a point and solves the grading poses of all of them in one inverse-kinematics
call. :func:`_reference` is the loop it replaced — a plane per swing bin through the single-plane
:func:`target_plane` and :func:`work_mask`, every bin of it — and the answers must be equal for the shipped missions
(level, sloped, faced, cratered and uneven targets; one to three base locations), for bases moved and turned, and
for points all around the machine. The pieces it rests on are checked against their single-plane forms: the
stacked interpolation against ``np.interp``, the grading line at some bins against the whole line.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from earthcut.executive.mission import load_mission
from earthcut.executive.mission import polygon
from earthcut.executive.mission.achievable import SHIFTS, SPACING
from earthcut.executive.mission.loader import base_poses, roi_polygon
from earthcut.model import BasePose
from earthcut.model.frames import wrap_angle
from earthcut.model.terrain import SlopeTerrain
from earthcut.plugins.planning.excavation_plane import height_function, interp_rows, target_plane
from earthcut.plugins.planning.grading_line import grading_line
from earthcut.plugins.planning.planner import FINISH_STEP, ExcavationPlanner
from earthcut.plugins.planning.profile_selection import work_mask

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
#: level (quick), a 45 deg face from three bases (slope45), a 60 deg face, a cratered and an uneven target
NAMES = ("quick.yaml", "slope45.yaml", "landscapes/face60.yaml", "landscapes/crater.yaml", "landscapes/uneven.yaml")


def _reference(planner: ExcavationPlanner, target, base: BasePose, points: np.ndarray) -> np.ndarray:
    """The answer as the loop over swing bins gave it: one single plane and its whole work mask per bin."""
    c = planner.config
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    d = points - np.array([base.x, base.y])
    radius = np.hypot(d[:, 0], d[:, 1])
    swing = np.round(wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - base.yaw) / FINISH_STEP) * FINISH_STEP
    out = np.zeros(len(points), dtype=bool)
    function = height_function(target)
    for value in np.unique(swing):
        plane = target_plane(function, base, float(value), planner.arm.width, c.grading_threshold, c.plane_step,
                             c.plane_length, c.lateral_samples, planner.machine.spec.arm_offset)
        mask = work_mask(plane, planner.reach, planner.r_near, c.r_max, c.reach_margin, planner.arm, c.grading_angles,
                         (c.grading_threshold, c.entry_angle), c.grading_offset, c.toe_rounding)
        here = swing == value
        out[here] = mask[plane.bin_of(radius[here])] & (radius[here] <= plane.r[-1])
    return out


@pytest.fixture(scope="module", params=NAMES)
def mission(request):
    loaded = load_mission(MISSIONS / request.param)
    assert loaded.finishable is not None
    return loaded


def _asked(mission) -> tuple[ExcavationPlanner, object, list[BasePose], np.ndarray]:
    """What the mission check asks the planner: its target, base locations and the ROI grid."""
    planning = mission.plugins["planning"]
    planner = planning.cls(mission.machine, planning.config)
    points = polygon.grid_inside(roi_polygon(mission.spec), SPACING)
    return planner, mission.spec.target, base_poses(mission.spec), points


def test_the_missions_answers_are_the_loops(mission):
    planner, target, bases, points = _asked(mission)
    for base, row in zip(bases, mission.finishable.by_base):
        want = _reference(planner, target, base, points)
        assert np.array_equal(planner.finishable(target, base, points), want)
        assert np.array_equal(row, want)  # what validate reported


def test_moved_and_turned_bases_answer_as_the_loop(mission):
    """The shifts the advice tries, sideways and turned and raised bases: answers that differ from point to point."""
    planner, target, bases, points = _asked(mission)
    base = bases[0]
    back = -np.array([np.cos(base.yaw), np.sin(base.yaw)])
    moved = [replace(base, x=base.x + s * back[0], y=base.y + s * back[1]) for s in SHIFTS[::4]]
    moved += [replace(base, y=base.y + 1.3, yaw=base.yaw + 0.6), replace(base, x=base.x + 2.0, yaw=base.yaw - 2.4,
                                                                        z=base.z + 0.3)]
    for other in moved:
        assert np.array_equal(planner.finishable(target, other, points), _reference(planner, target, other, points))


def test_points_all_around_the_machine_answer_as_the_loop(mission):
    """A grid round the base out past the planes' end: every swing bin, near and beyond the reach, behind."""
    planner, target, bases, _ = _asked(mission)
    base = bases[-1]
    xs, ys = np.meshgrid(np.arange(-14.0, 14.0, 1.57), np.arange(-14.0, 14.0, 1.63))
    points = np.column_stack([xs.ravel() + base.x, ys.ravel() + base.y])
    got = planner.finishable(target, base, points)
    assert np.array_equal(got, _reference(planner, target, base, points))
    assert got.any() and not got.all()


def test_planes_off_the_targets_surface_are_left_out_as_the_loop_left_them(machine):
    """Behind the machine the target is undefined (NaN, off a design surface) beyond 2 m: those planes hold no bin in
    reach, and their NaN must not reach the planes that do (the stack's toe windows are counted per plane)."""
    planner = ExcavationPlanner(machine)

    def target(x, y):
        return np.where(np.asarray(x) < -2.0, np.nan, 0.1 * np.asarray(x) + 0.0 * np.asarray(y))

    angle = np.radians(np.concatenate([np.arange(-80.0, 81.0, 3.0), np.arange(150.0, 211.0, 3.0)]))
    radius = np.arange(1.0, 13.0, 0.7)
    a, r = np.meshgrid(angle, radius)
    points = np.column_stack([(r * np.cos(a)).ravel(), (r * np.sin(a)).ravel()])
    got = planner.finishable(target, BasePose(), points)
    assert np.array_equal(got, _reference(planner, target, BasePose(), points))
    assert got.any() and not got[points[:, 0] < -2.0].any()


def test_a_target_that_ends_past_the_roi_answers_as_a_whole_one_where_it_is_defined(machine):
    """A design surface (LandXML) that ends 2 m past the ROI: the planes run on into NaN beyond it. The defined part
    answers as the same target everywhere would (this raised: the toe window's count was taken over the NaN too);
    beyond the end nothing is finishable."""
    planner = ExcavationPlanner(machine)

    def whole(x, y):
        return 0.0 * np.asarray(x) + 0.0 * np.asarray(y)

    def ending(x, y):
        return np.where(np.asarray(x) > 9.0, np.nan, whole(x, y))

    points = np.column_stack([np.linspace(4.5, 10.0, 12), np.linspace(-1.0, 1.0, 12)])
    inside = points[:, 0] < 8.5
    got = planner.finishable(ending, BasePose(), points)
    assert np.array_equal(got[inside], planner.finishable(whole, BasePose(), points)[inside]) and got[inside].any()
    assert not got[points[:, 0] > 9.0].any()


def test_no_points_no_answers(machine):
    planner = ExcavationPlanner(machine)
    got = planner.finishable(SlopeTerrain(kind="slope", angle=45.0, direction=0.0, toe=4.6, height=1.5), BasePose(),
                             np.zeros((0, 2)))
    assert got.shape == (0,) and got.dtype == bool


def test_stacked_interpolation_is_numpys_per_row():
    rng = np.random.default_rng(3)
    xp = (np.arange(325) + 0.5) * 0.04
    fp = rng.normal(size=(6, 325)) * 3.0
    fp[rng.random(fp.shape) < 0.03] = np.nan
    fp[0, 10:12] = np.inf
    fp[1, 20] = -np.inf
    x = np.concatenate([rng.uniform(-1.0, 14.0, 400), xp[rng.integers(0, 325, 40)],
                        [np.nan, -np.inf, np.inf, xp[0], xp[-1], xp[10], xp[11]]])
    rows = np.vstack([x, rng.permutation(x), x, x, rng.uniform(0.0, 13.0, x.size), x])
    want = np.array([np.interp(rows[k], xp, fp[k]) for k in range(len(fp))])
    assert np.array_equal(interp_rows(rows, xp, fp), want, equal_nan=True)
    shared = np.array([np.interp(x, xp, line) for line in fp])
    assert np.array_equal(interp_rows(x[None, :], xp, fp), shared, equal_nan=True)


def test_the_grading_line_at_some_bins_is_the_whole_lines_there(machine):
    """At a 55 deg face's toe the toe window narrows; its sample count still comes from the whole plane."""
    planner = ExcavationPlanner(machine)
    c = planner.config
    function = height_function(SlopeTerrain(kind="slope", angle=55.0, direction=0.2, toe=5.0, height=2.0))
    swings = np.radians(np.arange(-40.0, 41.0, 7.5))
    stack = target_plane(function, BasePose(x=0.4, yaw=0.1), swings, planner.arm.width, c.grading_threshold,
                         c.plane_step, c.plane_length, c.lateral_samples, machine.spec.arm_offset)
    bins = np.flatnonzero(np.random.default_rng(5).random(stack.target.shape) < 0.1)
    rows, cols = np.unravel_index(bins, stack.target.shape)
    for toe in (0.0, c.toe_rounding):
        z, travel = grading_line(stack, c.grading_offset, toe=toe, bins=bins)
        for k, swing in enumerate(swings):
            plane = target_plane(function, BasePose(x=0.4, yaw=0.1), float(swing), planner.arm.width,
                                 c.grading_threshold, c.plane_step, c.plane_length, c.lateral_samples,
                                 machine.spec.arm_offset)
            whole = grading_line(plane, c.grading_offset, toe=toe)
            mine = rows == k
            assert np.array_equal(z[mine], whole[0][cols[mine]]) and np.array_equal(travel[mine], whole[1][cols[mine]])
            assert np.array_equal(grading_line(plane, c.grading_offset, toe=toe, bins=cols[mine])[0], z[mine])
