"""kalman_grid helpers: body-box rejection, range checks, footprints and the bucket sweep geometry."""

from __future__ import annotations

import numpy as np
import pytest

import mapping_scenes as ms
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.plugins.mapping import rejection, sweep


@pytest.mark.parametrize("swing_deg, base", [(0.0, BasePose()), (35.0, BasePose()),
                                             (-120.0, BasePose(x=3.0, y=-2.0, z=0.5, yaw=0.7))])
@pytest.mark.parametrize("margin", [0.0, 0.15])
def test_body_rejection_finds_exactly_the_points_inside_the_grown_boxes(swing_deg, base, margin):
    machine = ms.machine()
    q = ms.raised_pose(swing_deg)
    boxes = machine.body_boxes(q, base)
    rng = np.random.default_rng(0)
    around = rng.uniform([-12, -12, -1], [12, 12, 9], (40_000, 3)) + [base.x, base.y, base.z]
    near_surfaces = boxes.corners().reshape(-1, 3)[rng.integers(0, 8 * len(boxes.names), 20_000)]
    near_surfaces = near_surfaces + rng.normal(0.0, 0.2, near_surfaces.shape)
    points = np.vstack([around, near_surfaces])
    expected = np.zeros(len(points), dtype=bool)  # brute force: every point against every box
    for centre, rotation, half in zip(boxes.centres, boxes.rotations, boxes.half_extents):
        expected |= np.all(np.abs((points - centre) @ rotation) <= half + margin, axis=1)
    assert expected.sum() > 1000
    found = boxes.contains_xyz(*points.T.copy(), margin)  # what the mapper calls per scan
    np.testing.assert_array_equal(found, expected)


@pytest.mark.parametrize("base", [BasePose(), BasePose(x=3.0, y=-2.0, z=0.5, yaw=0.7)])
def test_swing_swept_crawler_holds_every_turn_of_it_and_little_more(base):
    """The crawler's box turned through +-6 deg about the swing axis: a brute-force check on a fine grid of turns."""
    machine = ms.machine()
    boxes = machine.body_boxes(ms.raised_pose(20.0), base)
    fixed = np.array([link == "base" for link in machine.bodies.links])
    angle, margin = np.radians(6.0), 0.15
    swept = rejection.swing_turned(boxes, fixed, base, angle, margin)
    assert len(swept.centres) == 8  # 8 turned copies of the crawler
    crawler = int(np.flatnonzero(fixed)[0])
    centre, rotation, half = boxes.centres[crawler], boxes.rotations[crawler], boxes.half_extents[crawler]
    axis = np.array([base.x, base.y, 0.0])

    def turned(points: np.ndarray, t: float) -> np.ndarray:  # about the swing axis, by t
        c, s = np.cos(t), np.sin(t)
        return (points - axis) @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) + axis

    def distance_to_box(points: np.ndarray, grow: float) -> np.ndarray:  # Euclidean, 0 inside
        outside = np.maximum(np.abs((points - centre) @ rotation) - (half + grow), 0.0)
        return np.linalg.norm(outside, axis=1)

    rng = np.random.default_rng(4)
    # every point of the grown crawler box, turned by any angle in the range, is rejected
    local = rng.uniform(-1.0, 1.0, (20_000, 3)) * (half + margin)
    inside = local @ rotation.T + centre
    for t in rng.uniform(-angle, angle, 12):
        assert swept.contains_xyz(*turned(inside, t).T.copy()).all()
    # and a rejected point that no other box holds lies within the sampling gap of some turn of the grown box
    around = rng.uniform([-4.5, -4.5, -0.3], [4.5, 4.5, 1.4], (60_000, 3)) @ boxes.rotations[crawler].T + axis
    others = boxes.contains(around, margin)
    hit = swept.contains_xyz(*around.T.copy()) & ~others
    nearest = np.min([distance_to_box(turned(around[hit], -t), margin) for t in np.linspace(-angle, angle, 241)],
                     axis=0)
    assert hit.sum() > 1000
    assert nearest.max() <= rejection.SWING_SAMPLE_GAP * np.sqrt(3) + 1e-9  # at most the copies' growth
    # with no angle, no copies (the model's boxes alone)
    assert rejection.swing_turned(boxes, fixed, base, 0.0, margin) is None


def test_batched_boxes_equal_one_by_one():
    machine = ms.machine()
    qs = [ms.raised_pose(s) for s in (-10.0, 0.0, 25.0)]
    for boxes, q in zip(rejection.boxes_at(machine, qs, [BasePose()] * 3), qs):
        single = machine.body_boxes(q)
        np.testing.assert_allclose(boxes.centres, single.centres)
        np.testing.assert_allclose(boxes.rotations, single.rotations)


def test_range_mask():
    points = np.array([[0.2, 0.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 50.0], [np.nan, 1.0, 1.0], [1.0, 0.0, 0.0]])
    out = np.empty(5, dtype=bool)
    rejection.range_mask(points, 1.0, 40.0, out, np.empty(5), np.empty(5))
    assert out.tolist() == [False, True, False, False, True]


def test_footprint_cells_cover_the_bucket_box():
    machine = ms.machine()
    boxes = machine.body_boxes(ms.raised_pose(20.0))
    grid = GridSpec.covering((-20, 20), (-20, 20), 0.1)
    select = np.array([name == "bucket" for name in boxes.names])
    cells = rejection.footprint_cells(boxes, select, 0.3, grid)
    corners = boxes.corners()[select][0]  # (8, 3)
    index, inside = grid.flat_index(corners[:, :2])
    assert inside.all() and np.isin(index, cells).all()
    xs, ys = grid.centres()
    lo, hi = boxes.bounds(0.3)
    b = boxes.names.index("bucket")
    covered = np.zeros(grid.size, dtype=bool)
    covered[cells] = True
    in_aabb = ((xs >= lo[b, 0]) & (xs <= hi[b, 0]) & (ys >= lo[b, 1]) & (ys <= hi[b, 1])).ravel()
    assert np.all(covered[in_aabb])
    assert covered.sum() <= in_aabb.sum() + 2 * (grid.shape[0] + grid.shape[1])


def test_densify_keeps_the_tip_within_a_step_and_the_ends():
    kin = ms.machine().kinematics
    q = np.array([ms.raised_pose(0.0), ms.raised_pose(30.0), kin.ik_one(8.0, -1.0, np.radians(-120.0))])
    dense = sweep.densify(kin, q, None, 0.05)
    tips = kin.tip_position(dense)
    assert np.linalg.norm(np.diff(tips, axis=0), axis=1).max() <= 0.05
    np.testing.assert_allclose(dense[0], q[0])
    np.testing.assert_allclose(dense[-1], q[-1])


def test_densify_swings_the_short_way_across_pi():
    kin = ms.machine().kinematics
    a, b = ms.raised_pose(175.0), ms.raised_pose(-175.0)
    dense = sweep.densify(kin, np.array([a, b]), None, 0.05)
    swing = np.degrees(dense[:, 0])
    assert swing.min() >= 174.9 and swing.max() <= 185.1  # 10 deg, not 350


def test_swept_cells_of_a_level_drag():
    kin = ms.machine().kinematics
    grid = GridSpec.covering((-5, 15), (-10, 10), 0.1)
    x = np.linspace(5.02, 6.98, 9)
    q = kin.ik(x, np.full_like(x, -0.4), np.radians(-120.0)).q
    width = ms.machine().spec.bucket.width
    cells, z = sweep.swept_cells(kin, q, None, width, 0.05, grid)
    np.testing.assert_allclose(z, -0.4, atol=5e-3)  # 25 cm between waypoints: q-space interpolation bows
    xs, ys = grid.centres()
    cx, cy = xs.ravel()[cells], ys.ravel()[cells]
    assert cx.min() == pytest.approx(5.05) and cx.max() == pytest.approx(6.95)
    assert cy.max() - cy.min() == pytest.approx(width - width % 0.1 + 0.1, abs=0.11)
    assert len(np.unique(cells)) == len(cells)
