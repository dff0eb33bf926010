"""Unit tests of the planner's building blocks, each against an independent computation."""

from __future__ import annotations

from importlib.metadata import entry_points

import numpy as np
import pytest

from earthcut.model import BasePose, GridSpec
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import PlaneTerrain, SlopeTerrain, rasterize
from earthcut.plugins.planning import Outcome, PlanningPlugin, ProfileKind
from earthcut.plugins.planning.arm import ArmModel, cutting_angle
from earthcut.plugins.planning.astar import path_flow
from earthcut.plugins.planning.config import PlannerConfig
from earthcut.plugins.planning.excavation_plane import UNTOUCHED
from earthcut.plugins.planning.planner import ExcavationPlanner
from earthcut.plugins.planning.plots import plot_profile, profile_figure
from earthcut.plugins.planning.swept_volume import apply_cut, polyline_bin_min, removed_area
from earthcut.plugins.planning.time_allocation import allocate
from earthcut.plugins.planning.waypoints import dump_poses, lift_pose
from test_planning_checker import box_points, dense, shell_points

GRID = GridSpec.covering((-6.0, 14.0), (-8.0, 8.0), 0.1)


@pytest.fixture(scope="module")
def planner(machine):
    return ExcavationPlanner(machine)


def flat(height: float = 0.0) -> HeightMap:
    return HeightMap(GRID, np.full(GRID.shape, height))


# ---------------------------------------------------------------------- plugin and config


def test_plugin_is_registered_under_its_entry_point(machine):
    found = {ep.name: ep for ep in entry_points(group="earthcut.planning")}
    cls = found["dfs_astar"].load()
    assert cls is ExcavationPlanner and issubclass(cls, PlanningPlugin)
    assert cls.family == "planning" and cls.name == "dfs_astar"
    assert isinstance(cls(machine).config, PlannerConfig)


def test_config_reads_degrees_and_rejects_bad_values():
    config = PlannerConfig(cutting_angle_nominal=40.0, grading_angles=(50.0, 30.0))
    assert config.cutting_angle_nominal == pytest.approx(np.radians(40.0))
    assert config.grading_angles[1] == pytest.approx(np.radians(30.0))
    with pytest.raises(ValueError):
        PlannerConfig(fill_band=(1.1, 1.2))
    with pytest.raises(ValueError):
        PlannerConfig(no_such_setting=1)


# ---------------------------------------------------------------------- geometry


def test_arm_points_match_the_machine_model(machine):
    arm = ArmModel(machine)
    rng = np.random.default_rng(1)
    q = np.column_stack([np.zeros(20), rng.uniform(machine.length_min, machine.length_max, (20, 3))])
    pose = arm.pose_of(q)
    model = machine.kinematics.planar(q)
    assert np.allclose(pose.tip, model.tip) and np.allclose(pose.bucket_angle, model.bucket_angle)
    r, z = arm.bucket_points(pose)
    outline = machine.bucket_outline(q)
    assert np.allclose(r[:, 0], outline[:, 0, 0]) and np.allclose(z[:, -1], outline[:, -1, 1])
    # the sampled shell runs through every vertex of the model's outline, in order, edge first
    shell = np.stack([r, z], axis=-1)
    nearest = np.argmin(np.linalg.norm(shell[:, :, None] - outline[:, None], axis=-1), axis=1)  # (N, vertices)
    hit = np.take_along_axis(shell, nearest[..., None], axis=1)
    assert np.allclose(hit, outline, atol=1e-9) and np.all(np.diff(nearest, axis=1) > 0) and np.all(nearest[:, 0] == 0)
    # every stick sample point lies on the surface of the stick's body box (in the arm plane)
    boxes = machine.body_boxes(q, links=("stick",))
    sr, sz = arm.part_points(pose, "stick")
    pts = np.stack([sr, np.zeros_like(sr), sz], axis=-1)
    local = np.einsum("nij,npi->npj", boxes.rotations[:, 0], pts - boxes.centres[:, :1])
    half = boxes.half_extents[0]
    on_edge = np.isclose(np.abs(local[..., 0]), half[0]) | np.isclose(np.abs(local[..., 2]), half[2])
    assert np.all(np.abs(local) <= half + 1e-9) and on_edge.all()


def test_a_pure_bucket_curl_cuts_at_a_constant_angle(machine):
    arm = ArmModel(machine)
    q = np.tile(machine.mid_stroke(), (400, 1))
    q[:, 3] = np.linspace(machine.length_min[2] + 0.05, machine.length_max[2] - 0.05, 400)
    pose = arm.pose_of(q)
    d = np.diff(pose.tip, axis=0)
    angle = cutting_angle(np.arctan2(d[:, 1], d[:, 0]), arm.bottom_direction(pose)[1:])
    # extending the bucket cylinder curls the bucket: the edge moves along the arc about the pin, square to
    # the pin-edge line, heel trailing above; the bottom plate lies 42 deg off that line (machine file), so
    # the cutting angle is 90 - 42 = 48 deg throughout
    assert np.ptp(angle) < np.radians(2.5)
    assert np.median(angle) == pytest.approx(np.radians(48.0), abs=np.radians(1.0))


# ---------------------------------------------------------------------- swept volume


def test_polyline_bin_minimum_matches_dense_sampling():
    rng = np.random.default_rng(2)
    r = np.sort(rng.uniform(2.0, 6.0, (5, 7)), axis=1)[:, ::-1]
    z = rng.uniform(-1.0, 1.0, (5, 7))
    edges = np.arange(0.0, 8.0 + 1e-9, 0.1)
    got = polyline_bin_min(r, z, edges)
    t = np.linspace(0.0, 1.0, 2001)
    for i in range(5):
        rr = np.concatenate([r[i, k] + t * (r[i, k + 1] - r[i, k]) for k in range(6)])
        zz = np.concatenate([z[i, k] + t * (z[i, k + 1] - z[i, k]) for k in range(6)])
        ref = np.full(len(edges) - 1, UNTOUCHED)
        np.minimum.at(ref, np.clip(np.searchsorted(edges, rr, side="right") - 1, 0, len(ref) - 1), zz)
        assert np.allclose(got[i], ref, atol=2e-3)


def test_removed_area_of_a_rectangular_cut():
    edges = np.arange(0.0, 10.0 + 1e-9, 0.05)
    trace = polyline_bin_min(np.array([[8.0, 8.0, 5.0, 5.0]]), np.array([[0.5, -0.4, -0.4, 0.5]]), edges)
    area = removed_area(np.zeros(len(edges) - 1), trace[0], 0.05)
    # a bin's envelope is its lowest point, so each partly covered end bin counts whole
    assert 3.0 * 0.4 <= area <= (3.0 + 2 * 0.05) * 0.4 + 1e-9


def test_apply_cut_lowers_only_the_lane(planner):
    hm = flat()
    plane = planner.excavation_plane(hm, PlaneTerrain(kind="plane", height=-1.0), BasePose(), 0.0)
    env = np.where((plane.r > 6.0) & (plane.r < 8.0), -0.5, UNTOUCHED)
    after = apply_cut(hm, plane, env, planner.arm.width)
    assert after.at(np.array([7.0, 0.0])) == pytest.approx(-0.5)
    assert after.at(np.array([7.0, 0.6])) == pytest.approx(-0.5)
    assert after.at(np.array([7.0, 1.5])) == 0.0 and after.at(np.array([9.0, 0.0])) == 0.0


# ---------------------------------------------------------------------- excavation plane and selection


def test_plane_lines_follow_the_map_and_flag_unobserved_bins(planner):
    slope = SlopeTerrain(kind="slope", angle=30.0, direction=0.0, toe=6.0, height=2.0)
    heights = rasterize(slope, GRID)
    heights[:, (GRID.x_centres() > 8.0) & (GRID.x_centres() < 9.0)] = np.nan
    plane = planner.excavation_plane(HeightMap(GRID, heights), PlaneTerrain(kind="plane", height=-0.5),
                                     BasePose(), 0.0)
    seen = plane.known & (plane.r > 3.0) & (plane.r < 12.0)
    expected = np.clip((plane.r - 6.0) * np.tan(np.radians(30.0)), 0.0, 2.0)
    assert np.allclose(plane.current[seen], expected[seen], atol=0.02)
    assert not plane.known[(plane.r > 8.2) & (plane.r < 8.8)].any()
    assert np.allclose(plane.threshold, plane.target + planner.config.grading_threshold)
    # a yawed base and swing look along the same site direction
    turned = planner.excavation_plane(HeightMap(GRID, rasterize(slope, GRID)), PlaneTerrain(kind="plane", height=0),
                                      BasePose(0.0, 0.0, 0.0, np.radians(30.0)), np.radians(-30.0))
    assert np.allclose(turned.current[seen], expected[seen], atol=0.03)


@pytest.mark.parametrize("target, kind, outcome", [
    (-0.02, None, Outcome.NOTHING_TO_DIG),
    (-0.15, ProfileKind.TIP_GRADING, Outcome.OK),
    (-1.0, ProfileKind.NORMAL, Outcome.OK),
    (-12.0, None, Outcome.TARGET_UNREACHABLE),
])
def test_profile_selection(planner, target, kind, outcome):
    plane = planner.excavation_plane(flat(), PlaneTerrain(kind="plane", height=target), BasePose(), 0.0)
    selection = planner.select(plane)
    assert selection.outcome == outcome and selection.kind == kind, selection.message
    if kind == ProfileKind.NORMAL:
        r, z = selection.attack
        assert z == pytest.approx(0.0) and r >= selection.r_far - 0.5


def test_point_of_attack_is_the_farthest_crossing_of_ground_and_threshold(planner):
    # a cut-back far end: ground already near the target beyond 8 m, a step up to 0 nearer
    xs = GRID.x_centres()
    heights = np.where(xs > 8.0, -0.9, 0.0)[None, :].repeat(GRID.shape[0], axis=0)
    plane = planner.excavation_plane(HeightMap(GRID, heights), PlaneTerrain(kind="plane", height=-1.0),
                                     BasePose(), 0.0)
    selection = planner.select(plane)
    assert selection.kind == ProfileKind.NORMAL
    assert selection.attack[0] == pytest.approx(8.0, abs=0.15)


def test_unobserved_map_is_reported(planner):
    unknown = HeightMap(GRID, np.zeros(GRID.shape), np.full(GRID.shape, np.inf))
    plane = planner.excavation_plane(unknown, PlaneTerrain(kind="plane", height=-1.0), BasePose(), 0.0)
    assert planner.select(plane).outcome == Outcome.MAP_UNKNOWN


# ---------------------------------------------------------------------- time allocation


def test_time_allocation_is_as_fast_as_the_reference_velocities_allow(machine):
    v_ref = machine.hydraulics.reference_velocity
    q = np.array([[0.0, 3.0, 4.0, 2.5], [0.3, 3.1, 4.0, 2.5], [0.3, 3.1, 4.0, 2.5], [0.2, 3.1, 3.5, 2.9]])
    traj = allocate(q, v_ref, "x")
    assert len(traj.t) == 3  # the repeated knot is dropped
    speed = np.abs(np.diff(traj.q, axis=0)) / np.diff(traj.t)[:, None]
    assert np.all(speed <= v_ref * (1 + 1e-12))
    assert np.allclose(np.max(speed / v_ref, axis=1), 1.0)
    assert traj.t[1] == pytest.approx(max(0.3 / v_ref[0], 0.1 / v_ref[1]))
    held = allocate(q[:1], v_ref)
    assert held.duration > 0 and np.allclose(held.q, q[0])


# ---------------------------------------------------------------------- A* and the collision field


def test_collision_field_is_conservative_against_the_body_boxes(machine, planner):
    rng = np.random.default_rng(3)
    heights = rasterize(SlopeTerrain(kind="slope", angle=35.0, direction=10.0, toe=5.0, height=2.5), GRID)
    base = BasePose()
    field = planner.collision_field(heights, GRID, base, 0.0)
    q = np.column_stack([rng.uniform(-0.4, 0.4, 200), rng.uniform(machine.length_min, machine.length_max, (200, 3))])
    got = planner.astar.clearance_of(field, q)
    pts = np.concatenate([box_points(machine, q, base, ("cabin", "boom", "stick")),
                          shell_points(machine, q, base, np.array([-0.6, 0.0, 0.6])).reshape(len(q), -1, 3)], axis=1)
    truth = (pts[..., 2] - HeightMap(GRID, heights).at(pts[..., :2])).min(axis=1)
    assert np.all(got <= truth + 0.03)  # never more optimistic than the boxes and shell
    assert np.median(truth - got) < 0.3  # and not uselessly pessimistic


def test_a_field_of_changed_heights_takes_over_only_the_columns_the_change_cannot_reach(planner):
    heights = rasterize(SlopeTerrain(kind="slope", angle=35.0, direction=10.0, toe=5.0, height=2.5), GRID)
    field = planner.collision_field(heights, GRID, BasePose(), 0.0)
    ks = range(-45, 46)
    for k in ks:
        field.column(k), field.house_clearance(k)
    cut = heights.copy()
    xs, ys = GRID.centres()
    cut[(xs > 6.0) & (xs < 8.0) & (np.abs(ys) < 0.8)] -= 0.7  # a lane along swing 0
    after = field.with_heights(cut)
    fresh = planner.collision_field(cut, GRID, BasePose(), 0.0)
    reused = [k for k in ks if after.column(k) is field.column(k)]
    for k in ks:
        assert np.array_equal(after.column(k), fresh.column(k)), k
        assert after.house_clearance(k) == fresh.house_clearance(k), k
    assert 0 not in reused and 60 < len(reused) < len(ks)  # the lane's neighbourhood is resampled, the rest not
    assert not np.array_equal(fresh.column(0), field.column(0))


def test_batched_columns_and_bounded_check_agree_with_the_plain_ones(machine, planner):
    """The A* search's shortcuts (columns built in one pass, a per-part bound before the per-point
    gather) must give exactly the answers of :meth:`column` and :meth:`clearance_of_points`."""
    rng = np.random.default_rng(5)
    xs, ys = GRID.centres()
    mound = 2.2 * np.exp(-(((xs - 7.0) ** 2) + ys**2) / 1.2)
    batched = planner.collision_field(mound, GRID, BasePose(), 0.0)
    plain = planner.collision_field(mound, GRID, BasePose(), 0.0)
    ks = np.arange(-30, 31, 3)
    batched._build([int(k) for k in ks])
    for k in ks:
        assert np.array_equal(batched._columns[int(k)], plain.column(int(k))), k
        assert batched._house[int(k)] == plain.house_clearance(int(k)), k
    n = 400
    lengths = rng.uniform(machine.length_min, machine.length_max, (n, 3))
    pose = planner.arm.pose(planner.arm.joint_angles(lengths))
    r, z = plain.points_of(pose)
    k = rng.integers(-30, 31, n)
    clearance = plain.clearance_of_points(k, r, z)
    margin = rng.uniform(-0.5, 2.0, n)
    part = plain.point_part
    z_low = np.stack([z[:, part == i].min(axis=1) for i in range(3)], axis=-1)
    perm = rng.permutation(n)  # the cache holds the arm poses in another order, addressed through an index
    node = np.argsort(perm)
    got = batched.clears_bins(k, node, batched.point_bins(r)[perm], z[perm], z_low[perm], margin)
    assert np.array_equal(got, clearance >= margin)
    assert 0 < got.sum() < n  # both outcomes exercised


def test_astar_goes_around_a_mound_and_is_no_costlier_than_needed(machine, planner):
    kin = machine.kinematics
    xs, ys = GRID.centres()
    start = kin.ik_one(7.0, 1.0, np.radians(-165.0), np.radians(-40.0))
    goal = kin.ik_one(7.0, 1.0, np.radians(-165.0), np.radians(40.0))
    mound = 2.2 * np.exp(-(((xs - 7.0) ** 2) + ys**2) / 1.2)  # in the way of the straight swing
    base = BasePose()
    field = planner.collision_field(mound, GRID, base, start[0])
    result = planner.plan_phase(start, goal, field, spill=True, anchor="start")
    assert result.q is not None and result.expansions > 0, result.reason
    q = dense(allocate(result.q, machine.hydraulics.reference_velocity), 0.02)
    pts = np.concatenate([box_points(machine, q, base, ("cabin", "boom", "stick")),
                          shell_points(machine, q, base, np.array([-0.65, 0.0, 0.65])).reshape(len(q), -1, 3)], axis=1)
    ground = HeightMap(GRID, mound).at(pts[..., :2])
    assert (pts[..., 2] - ground).min() >= -0.03
    assert np.all(machine.holds_soil(q))
    # the free straight segment is taken when there is no mound, at the lower-bound flow
    free = planner.collision_field(np.zeros(GRID.shape), GRID, base, start[0])
    direct = planner.plan_phase(start, goal, free, spill=True, anchor="start")
    assert direct.expansions == 0 and len(direct.q) == 2
    assert path_flow(planner.arm, result.q) >= direct.flow - 1e-9


def test_spill_constraint_blocks_a_tipping_bucket(machine, planner):
    kin = machine.kinematics
    start = kin.ik_one(7.0, 2.0, np.radians(-160.0), 0.0)
    tipped = kin.ik_one(7.0, 2.0, np.radians(-100.0), 0.5)  # opening 70 deg off vertical: spills
    field = planner.collision_field(np.zeros(GRID.shape), GRID, BasePose(), 0.0)
    result = planner.plan_phase(start, tipped, field, spill=True)
    assert result.q is None and "hold" in result.reason
    assert planner.plan_phase(start, tipped, field, spill=False).q is not None


# ---------------------------------------------------------------------- waypoints


def test_lift_pose_leaves_the_convey_a_straight_free_segment(machine, planner):
    """A cut that ends with the stick pulled in next to the cab (the bucket over the crawler): the lift
    pose is chosen so that the carry pose is a free straight segment away, holding the soil all along —
    the first pose that merely clears the ground would make phase 4 search around spilling orientations."""
    c = planner.config
    heights = np.zeros(GRID.shape)
    field = planner.collision_field(heights, GRID, BasePose(), 0.0)
    q_end = np.array([0.0, 3.065, 5.019, 2.145])  # tip at r = 2.05 m, z = 1.33 m, bucket holding
    assert machine.holds_soil(q_end)
    # a far dump site: the bucket carried out at 6.5 m, well beyond the lifted one
    carry, _ = dump_poses(planner.arm, field, BasePose(), (0.0, 8.2), c.dump_clearance, c.clearance)
    args = (planner.arm, field, q_end, float(carry[0]), c.lift_clearance, c.clearance)
    plain = lift_pose(*args)
    lifted = lift_pose(*args, carry=carry, spill_margin=c.spill_margin, step=np.asarray(c.astar_step))
    detour = planner.plan_phase(plain, carry, planner.collision_field(heights, GRID, BasePose(), 0.0), spill=True)
    assert detour.q is not None and detour.expansions > 0  # the straight segment from the plain pose spills
    convey = planner.plan_phase(lifted, carry, planner.collision_field(heights, GRID, BasePose(), 0.0), spill=True)
    assert convey.q is not None and convey.expansions == 0 and len(convey.q) == 2
    assert np.all(machine.holds_soil(lifted[None] + np.linspace(0, 1, 50)[:, None] * (carry - lifted)[None]))


# ---------------------------------------------------------------------- plots and the cycle object


def test_plot_of_a_profile_shows_the_plane_the_cut_and_the_bucket(machine, planner, tmp_path):
    """The PNG is written, and its figure holds the plan's own lines: the ground, target and threshold of the
    plane, the tip path, the bucket at 8 points of the cut, the arm where the cut ends and the point of attack."""
    hm = flat()
    target = PlaneTerrain(kind="plane", height=-0.8)
    start = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), np.radians(90.0))
    plan = planner.plan_cycle(hm, target, BasePose(), 0.0, start, (0.0, 6.5))
    assert plan.ok, plan.message
    path = plot_profile(machine, plan.plane, plan.profile, tmp_path / "profile.png", plan.selection)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000
    import matplotlib.pyplot as plt

    fig = profile_figure(machine, plan.plane, plan.profile, plan.selection)
    try:
        (ax,) = fig.axes
        lines = {line.get_label(): line for line in ax.lines}
        plane, profile = plan.plane, plan.profile
        for label, values in (("current landscape", plane.current), ("target landscape", plane.target),
                              ("tip-grading threshold", plane.threshold)):
            np.testing.assert_array_equal(lines[label].get_xdata(), plane.r)
            np.testing.assert_array_equal(lines[label].get_ydata(), values)
        np.testing.assert_allclose(lines["target landscape"].get_ydata(), -0.8)  # the target plane itself
        np.testing.assert_array_equal(np.column_stack(lines["tip path"].get_data()), profile.tip)
        shells = [line for line in ax.lines if line.get_color() == "tab:blue"]
        assert len(shells) == 8 and lines["bucket"] is shells[0]  # the bucket at 8 points along the cut
        arm = np.column_stack(lines["arm at the end of the cut"].get_data())
        np.testing.assert_allclose(arm[-1], profile.tip[-1], atol=1e-9)  # the arm ends at the tip's last point
        np.testing.assert_allclose(np.column_stack(lines["point of attack"].get_data())[0], plan.selection.attack)
        (removed,) = ax.collections
        assert removed.get_label() == f"removed {profile.volume:.2f} m$^3$" and profile.volume > 0.3
        assert ax.get_title() == "Excavation plane at swing 0 deg: normal digging"
    finally:
        plt.close(fig)
    whole = plan.trajectory()
    assert whole.duration == pytest.approx(sum(p.duration for p in plan.phases))
    assert [p.label.split(":")[0] for p in plan.phases] == [f"phase {i}" for i in range(1, 6)]


# ---------------------------------------------------------------------- fallback points of attack


def test_fallback_attacks_step_toward_the_cabin_on_the_stretch_and_stop_where_it_ends(machine):
    """A bank rising from 5 m: the points 0.4 m apart from the attack inward, on the highest ground across the
    bucket, stopping where the ground drops below the threshold (the stretch's toe) or at the nearest radius."""
    from earthcut.model import BasePose, GridSpec
    from earthcut.model.grid import HeightMap
    from earthcut.model.terrain import PlaneTerrain, SlopeTerrain, heights
    from earthcut.plugins.planning.excavation_plane import height_function, sample_plane
    from earthcut.plugins.planning.profile_selection import fallback_attacks

    grid = GridSpec.covering((-2.0, 12.0), (-3.0, 3.0), 0.1)
    xs, ys = grid.centres()
    bank = heights(SlopeTerrain(kind="slope", angle=20.0, direction=0.0, toe=5.0, height=2.0), xs, ys)
    plane = sample_plane(HeightMap(grid, bank), height_function(PlaneTerrain(kind="plane", height=0.0)),
                         BasePose(), 0.0, 1.45, 0.25)
    points = fallback_attacks(plane, (8.0, float(plane.at(plane.current_max, 8.0))), r_near=3.5)
    radii = np.array([p[0] for p in points])
    np.testing.assert_allclose(radii, [7.6, 7.2, 6.8, 6.4])
    ground = np.tan(np.radians(20.0)) * (radii - 5.0)
    np.testing.assert_allclose([p[1] for p in points], ground, atol=0.02)
    near_toe = fallback_attacks(plane, (6.4, float(plane.at(plane.current_max, 6.4))), r_near=3.5)
    assert [round(p[0], 2) for p in near_toe] == [6.0]  # at 5.6 m the ground (0.22 m) is below the 0.25 m threshold
