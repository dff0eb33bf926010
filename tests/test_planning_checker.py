"""An independent checker of planned dig cycles, and tests of the checker itself.

The checker uses only the machine model (``machine.body_boxes``, ``machine.bucket_outline``,
``machine.holds_soil``, kinematics) and the *true* terrain functions — never the
planner's own lines, fields or feasibility code. It samples each phase trajectory in
time (so the linear interpolation the MPC tracks is checked, not just the knots), and
builds the ground after the cut itself from the phase-2 cutting-edge trace.

Tolerances (stated in docs/planning.md): target 2 cm; ground contact 5 cm (height-map
interpolation vs the exact terrain); cutting angle 2 deg; tip grading 3 cm. Time allocation:
no segment beyond the reference velocities, ``pump_margin`` of the pump flow or of the
hydraulic power at the phase's nominal pressure (flow from the cylinder bores by hand), and
each at one of these limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from earthcut.bench.planning import Case, landscape_suite  # noqa: F401  (the shared landscape suite)
from earthcut.model import BasePose, GridSpec
from earthcut.model.terrain import PlaneTerrain, heights
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.planning.config import PlannerConfig

TARGET_TOL = 0.02
GROUND_TOL = 0.05
ANGLE_TOL = np.radians(2.0)
GRADING_TOL = 0.03
#: half width the planner rounds a target's concave kinks over for grading (PlannerConfig.toe_rounding) [m]
TOE_ROUNDING = 0.2
LANE_BIN = 0.02
#: the flow and power limits time allocation must keep (the planner's defaults, which the tests plan with)
LIMITS = PlannerConfig()


# ---------------------------------------------------------------------- the checker


class HeightMapTerrain:
    """A simulated ground grid used where the checker expects a terrain (cell-exact lookup)."""

    def __init__(self, grid: GridSpec, heights: np.ndarray):
        self.grid, self.values = grid, heights

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        iy, ix, _ = self.grid.cell_of(np.stack(np.broadcast_arrays(x, y), axis=-1))
        ny, nx = self.grid.shape
        return self.values[np.clip(iy, 0, ny - 1), np.clip(ix, 0, nx - 1)]


def ground_heights(terrain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Heights of a terrain spec or of a :class:`HeightMapTerrain` (the ground after earlier cuts)."""
    return terrain.at(x, y) if isinstance(terrain, HeightMapTerrain) else heights(terrain, x, y)


@dataclass
class Report:
    """Violations found, by constraint."""

    problems: dict[str, list[str]] = field(default_factory=dict)
    volume: float = float("nan")
    grading_error: float = float("nan")

    def add(self, kind: str, text: str) -> None:
        self.problems.setdefault(kind, []).append(text)

    @property
    def ok(self) -> bool:
        return not self.problems


def dense(traj: Trajectory, dt: float = 0.05) -> np.ndarray:
    """Trajectory samples every ``dt`` plus every knot."""
    t = np.union1d(np.arange(0.0, traj.duration, dt), traj.t)
    return traj.sample(t)


def box_points(machine, q: np.ndarray, base: BasePose, links: tuple[str, ...]) -> np.ndarray:
    """Points on the surfaces of the boxes of ``links`` (corners, edge and face samples), ``(M, P, 3)``."""
    boxes = machine.body_boxes(q, base, links=links)
    u = np.linspace(-1.0, 1.0, 5)
    grid = np.array(np.meshgrid(u, u, u, indexing="ij")).reshape(3, -1).T
    surface = grid[np.any(np.abs(grid) == 1.0, axis=1)]  # (98, 3) on the unit cube's surface
    local = surface[None, :, :] * boxes.half_extents[:, None, :]  # (B, S, 3)
    pts = np.einsum("...bij,bsj->...bsi", boxes.rotations, local) + boxes.centres[..., None, :]
    return pts.reshape(pts.shape[:-3] + (-1, 3))


def shell_points(machine, q: np.ndarray, base: BasePose, laterals: np.ndarray) -> np.ndarray:
    """Bucket shell outline (cutting edge first) at lateral offsets, site frame, ``(M, P, L, 3)``."""
    planar = machine.bucket_outline(q)  # (M, n, 2)
    heading = q[:, 0] + base.yaw
    c, s = np.cos(heading)[:, None, None], np.sin(heading)[:, None, None]
    r, z = planar[..., 0][..., None], planar[..., 1][..., None]
    y = laterals[None, None, :] + machine.spec.arm_offset
    x_site = base.x + c * r - s * y
    y_site = base.y + s * r + c * y
    return np.stack(np.broadcast_arrays(x_site, y_site, base.z + z), axis=-1)


class Cut:
    """The ground after (part of) a cut: the cutting-edge trace lowers a lane of the bucket width."""

    def __init__(self, machine, base: BasePose, swing: float, tips: np.ndarray):
        self.base, self.heading = base, base.yaw + swing
        self.half = machine.spec.bucket.width / 2.0
        self.offset = machine.spec.arm_offset
        self.edges = np.arange(0.0, 14.0 + LANE_BIN, LANE_BIN)
        # cumulative lowest trace height per bin after each sample (segments between samples included)
        n_bins = len(self.edges) - 1
        env = np.full((len(tips), n_bins), np.inf)
        for k in range(len(tips)):
            a, b = tips[max(k - 1, 0)], tips[k]
            t = np.linspace(0.0, 1.0, int(abs(b[0] - a[0]) / (0.5 * LANE_BIN)) + 2)[:, None]
            seg = a + t * (b - a)
            idx = np.clip((seg[:, 0] / LANE_BIN).astype(int), 0, n_bins - 1)
            np.minimum.at(env[k], idx, seg[:, 1])
        self.env = np.minimum.accumulate(env, axis=0)

    def ground(self, terrain, points: np.ndarray, k: int | None = None) -> np.ndarray:
        """True ground height under site ``points`` (..., 3) after sample ``k`` of the cut (default: all)."""
        x, y = points[..., 0], points[..., 1]
        z = ground_heights(terrain, x, y)
        dx, dy = x - self.base.x, y - self.base.y
        c, s = np.cos(self.heading), np.sin(self.heading)
        along, lateral = c * dx + s * dy, -s * dx + c * dy - self.offset
        env = self.env[-1 if k is None else k]
        b = np.clip((along / LANE_BIN).astype(int), 0, len(env) - 1)
        lowered = np.where((np.abs(lateral) <= self.half) & (along >= 0.0), env[b] + self.base.z, np.inf)
        return np.minimum(z, lowered)

    def volume(self, terrain, width: float) -> float:
        """Soil above the final trace over the bucket width (mean across the width of the true ground)."""
        r = (np.arange(len(self.edges) - 1) + 0.5) * LANE_BIN
        lat = np.linspace(-self.half, self.half, 7) + self.offset
        c, s = np.cos(self.heading), np.sin(self.heading)
        x = self.base.x + c * r[:, None] - s * lat[None, :]
        y = self.base.y + s * r[:, None] + c * lat[None, :]
        ground = ground_heights(terrain, x, y).mean(axis=1) - self.base.z
        env = self.env[-1]
        return float(np.clip(ground - env, 0.0, None)[np.isfinite(env)].sum() * LANE_BIN * width)


def cutting_angles(machine, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cutting angle of each sample's motion (from the previous sample) and the tip, from the model."""
    pose = machine.kinematics.planar(q)
    outline = machine.bucket_outline(q)
    bottom = outline[:, 0] - outline[:, 1]
    d = np.diff(pose.tip, axis=0, prepend=pose.tip[:1])
    travel = np.arctan2(d[:, 1], d[:, 0])
    angle = (np.arctan2(bottom[:, 1], bottom[:, 0]) - travel + np.pi) % (2 * np.pi) - np.pi
    return angle, pose.tip


def oil_demand(machine, velocity: np.ndarray, pressure: float) -> tuple[np.ndarray, np.ndarray]:
    """Pump flow [m^3/s] and hydraulic power [W] of actuator velocities ``(K, 4)`` at one supply pressure:
    the head (swing: motor) area feeds an extension, the rod area a retraction."""
    spec = machine.spec
    cyl = (spec.cylinders.boom, spec.cylinders.stick, spec.cylinders.bucket)
    head = np.array([spec.swing.displacement] + [c.count * np.pi * (c.bore_mm / 1e3) ** 2 / 4 for c in cyl])
    rod = np.array([spec.swing.displacement]
                   + [c.count * np.pi * ((c.bore_mm / 1e3) ** 2 - (c.rod_mm / 1e3) ** 2) / 4 for c in cyl])
    flow = np.where(velocity >= 0.0, head, rod) * np.abs(velocity)
    return flow.sum(axis=1), flow.sum(axis=1) * pressure


def check_plan(machine, case: Case, plan) -> Report:
    """Every geometric constraint of a dig cycle, checked from the model and the true terrain."""
    rep = Report()
    base, kin = case.base, machine.kinematics
    v_ref = machine.hydraulics.reference_velocity
    spec = machine.spec
    width = machine.spec.bucket.width
    lo, hi = machine.spec.bucket.cutting_angle
    # continuity and time allocation
    prev = case.start_q(machine)
    hyd = machine.hydraulics
    for index, traj in enumerate(plan.phases):
        if not np.allclose(traj.q[0], prev, atol=1e-6):
            rep.add("continuity", f"{traj.label} does not start where the previous phase ended")
        prev = traj.q[-1]
        dq = np.abs(np.diff(traj.q, axis=0))
        dt = np.diff(traj.t)
        speed = dq / dt[:, None]
        velocity = np.diff(traj.q, axis=0) / dt[:, None]
        flow, power = oil_demand(machine, velocity, LIMITS.phase_pressure[index] * 1e5)
        load = np.stack([np.max(speed / v_ref, axis=1), flow / (LIMITS.pump_margin * hyd.pump_flow_max),
                         power / (LIMITS.pump_margin * hyd.power_max)], axis=1)
        for j, what in enumerate(("reference velocity", "pump flow", "hydraulic power")):
            if np.any(load[:, j] > 1 + 1e-6):
                rep.add("time", f"{traj.label}: {what} exceeded")
        # from rest and back to rest within the accelerations (swing: the file's limit; a cylinder: full speed in
        # three valve time constants), each end segment's speed no more than that acceleration for its duration
        accel = np.concatenate([[np.radians(spec.swing.max_acceleration)],
                                hyd.velocity_max[1:] / (3.0 * hyd.time_constant)])
        if len(dt) and (np.any(speed[0] > accel * dt[0] * (1 + 1e-6)) or np.any(speed[-1] > accel * dt[-1] * (1 + 1e-6))):
            rep.add("time", f"{traj.label}: starts or stops faster than the actuators can accelerate")
        # between the ramps every segment is at one of the three limits
        ramp = float(np.max(speed.max(axis=0) / accel)) if len(dt) else 0.0
        middle = (traj.t[:-1] >= ramp - 1e-6) & (traj.t[1:] <= traj.t[-1] - ramp + 1e-6)
        moving = (dt > 1.5e-3) & middle
        if np.any(np.max(load, axis=1)[moving] < 1 - 1e-6):
            rep.add("time", f"{traj.label}: a segment is slower than it needs to be")
        if not np.all(kin.within_strokes(traj.q, -1e-9)):
            rep.add("stroke", f"{traj.label}: a cylinder leaves its stroke")
    # phase 2: the cut
    cut_traj = plan.phase("cut")
    qc = dense(cut_traj)
    if np.ptp(qc[:, 0]) > 1e-9:
        rep.add("plane", "the swing angle changes during the cut")
    angles, tips = cutting_angles(machine, qc)
    cut = Cut(machine, base, float(qc[0, 0]), tips)
    edge = shell_points(machine, qc, base, np.array([-width / 2, 0.0, width / 2]))[:, 0]  # (M, 3 laterals, 3)
    below = edge[..., 2] - heights(case.target, edge[..., 0], edge[..., 1])
    if below.min() < -TARGET_TOL:
        rep.add("target", f"cutting edge {-below.min() * 100:.1f} cm below the target")
    tip_site = kin.tip_position(qc, base)
    ground_tip = np.array([cut.ground(case.current, tip_site[k], max(k - 1, 0)) for k in range(len(qc))]) - base.z
    in_soil = tips[:, 1] < ground_tip - 0.02
    moved = np.r_[False, np.linalg.norm(np.diff(tips, axis=0), axis=1) > 1e-3]
    bad = in_soil & moved & ((angles < lo - ANGLE_TOL) | (angles > hi + ANGLE_TOL))
    if bad.any():
        rep.add("cutting_angle", f"{bad.sum()} cut samples outside {np.degrees(lo):.0f}-{np.degrees(hi):.0f} deg "
                                 f"(worst {np.degrees(angles[bad]).round(1)[:3]})")
    arm_pts = box_points(machine, qc, base, ("cabin", "boom", "stick"))
    gap = np.array([np.min(arm_pts[k, :, 2] - cut.ground(case.current, arm_pts[k], k)) for k in range(len(qc))])
    if gap.min() < -GROUND_TOL:
        rep.add("arm_contact", f"boom/stick/house {-gap.min() * 100:.0f} cm below the ground during the cut")
    rep.volume = cut.volume(case.current, width)
    if not machine.holds_soil(qc[-1]):
        rep.add("spill", "the cut ends with a bucket that does not hold the soil")
    # phases 1, 3, 4, 5: collision, and no spilling in 3 and 4
    lat = np.array([-0.45 * width, 0.0, 0.45 * width])
    for name in ("approach", "lift", "convey", "dump"):
        q = dense(plan.phase(name))
        pts = np.concatenate([box_points(machine, q, base, ("cabin", "boom", "stick")),
                              shell_points(machine, q, base, lat).reshape(len(q), -1, 3)], axis=1)
        if name == "approach":
            ground = ground_heights(case.current, pts[..., 0], pts[..., 1])
        else:
            ground = cut.ground(case.current, pts)
        gap = (pts[..., 2] - ground).min(axis=1)
        if gap.min() < -GROUND_TOL:
            k = int(np.argmin(gap))
            rep.add("collision", f"{name}: {-gap.min() * 100:.0f} cm into the ground at sample {k}/{len(q)}")
        if name in ("lift", "convey") and not np.all(machine.holds_soil(q)):
            rep.add("spill", f"{name}: the bucket would spill")
    # tip grading: the edge follows the target
    profile = plan.profile
    if profile is not None and profile.kind.value == "tip_grading" and profile.grading.stop > profile.grading.start:
        g = profile.grading
        sub = Trajectory(cut_traj.t[g] - cut_traj.t[g.start], cut_traj.q[g])
        qg = dense(sub, 0.02)
        tip = kin.tip_position(qg, base)
        err = tip[:, 2] - heights(case.target, tip[:, 0], tip[:, 1])
        err = np.where(err > 0.0, np.maximum(err - toe_sag(case.target, base, tip), 0.0), err)
        rep.grading_error = float(np.abs(err).max())
        if rep.grading_error > GRADING_TOL:
            rep.add("grading", f"tip {rep.grading_error * 100:.1f} cm off the target while grading")
        ang, tips = cutting_angles(machine, cut_traj.q[g])
        dev = np.abs(ang[1:] - profile.cutting_angle)
        # over 90 % of the pass's length (knots crowd where the line bends: round a crest the bucket turns
        # about an edge that hardly moves, and the direction between knots a fraction of a millimetre apart
        # says nothing of the cut)
        step = np.linalg.norm(np.diff(tips, axis=0), axis=1)
        if np.sum(step * (dev <= np.radians(1.5))) < 0.9 * np.sum(step):
            # not one angle: a pass may turn its angle where the target bends (round a steep face's toe), and
            # nowhere else; measured on the target itself, not on the planner's grading line
            site = kin.tip_position(cut_traj.q[g], base)[1:]
            problem = turning_problem(machine, case.target, base, site, ang[1:], step)
            if problem:
                rep.add("grading", problem)
    return rep


#: How far either side of a point the target must keep its slope for the point to be on a straight stretch [m].
STRAIGHT_SPAN = 0.35


def turning_problem(machine, target, base: BasePose, site: np.ndarray, angle: np.ndarray,
                    step: np.ndarray) -> str | None:
    """What is wrong with a grading pass whose cutting angle changes (None: nothing): within the machine's
    cutting-angle range everywhere, changing by at most 3 deg between samples, and constant (within 1.5 deg
    over 90 % of their length) along each straight stretch of the target — where its slope along the radius
    is the same :data:`STRAIGHT_SPAN` before and after."""
    lo, hi = machine.spec.bucket.cutting_angle  # rad
    if angle.min() < lo - np.radians(0.5) or angle.max() > hi + np.radians(0.5):
        return (f"turning pass: cutting angle {np.degrees(angle.min()):.1f}-{np.degrees(angle.max()):.1f} deg, "
                f"outside the machine's {np.degrees(lo):.0f}-{np.degrees(hi):.0f} deg")
    jumps = np.abs(np.diff(angle))
    if jumps.size and jumps.max() > np.radians(3.0):
        return f"turning pass: the cutting angle jumps {np.degrees(jumps.max()):.1f} deg between samples"
    xy = site[:, :2]
    radial = xy - np.array([base.x, base.y])
    radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)

    def slope(offset: float) -> np.ndarray:
        a, b = xy + radial * (offset - 0.02), xy + radial * (offset + 0.02)
        return np.arctan2(heights(target, b[:, 0], b[:, 1]) - heights(target, a[:, 0], a[:, 1]), 0.04)

    straight = (np.abs(slope(-STRAIGHT_SPAN) - slope(0.0)) < np.radians(1.0)) \
        & (np.abs(slope(STRAIGHT_SPAN) - slope(0.0)) < np.radians(1.0))
    # each straight stretch: a run of straight samples
    edges = np.flatnonzero(np.diff(np.concatenate([[0], straight.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        run = slice(a, b)
        dev = np.abs(angle[run] - np.median(angle[run]))
        if np.sum(step[run] * (dev > np.radians(1.5))) > 0.1 * max(np.sum(step[run]), 1e-9) and np.sum(step[run]) > 0.1:
            return (f"turning pass: the cutting angle changes on a straight stretch of the target (up to "
                    f"{np.degrees(dev.max()):.1f} deg over {np.sum(step[run]):.2f} m)")
    return None


def toe_sag(target, base: BasePose, tip: np.ndarray) -> np.ndarray:
    """How far a grading pass may stand above the target where it bends up (a face's toe), per tip point.

    The planner rounds concave kinks of the target over :data:`TOE_ROUNDING` each side
    (docs/planning.md): the bucket's bottom plate cannot follow a sharp concave corner. A
    rounding never rises above the chord over that window, so the sag of the chord over the
    target there, measured along the radius from the base, bounds it (0 on straight and convex
    ground).
    """
    d = tip[:, :2] - np.array([base.x, base.y])
    u = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9) * TOE_ROUNDING
    ahead, behind = tip[:, :2] + u, tip[:, :2] - u
    chord = 0.5 * (heights(target, ahead[:, 0], ahead[:, 1]) + heights(target, behind[:, 0], behind[:, 1]))
    return np.maximum(chord - heights(target, tip[:, 0], tip[:, 1]), 0.0)


def soil_above_target(machine, case: Case, r_lo: float, r_hi: float) -> float:
    """Volume of soil above the target over the bucket width between two radii (true terrain)."""
    r = np.arange(r_lo, r_hi, 0.02)
    w = machine.spec.bucket.width
    lat = np.linspace(-w / 2, w / 2, 5)
    h = case.base.yaw + case.swing
    x = case.base.x + np.cos(h) * r[:, None] - np.sin(h) * lat[None, :]
    y = case.base.y + np.sin(h) * r[:, None] + np.cos(h) * lat[None, :]
    gap = ground_heights(case.current, x, y).mean(axis=1) - heights(case.target, x, y).max(axis=1)
    return float(np.clip(gap, 0.0, None).sum() * 0.02 * w)


# ---------------------------------------------------------------------- tests of the checker itself


@pytest.fixture(scope="module")
def planner(machine):
    from earthcut.plugins.planning.planner import ExcavationPlanner
    return ExcavationPlanner(machine)


def test_suite_has_fifty_varied_landscapes():
    suite = landscape_suite()
    assert len(suite) >= 50
    assert {c.family for c in suite} >= {"flat", "slope", "crater", "uneven"}
    assert len({(c.base.x, c.base.y, c.base.yaw) for c in suite}) >= 3
    assert len({c.name for c in suite}) == len(suite)


def test_checker_accepts_a_planned_cycle_and_catches_injected_violations(machine, planner):
    case = next(c for c in landscape_suite() if c.name == "flat-pit0.9-b0")
    plan = planner.plan_cycle(case.height_map(), case.target, case.base, case.swing, case.start_q(machine),
                              case.dump)
    assert plan.ok, plan.message
    assert check_plan(machine, case, plan).ok
    phases = list(plan.phases)

    def with_phase(i: int, traj: Trajectory):
        copy = list(phases)
        copy[i] = traj
        return type(plan)(plan.outcome, plan.message, plan.kind, plan.selection, plan.profile, tuple(copy))

    # the cut 1 m deeper: below the target
    cut = phases[1]
    q = cut.q.copy()
    deeper = machine.kinematics.ik(*(machine.kinematics.planar(q).tip - [0.0, 1.0]).T,
                                   machine.kinematics.planar(q).bucket_angle, q[:, 0]).q
    deep_plan = with_phase(1, Trajectory(cut.t, np.where(np.isfinite(deeper), deeper, q)))
    assert "target" in check_plan(machine, case, deep_plan).problems
    # convey with the bucket opened: spills
    convey = phases[3]
    spilled = convey.q.copy()
    spilled[:, 3] = machine.length_min[2]
    assert "spill" in check_plan(machine, case, with_phase(3, Trajectory(convey.t, spilled))).problems
    # approach straight through the ground
    approach = phases[0]
    mid = approach.q[[0, -1]].mean(axis=0)
    mid[1], mid[2] = machine.length_min[0], machine.length_max[1]  # boom down, stick out: the bucket digs in
    low = Trajectory(np.array([0.0, 5.0, 10.0]), np.stack([approach.q[0], mid, approach.q[-1]]))
    assert "collision" in check_plan(machine, case, with_phase(0, low)).problems
    # a reference twice as fast as allowed
    fast = Trajectory(approach.t / 2.0, approach.q, approach.label)
    assert "time" in check_plan(machine, case, with_phase(0, fast)).problems


def test_cut_ground_lowers_only_the_lane(machine):
    base = BasePose()
    tips = np.array([[8.0, 0.0], [7.5, -0.5], [6.0, -0.5], [5.5, 0.3]])
    cut = Cut(machine, base, 0.0, tips)
    flat = PlaneTerrain(kind="plane", height=0.0)
    points = np.array([[7.0, 0.0, 0.0], [7.0, 0.5, 0.0], [7.0, 1.0, 0.0], [9.0, 0.0, 0.0]])
    ground = cut.ground(flat, points)
    assert ground[0] == pytest.approx(-0.5, abs=0.02)
    assert ground[1] == pytest.approx(-0.5, abs=0.02)
    assert ground[2] == 0.0 and ground[3] == 0.0
    # the trace between (7.5, -0.5) and (6.0, -0.5) is a 1.5 m x 0.5 m rectangle, the ramps two triangles
    expected = (0.5 * 1.5 + 0.5 * 0.5 * 0.5 + 0.5 * 0.5 * 0.5 * (0.5 / 0.8)) * machine.spec.bucket.width
    assert cut.volume(flat, machine.spec.bucket.width) == pytest.approx(expected, rel=0.05)
