"""Machine-model benchmark: forward kinematics and Jacobians in bulk (planners evaluate 100k+), and the
per-tick zone check of ``WithinWorkspace?`` (the body boxes at one pose, their stopping margins and
their clearance to an exclusion zone, an overhead line and a buried service), beside the body boxes
alone as its reference; and ``AreaClear?``'s intrusion check of one tick's scans (``model.intrusion_check_ms``: two
LiDARs' revolutions, 70k points of ground, the machine and a person, classified and clustered with the persistence
grid), beside the body-box test of the same points (``model.body_box_rejection_70k_ms``) as its reference; and the
reach table's rows the mission checks fill (``model.reach_rows_30_ms``) and the workspace figures."""

from __future__ import annotations

import numpy as np

from earthcut.bench import timed
from earthcut.model import load_machine
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.intrusion import IntrusionWatch
from earthcut.model.stopping import stopping_margins
from earthcut.model.workspace import WorkspaceSampler
from earthcut.model.zones import BuriedService, ExclusionZone, OverheadLine, SiteZones, intrusions


def run(quick: bool = False) -> dict[str, float]:
    machine = load_machine()
    kin = machine.kinematics
    rng = np.random.default_rng(0)
    n = 100_000
    q = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(machine.length_min, machine.length_max, (n, 3))])
    repeats = 5 if quick else 30
    fk_jac_med, fk_jac_p99, _ = timed(lambda: kin.tip_jacobian(q), repeats)
    fk_med, fk_p99, _ = timed(lambda: kin.planar(q), repeats)
    theta = kin.joint_angles(q)

    def fk_ik_roundtrip() -> None:
        pose = kin.planar(q)
        kin.ik(*pose.tip.T, pose.bucket_angle)

    ik_med, _, _ = timed(fk_ik_roundtrip, max(repeats // 3, 2))
    boxes = machine.body_boxes(q[0])
    points = rng.uniform([-20, -20, -2], [20, 20, 8], (130_000, 3))
    reject_med, reject_p99, _ = timed(lambda: boxes.contains(points), repeats)
    zones = SiteZones(exclusions=(ExclusionZone("skip", np.array([[-5.5, -6.8], [-3.0, -6.8], [-3.0, -4.5],
                                                                  [-5.5, -4.5]])),),
                      lines=(OverheadLine("line", np.array([[6.5, -15.0, 17.0], [6.5, 15.0, 17.0]]), 4.0),),
                      services=(BuriedService("pipe", np.array([[5.0, -1.0], [9.0, -1.0], [9.0, 1.0], [5.0, 1.0]]),
                                              1.5),))
    pose = q[0]

    def zone_check() -> None:
        at = machine.body_boxes(pose)
        intrusions(zones, at, stopping_margins(machine, pose, boxes=at),
                   stopping_margins(machine, pose, boxes=at, vertical=True))

    ticks = 50 if quick else 300
    zone_med, zone_p99, _ = timed(zone_check, ticks)
    box_med, _, _ = timed(lambda: machine.body_boxes(pose), ticks)
    intrusion_med, intrusion_p99, scan_reject_med = intrusion_check(machine, rng, ticks)
    # the reach table's rows as the mission checks fill them (30 heights 0.1 m apart) and the spec-sheet figures,
    # each on a fresh sampler (the machine's: 200 x 200 boom and stick angles; the figures' 400 x 400)
    heights = np.arange(30) * 0.1 - 1.0
    reach_med, reach_p99, _ = timed(lambda: WorkspaceSampler(kin, 200).reach_at_height(heights), repeats)
    figures_med, _, _ = timed(lambda: WorkspaceSampler(kin).figures(), max(repeats // 3, 2))
    return {
        "model.fk_jacobian_100k_ms": fk_jac_med,
        "model.fk_jacobian_100k_p99_ms": fk_jac_p99,
        "model.fk_planar_100k_ms": fk_med,
        "model.fk_planar_100k_p99_ms": fk_p99,
        "model.fk_ik_roundtrip_100k_ms": ik_med,
        "model.cylinder_lengths_of_angles_100k_ms": timed(lambda: kin.cylinder_lengths(theta), repeats)[0],
        "model.body_box_rejection_130k_ms": reject_med,
        "model.body_box_rejection_130k_p99_ms": reject_p99,
        "model.zone_check_tick_ms": zone_med,
        "model.zone_check_tick_p99_ms": zone_p99,
        "model.body_boxes_one_pose_ms": box_med,
        "model.intrusion_check_ms": intrusion_med,
        "model.intrusion_check_p99_ms": intrusion_p99,
        "model.body_box_rejection_70k_ms": scan_reject_med,
        "model.reach_rows_30_ms": reach_med,
        "model.reach_rows_30_p99_ms": reach_p99,
        "model.workspace_figures_ms": figures_med,
    }


def intrusion_check(machine, rng: np.random.Generator, ticks: int) -> tuple[float, float, float]:
    """``IntrusionWatch.update`` on a tick's 70k points (the machine swinging at 25 deg/s, a person in the envelope),
    median and p99 [ms], and the body-box test of the same points, median [ms]."""
    q = np.array([0.3, *(machine.length_min + machine.length_max) / 2.0])
    base = BasePose()
    boxes = machine.body_boxes(q, base)
    ground = np.column_stack([rng.uniform(-25, 25, (60_000, 2)), 0.02 * rng.standard_normal(60_000)])
    own = np.concatenate([c + (rng.uniform(-1, 1, (1_000, 3)) * h) @ r.T
                          for c, r, h in zip(boxes.centres, boxes.rotations, boxes.half_extents)])
    person = np.array([9.0, 3.0, 0.9]) + rng.uniform(-1, 1, (300, 3)) * [0.3, 0.3, 0.9]
    points = np.concatenate([ground, own, person])[:70_000]
    grid = GridSpec.covering((-30.0, 30.0), (-30.0, 30.0), 0.2)
    estimate = HeightMap(grid, np.zeros(grid.shape))
    watch = IntrusionWatch(machine)
    rates = np.array([np.radians(25.0), 0.0, 0.0, 0.0])
    clock = iter(np.arange(0.0, 1e6, 0.1))
    watch.update(next(clock), points, q, base, rates, estimate)  # the first map taken in, the grids built
    med, p99, _ = timed(lambda: watch.update(next(clock), points, q, base, rates, estimate), ticks)
    reject, _, _ = timed(lambda: boxes.contains(points), ticks)
    return med, p99, reject
