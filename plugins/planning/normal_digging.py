"""The normal digging profile: a bucketful from the point of attack toward the cabin.

Sets up the DFS of :mod:`.cut_search` (paper VI-A):

* the *soil stretch* a pass can work, from the point of attack toward the cabin while
  the ground stays above the threshold and does not drop away (:func:`soil_region`);
* the volume to aim for: the bucket's capacity when the stretch holds
  :data:`ENOUGH_SOIL` bucketfuls above the floor, otherwise 45 % of what it holds, and
  the accepted band around it;
* the radius where the drag should end so that a cut of about ``preferred_depth``
  (plus the curl-out) collects it, and the latest radius to curl out at;
* attack poses: the tip on the highest ground across the bucket width at the point of
  attack, the bottom plate at the nominal cutting angle to each configured first move
  into the ground (:func:`attack_poses`).

The search runs from each attack pose in turn and, when a cut misses the band, once
more with the planned end of the drag moved by :data:`CORRECTION_STEP`; the first cut
in the band wins, else the valid cut closest to the aim (if it is worth a cycle).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .arm import ArmModel
from .config import PlannerConfig
from .cut_search import CutGoal, CutSearch, curl_area
from .excavation_plane import ExcavationPlane
from .results import DiggingProfile, ProfileKind

FloatArray = NDArray[np.float64]

#: Room the curl-out needs toward the cabin beyond the end of the drag [m].
CURL_ROOM = 1.0
#: Bucketfuls of soil a pass's region must hold for the pass to aim at a full bucket.
ENOUGH_SOIL = 2.5
#: How far a rerun moves the planned end of the drag [m].
CORRECTION_STEP = 0.5
#: Longest lead-in in front of a stretch's toe that attack poses may start from [m].
LEAD_IN = 0.8
#: How far below the point of attack a lead-in starts, so that the bucket meets the toe at depth [m].
LEAD_DEPTH = 0.1


@dataclass(frozen=True)
class ProfileAttempt:
    """A profile, or why there is none."""

    profile: DiggingProfile | None
    reason: str


def make_search(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig) -> CutSearch:
    return CutSearch(arm, plane, config.dfs_step, arm_clearance=config.arm_clearance,
                     exit_clearance=config.exit_clearance, cutting_margin=config.cutting_angle_margin,
                     nominal_cutting=config.cutting_angle_nominal,
                     spill_margin=max(config.spill_margin, config.end_hold_margin),
                     exit_tilt=config.exit_tilt,
                     volume_weight=config.volume_weight, power_weight=config.power_weight)


def soil_region(plane: ExcavationPlane, attack_r: float, r_near: float, dip: float,
                gap: float = 0.3) -> NDArray[np.intp]:
    """Bins a pass from ``attack_r`` can work in one cut.

    From the attack toward the cabin while the ground is above the threshold line and
    not more than ``dip`` below the highest ground seen so far in the pass (dips shorter
    than ``gap`` bridged), not nearer than ``r_near``. Where the ground drops away — a
    bank face, a crater's rim — the bucket would come out of the soil, so the pass has
    to curl out before it.
    """
    k = int(min(plane.bin_of(attack_r), len(plane.r) - 1))
    lo = int(plane.bin_of(r_near))
    idx = np.arange(k, lo - 1, -1)
    if idx.size == 0:
        return np.array([k])
    ground = plane.current[idx]
    excess = ground - plane.target[idx]  # soil depth over the target: down a rising face the ground drops, it does not
    workable = (ground > plane.threshold[idx]) & (excess >= np.maximum.accumulate(excess) - dip)
    # the region ends where more than `gap` of unworkable bins follow one another
    window = max(int(round(gap / plane.dr)), 1) + 1
    end = len(idx)
    if len(idx) >= window:
        runs = np.flatnonzero(np.convolve((~workable).astype(int), np.ones(window, dtype=int), "valid") == window)
        end = int(runs[0]) if runs.size else end
    good = np.flatnonzero(workable[:max(end, 1)])
    last = int(idx[good[-1]]) if good.size else k
    return np.arange(last, k + 1)


def plan_goal(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, attack_r: float,
              r_near: float) -> CutGoal | None:
    """Aim, band, planned end of the drag and latest curl radius for a cut starting at ``attack_r``.

    The pass aims at the bucket's capacity when its soil region holds at least
    :data:`ENOUGH_SOIL` bucketfuls above the floor ("enough soil"); otherwise at 45 % of
    what the region holds.
    """
    capacity, width = arm.machine.bucket_capacity, arm.width
    floor = plane.target + config.floor_margin
    excess = np.clip(plane.current - floor, 0.0, None)
    region = soil_region(plane, attack_r, r_near, config.preferred_depth)
    available = float(excess[region].sum() * plane.dr * width)
    if region.size < 2 or available <= 1e-3:
        return None
    lo, hi = config.fill_band
    if available >= ENOUGH_SOIL * capacity:
        aim, v_lo = capacity, lo * capacity
    else:
        aim = min(0.45 * available, capacity)
        v_lo = config.low_soil_fraction * aim
    v_hi = hi * capacity
    r_soil_end = float(plane.r[region[0]])
    r_curl = max(r_soil_end + 0.5, r_near + CURL_ROOM)
    drag = region[plane.r[region] >= r_curl]
    if drag.size == 0:
        drag = region[-1:]
    ex = np.minimum(excess[drag], config.max_depth)
    radius = float(arm.lengths[2])
    r_end = float(plane.r[drag[0]])
    for depth in np.arange(config.preferred_depth, config.max_depth + 1e-9, 0.1):
        # the curl out collects its share; the first move into the ground leaves a wedge uncut
        need = aim / width - float(curl_area(depth, radius)) + 0.5 * depth * depth
        cum = np.cumsum(np.minimum(ex, depth)[::-1]) * plane.dr  # from the attack toward the cabin
        reached = np.flatnonzero(cum >= need)
        if reached.size:
            r_end = float(plane.r[drag[::-1][reached[0]]])
            break
    return CutGoal(aim=aim, v_lo=v_lo, v_hi=v_hi, r_end=r_end, r_curl=r_curl, floor_margin=config.floor_margin,
                   drag_bins=drag, excess=ex)


def attack_poses(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, attack: tuple[float, float],
                 swing: float, back_off: float = 2.0, rank_cost: float = 0.3,
                 lead_in: float = LEAD_IN) -> list[FloatArray]:
    """Valid configurations with the tip on the current ground at the point of attack, best first.

    Each penetration angle of the config is tried at the point of attack and, where the
    bucket cannot take that pose (at the edge of the workspace), at points sliding
    toward the cabin along the current line up to ``back_off``. Close to the machine
    sliding in only makes it worse: the stick is pulled in and the bucket cannot open far
    enough to point its bottom plate into the ground. An angle with no pose on that side
    is then tried on a *lead-in* in front of the stretch — points up to ``lead_in`` away
    from the cabin on ground already worked below the threshold (but above the floor),
    from where the bucket enters the stretch's toe at depth instead of riding up its face.
    One pose per angle, ranked by distance slid plus ``rank_cost`` per place in the
    config's order.
    """
    kin = arm.machine.kinematics
    beta = np.asarray(config.penetration_angles, dtype=float)
    phi = arm.bucket_angle_for(np.pi + beta, config.cutting_angle_nominal)
    slide = np.arange(0.0, back_off + 1e-9, plane.dr)
    ahead = _lead_in(plane, config, attack, lead_in)
    offset = np.concatenate([-slide, ahead])  # radius offsets from the point of attack
    radii = attack[0] + offset
    heights = np.where(offset == 0.0, attack[1], plane.at(plane.current_max, radii))
    rr, pp = np.meshgrid(radii, phi, indexing="ij")
    zz = np.broadcast_to(heights[:, None], rr.shape)
    result = kin.ik(rr, zz, pp, swing)
    valid = result.ok.copy()
    valid[valid] = _attack_valid(arm, plane, config, result.q[valid])
    inward, outward = np.arange(len(slide)), len(slide) + np.arange(len(ahead))
    ranked = []
    for j in range(len(beta)):  # per penetration angle: the valid pose nearest the point of attack
        for side in (inward, outward):  # toward the cabin first; the lead-in only where that side has none
            found = side[valid[side, j]]
            if found.size:
                i = int(found[0])
                ranked.append((float(abs(offset[i])) + rank_cost * j, j, result.q[i, j]))
                break
    return [q for _, _, q in sorted(ranked, key=lambda item: item[:2])]


def _lead_in(plane: ExcavationPlane, config: PlannerConfig, attack: tuple[float, float], length: float) -> FloatArray:
    """Radius offsets (> 0, away from the cabin) of lead-in points in front of a stretch's toe.

    Along the contiguous run of bins beyond the point of attack where the ground is below
    the threshold (already worked) and at least ``floor_margin`` + 5 cm above the target
    (the tip can stand there and still dig down), no longer than ``length``: the points
    where the ground lies :data:`LEAD_DEPTH` or more below the point of attack, so that
    the bucket meets the toe that deep.
    """
    offset = np.arange(plane.dr, length + 1e-9, plane.dr)
    r = attack[0] + offset
    ground = plane.at(plane.current, r)
    ok = (ground < plane.at(plane.threshold, r)) & (ground > plane.at(plane.target, r) + config.floor_margin + 0.05)
    ok &= r < plane.r[-1]
    stop = np.flatnonzero(~ok)
    run = slice(0, int(stop[0]) if stop.size else len(offset))
    return offset[run][ground[run] <= attack[1] - LEAD_DEPTH]


def _attack_valid(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, q: FloatArray) -> NDArray[np.bool_]:
    """Per configuration ``(N, 4)``: shell above the target and not buried behind the edge; boom and stick
    clear of the ground."""
    pose = arm.pose_of(q)
    sr, sz = arm.bucket_points(pose)
    ok = np.all(sz >= plane.at(plane.target, sr) - 1e-9, axis=1)
    ok &= np.all(sz[:, 1:] >= plane.at(plane.current_max, sr[:, 1:]) - 0.05, axis=1)
    for part in ("boom", "stick"):
        pr, pz = arm.part_points(pose, part)
        ok &= np.all(pz >= plane.at(plane.current_max, pr) + config.arm_clearance, axis=1)
    return ok


def plan_normal_digging(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, attack: tuple[float, float],
                        r_near: float) -> ProfileAttempt:
    """Normal digging profile from the point of attack, or the reason there is none."""
    goal = plan_goal(arm, plane, config, attack[0], r_near)
    if goal is None:
        return ProfileAttempt(None, "no soil above the floor between the point of attack and the nearest radius")
    poses = attack_poses(arm, plane, config, attack, plane.swing)
    if not poses:
        return ProfileAttempt(None, f"no valid attack pose at r = {attack[0]:.2f} m, z = {attack[1]:.2f} m")
    search = make_search(arm, plane, config)
    expansions = 0
    fallback = None
    reason = ""
    for q0 in poses[:config.dfs_attempts]:
        steered = goal
        for _ in range(config.dfs_corrections + 1):
            if expansions >= config.dfs_total_budget:
                break
            result = search.run(q0, steered, budget=config.dfs_budget)
            expansions += result.expansions
            if result.q is None:
                reason = result.reason
                break
            in_band = goal.v_lo <= result.volume <= goal.v_hi
            profile = DiggingProfile(ProfileKind.NORMAL, result.q, result.tip, result.volume, result.envelope,
                                     expansions, in_band, goal.aim)
            if in_band:
                return ProfileAttempt(profile, "ok")
            if fallback is None or abs(profile.volume - goal.aim) < abs(fallback.volume - goal.aim):
                fallback = profile
            reason = result.reason
            # steer: a longer drag when the cut came out short, a shorter one when it overfilled (fixed
            # steps: on rough ground the volume does not follow the drag length smoothly)
            shift = CORRECTION_STEP if result.volume < goal.v_lo else -CORRECTION_STEP
            r_end = float(np.clip(steered.r_end - shift, goal.r_curl, attack[0]))
            steered = replace(steered, r_end=r_end)
    # no cut in the band: the best exit found is still a valid cut, if it is worth a cycle
    if fallback is not None and fallback.volume >= 0.5 * goal.v_lo:
        return ProfileAttempt(DiggingProfile(fallback.kind, fallback.q, fallback.tip, fallback.volume,
                                             fallback.envelope, expansions, False, goal.aim), reason)
    return ProfileAttempt(None, reason or "no feasible cut")
