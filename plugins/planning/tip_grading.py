"""The tip-grading profile: the cutting edge pulled toward the cabin along the target (paper Fig. 7).

The pass starts at the farthest reachable point of the target line that still needs
grading (ground more than ``done_tolerance`` above it; the paper's "farthest
reachable point" when the whole line does), after a short straight entry ramp from
the current ground. Along ramp and target the bucket keeps one constant cutting
angle to the tip's travel direction; the tip follows the *grading line*, the target
raised by the grading offset with its kinks rounded so that the bucket can turn with
it (:mod:`.grading_line`). Each configured angle gives candidate passes — runs of
bins where the pose is feasible (inverse kinematics, shell above the target, boom and
stick clear of the ground; :mod:`.grading_poses`), each entered as far out as its
ramp allows — and the pass that takes the most of the soil still above the target
wins, then the longer one. The ramp descends at ``entry_angle`` to the line, or as
steeply as the cutting angle allows when a gentler ramp would have to start out of
reach; a start that no ramp comes down to from above the ground is no start. When no
pass takes anything, the answer says so (the rest cannot be graded from this base).
The pass ends at the nearest worked radius, at the first infeasible point (moved back
to where the line is straight, not half-way round a bend), or where the swept volume
reaches the bucket's limit; then the bucket curls out (constructed, the DFS of
:mod:`.cut_search` as the fallback) without going below the target.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.frames import wrap_angle

from .arm import ArmModel
from .config import PlannerConfig
from .cut_search import CutGoal, CutSearch
from .excavation_plane import ExcavationPlane
from .grading_line import grading_line, incline
from .grading_poses import clear_of_ground, entry_ramp, feasible, out_of_bend, ramp_angles, through_bends
from .normal_digging import ProfileAttempt
from .results import DiggingProfile, ProfileKind
from .swept_volume import path_envelope, removed_area
from .turning_pass import turning_pass

FloatArray = NDArray[np.float64]

#: How far the interpolated tip may stray from the intended pass between knots [m]. Round a bend the
#: knots are a few millimetres apart, so a looser tolerance would swing the direction of travel (and
#: with it the cutting angle) by tens of degrees between them.
REFINE_TOL = 0.0005


def refine(arm: ArmModel, q: FloatArray, tip: FloatArray, phi: FloatArray, swing: float, tol: float = 0.003,
           rounds: int = 4) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Insert knots where linear interpolation in cylinder space strays from the intended tip path.

    ``q``, ``tip``, ``phi``: knots, their intended tip points and bucket angles. A segment
    whose configuration midpoint puts the tip more than ``tol`` from the intended
    midpoint gets an inverse-kinematics knot there (its bucket angle the mean of the ends).
    """
    for _ in range(rounds):
        mid_q = 0.5 * (q[1:] + q[:-1])
        mid_tip = 0.5 * (tip[1:] + tip[:-1])
        stray = np.linalg.norm(arm.pose_of(mid_q).tip - mid_tip, axis=1) > tol
        if not stray.any():
            break
        mid_phi = phi[:-1] + 0.5 * wrap_angle(phi[1:] - phi[:-1])
        fix = np.flatnonzero(stray)
        result = arm.machine.kinematics.ik(mid_tip[fix, 0], mid_tip[fix, 1], mid_phi[fix], swing)
        fix = fix[result.ok]
        if fix.size == 0:
            break
        order = np.argsort(np.concatenate([np.arange(len(q)), fix + 0.5]), kind="stable")
        q = np.concatenate([q, result.q[result.ok]])[order]
        tip = np.concatenate([tip, mid_tip[fix]])[order]
        phi = np.concatenate([phi, mid_phi[fix]])[order]
    return q, tip, phi


#: Bucket angle the curl-out after a grading pass rotates to (opening close to straight up) [rad].
HOLD_ANGLE = np.radians(-165.0)


def curl_out(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, q_end: FloatArray,
             travel: float) -> FloatArray | None:
    """Curl the bucket out at the end of a grading pass, the tip never below the target.

    A: the edge keeps to the line (direction ``travel``, at least the grading offset above
    the target) while the bucket curls until a pure rotation about the bucket pin would
    lift the tip (the cutting angle falls from the pass's angle toward the ~29 deg of a
    pure curl; the heel stays above the edge).
    B: pure rotation about the now fixed bucket pin up to :data:`HOLD_ANGLE`: the tip rises
    along an arc at a constant cutting angle and the shell stays inside the arc.
    Returns the configurations (first one excluded) or None if a pose is infeasible.
    """
    kin = arm.machine.kinematics
    pose = arm.pose_of(q_end)
    tip, phi0 = pose.tip[0], float(pose.bucket_angle[0])
    swing = float(q_end[0])
    # a pure curl moves the tip along the angle phi - 90 deg (phi decreasing); it rises off the line once
    # that direction is at least 5 deg above the travel direction: phi <= travel + 85 deg (same branch)
    ahead = max(float(wrap_angle(phi0 - (float(travel) + np.radians(85.0)))), 0.0)
    phi_a = phi0 - ahead
    length = 0.5 * (phi0 - phi_a)  # [m] along the line: 0.5 m per radian the bucket curls
    steps_a = int(np.ceil(length / (2 * plane.dr)))
    parts = []
    if steps_a:
        s = np.arange(1, steps_a + 1) / steps_a
        r = tip[0] + np.cos(travel) * length * s
        z = tip[1] + np.sin(travel) * length * s
        z = np.maximum(z, plane.at(plane.target, r) + config.grading_offset)
        phis = phi0 + (phi_a - phi0) * s
        result = kin.ik(r, z, phis, swing)
        if not result.ok.all():
            return None
        # knots where the interpolation between them would take the tip off the line (and the cutting
        # angle with it: the bucket turns fast here)
        knots, _, _ = refine(arm, np.concatenate([q_end[None], result.q]),
                             np.concatenate([tip[None], np.column_stack([r, z])]), np.concatenate([[phi0], phis]),
                             swing)
        parts.append(knots[1:])
        q_b0 = result.q[-1]
    else:
        q_b0 = q_end
    # B: bucket cylinder only (boom and stick fixed): rotate to the holding angle
    theta = arm.joint_angles(q_b0[1:])
    start_phi = float(np.sum(theta))
    n_b = max(int(np.ceil(abs(start_phi - HOLD_ANGLE) / np.radians(3.0))), 1)
    phis = start_phi + (HOLD_ANGLE - start_phi) * np.arange(1, n_b + 1) / n_b
    thetas = np.tile(theta, (n_b, 1))
    thetas[:, 2] = phis - theta[0] - theta[1]
    lengths = kin.cylinder_lengths(np.column_stack([np.full(n_b, swing), thetas]))
    if not np.all(kin.within_strokes(lengths)):
        return None
    _, closable = arm.machine.geometry.bucket_linkage.angle_checked(lengths[:, 3])
    if not closable.all():
        return None
    parts.append(lengths)
    path = np.concatenate(parts)
    # the poses must keep the tip on or above the target, the shell above it and the arm clear
    check = arm.pose_of(path)
    if np.any(check.tip[:, 1] < plane.at(plane.target, check.tip[:, 0]) - 1e-6):
        return None
    return path if clear_of_ground(arm, plane, config, check).all() else None


#: Tilt of the opening from straight up at which a bucket holds nothing any more [rad] ([E]: with its mouth
#: 30 deg below horizontal the load has slid out of a general-purpose bucket).
EMPTY_TILT = np.radians(120.0)
#: Slope of the line beyond which soil poured onto it runs down to its toe [rad] ([E] loose soil stands at 30-40 deg).
LOOSE_SLOPE = np.radians(30.0)
#: How far below the mapped ground the edge counts as cutting (a tilted bucket holds what it drags through soil) [m].
IN_SOIL = 0.01
#: The same on a face steeper than loose soil stands, where what pours runs down to the toe [m]: the map's error on
#: a face (2-3 cm) and the tracking error (mean 5-7 mm, peaks 3 cm) on top of :data:`IN_SOIL`. At 1 cm a finishing
#: pass went on down a face whose last centimetres the map overstated, and the simulator's bucket, out of the soil,
#: poured 0.07-0.09 m^3 onto it three times in one slope45 finishing run.
FACE_IN_SOIL = 0.03
#: What a bucket may hold beyond its tilt's share where it is within :data:`FACE_IN_SOIL` of a face's surface [m^3]:
#: the shavings of a shallow entry down a batter are no risk; 20 litres spread on a 1.45 m wide toe is ~5 cm.
POUR_RISK = 0.02
#: Soil a bucket must hold beyond what its tilt keeps for a pour to count [m^3]: an (all but) empty bucket tilted
#: past the spill angle pours nothing (a pass entered down a batter starts so, its first knots holding ~0).
POUR_MIN = 0.001


def holding(arm: ArmModel, bucket_angle: ArrayLike, capacity: float) -> FloatArray:
    """Soil [m^3] a bucket out of the soil holds at a posture: all of it within the spill angle, then linearly
    less down to nothing at :data:`EMPTY_TILT` of the opening from straight up."""
    tilt = np.arccos(np.clip(arm.opening_up(bucket_angle), -1.0, 1.0))
    return capacity * np.clip((EMPTY_TILT - tilt) / (EMPTY_TILT - arm.spill_angle), 0.0, 1.0)


def pour_excess(arm: ArmModel, plane: ExcavationPlane, path: FloatArray, tip: FloatArray,
                volumes: FloatArray, capacity: float, in_soil: float = IN_SOIL) -> FloatArray:
    """Per knot: what the bucket holds beyond what it keeps tilted as it is, where it is out of the soil
    (the edge on ground already at its height, nothing to cut under it) [m^3]; 0 in the soil, where the
    bucket drags its load along and keeps it. ``volumes``: what it holds at each knot; ``in_soil``: how far below
    the mapped ground the edge must be to count as in it."""
    pose = arm.pose_of(path)
    ground = plane.at(plane.current_max, tip[:, 0])
    out_of_soil = tip[:, 1] >= ground - in_soil
    return np.where(out_of_soil, np.clip(volumes - holding(arm, pose.bucket_angle, capacity), 0.0, None), 0.0)


def would_pour(arm: ArmModel, plane: ExcavationPlane, path: FloatArray, tip: FloatArray, volumes: FloatArray,
               capacity: float, travel: FloatArray) -> NDArray[np.bool_]:
    """Per knot of a pass: the bucket would pour out some of what it holds, and the soil would run away.

    Out of the soil, with more in it than it holds tilted as it is (:func:`pour_excess`; by
    :data:`POUR_MIN` or more, or by :data:`POUR_RISK` with the edge within :data:`FACE_IN_SOIL` of the surface), where the line is a face steeper than loose soil stands
    (:data:`LOOSE_SLOPE`): round the crest of a face the bucket turns down with the line, and what it
    collected on the bench would fall down the face to its toe. (On a floor what pours over the edge
    lands in front of it, where the pass collects it again.) The pass ends before that (and curls
    out); the face gets a pass of its own. ``travel``: the line's direction of travel per plane bin.
    """
    face = incline(travel[plane.bin_of(tip[:, 0])]) > LOOSE_SLOPE
    risky = pour_excess(arm, plane, path, tip, volumes, capacity, FACE_IN_SOIL) > POUR_RISK
    return face & (risky | (pour_excess(arm, plane, path, tip, volumes, capacity) > POUR_MIN))


#: Soil above the "done" line (target + done tolerance) a pass must take to be worth a cycle [m^3].
MIN_PROGRESS = 0.01

#: Reason given when what is left above the target lies where no grading pass reaches.
UNREACHABLE_REST = "the soil left above the target lies where no grading pass reaches from this base"


def _progress(plane: ExcavationPlane, config: PlannerConfig, envelope: FloatArray, width: float) -> float:
    """Soil above the "done" line (target + done tolerance) a cut with this envelope takes [m^3]."""
    done = plane.target + config.done_tolerance
    return float(np.clip(plane.current - np.maximum(envelope, done), 0.0, None).sum() * plane.dr * width)


#: How far nearer than where a pass would pour the next one is entered [m].
POUR_CLEARANCE = 0.2
#: How far back along a pass [knots] its curl-out is tried from: first at its end, then earlier, where the
#: edge is still in the soil as the bucket turns (a bucket curled out of the soil past its spill angle
#: pours; at a crest the soil runs down the face).
CURL_BACK_OFF = (0, 10, 25, 40)
#: Soil [m^2 of the plane] a turning pass must take beyond the best constant-angle one to be chosen instead
#: (0.03 m^3 over the bucket width): where one angle does the job the bucket keeps it.
TURNING_GAIN = 0.02
#: Passes tried after the first, each entered nearer than where the one before would pour.
MAX_NEARER_PASSES = 2


def plan_tip_grading(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, search: CutSearch,
                     r_near: float, r_far: float) -> ProfileAttempt:
    """Tip-grading profile over the worked interval ``[r_near, r_far]``.

    A pass ends where the bucket, out of the soil and turning down a face (below a crest, or the
    batter beyond the share where a pass entered farthest out starts), would pour what it holds
    (:func:`would_pour`), or where it would leave the soil holding more than it keeps (at the top of
    a steep face the bucket tilts too far to keep much). When that leaves it too little to be worth a
    cycle — a pass entered on a finished bench that must end as it turns down the face below — the
    soil nearer gets a pass of its own: the interval ends :data:`POUR_CLEARANCE` short of where the
    pass had to end and the pass is planned again (entered on the face itself).
    """
    attempt, ended_at = _grading_pass(arm, plane, config, search, r_near, r_far)
    for _ in range(MAX_NEARER_PASSES):
        if attempt.profile is not None or attempt.reason != UNREACHABLE_REST or ended_at is None:
            break
        r_far = min(ended_at, r_far) - POUR_CLEARANCE
        if r_far - r_near < 3 * plane.dr:
            break
        attempt, ended_at = _grading_pass(arm, plane, config, search, r_near, r_far)
    return attempt


def _grading_pass(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, search: CutSearch,
                  r_near: float, r_far: float) -> tuple[ProfileAttempt, float | None]:
    """One pass over ``[r_near, r_far]``, and, when it had to end early, the radius where (lest the bucket pour,
    or, for a pass that then takes too little, where the bucket would leave the soil over-full; None: it did
    not)."""
    capacity = arm.machine.bucket_capacity
    v_hi = config.fill_band[1] * capacity
    swing = plane.swing
    bins = np.flatnonzero((plane.r >= r_near) & (plane.r <= r_far))
    if bins.size < 3:
        return ProfileAttempt(None, "worked interval too short for a grading pass"), None
    excess = plane.current - plane.target
    todo = bins[excess[bins] > config.done_tolerance]
    if todo.size == 0:
        return ProfileAttempt(None, "nothing above the target to grade"), None
    # the tip follows the target raised by the grading offset, kinks rounded (see :mod:`.grading_line`)
    line, line_travel = grading_line(plane, config.grading_offset, toe=config.toe_rounding)
    r, t, travel = plane.r[bins], line[bins], line_travel[bins]
    lead = int(round(0.2 / plane.dr))
    first = min(int(np.searchsorted(bins, todo[-1])) + lead, len(bins) - 1)  # index into bins
    cut_lo = arm.cutting_range[0] + config.cutting_angle_margin
    # soil each bin still holds above the grading line (what a pass over it would take)
    owed = np.clip(excess[bins] - max(config.done_tolerance, config.grading_offset), 0.0, None)
    best = None
    for alpha in config.grading_angles:
        q, ok = feasible(arm, plane, config, r, t, arm.bucket_angle_for(travel, alpha), swing)
        ramps = ramp_angles(config, alpha, cut_lo)
        # every run of feasible bins is a candidate pass, entered as far out as its ramp allows: starts are
        # tried from the far end inward, every third bin (how far a ramp reaches depends on the ground there)
        idx = np.flatnonzero(ok[:first + 1])
        for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []:
            run = run[run >= out_of_bend(line_travel, bins, run)]
            stop = int(run[0])
            tries = np.arange(len(run) - 1, -1, -3)[:20]
            found = None
            for j in tries:
                entry = entry_ramp(arm, plane, config, float(r[run[j]]), float(t[run[j]]), alpha, ramps, swing,
                                   float(incline(travel[run[j]])))
                if entry is not None:
                    found = (int(j), entry)
                    break
            if found is None:
                continue
            j, entry = found
            start = int(run[j])
            covered = float(owed[stop:start + 1].sum() * plane.dr)
            candidate = (covered, float(r[start] - r[stop]), alpha,
                         np.concatenate([entry, q[stop:start + 1][::-1]]), len(entry), r[stop:start + 1][::-1])
            # a finishing pass should take as much of what is left as it can; then the longer pass wins
            if best is None or (candidate[0], candidate[1]) > (best[0] + 1e-4, best[1] + 0.3):
                best = candidate
        if best is not None and best[0] >= float(owed.sum() * plane.dr) - 1e-4:
            break  # this pass takes everything that is left
    if best is None or best[0] < float(owed[:first + 1].sum() * plane.dr) - 1e-4:
        # no one angle gets round everything (the toe of a steep face): a pass that turns its angle may
        turning = turning_pass(arm, plane, config, r, t, travel, owed, first, swing, line_travel, bins, cut_lo,
                               to_beat=(best[0] if best is not None else 0.0) + TURNING_GAIN)
        if turning is not None and (best is None or turning.covered > best[0] + TURNING_GAIN):
            best = (turning.covered, turning.length, turning.alpha, turning.path, turning.n_ramp, turning.radii)
    if best is None:
        return ProfileAttempt(None, "no constant-cutting-angle pass along the target is feasible"), None
    if best[0] * arm.width < MIN_PROGRESS:
        return ProfileAttempt(None, UNREACHABLE_REST), None
    _, _, alpha, path, n_ramp, pass_r = best
    start_angle = float(np.atleast_1d(alpha)[0])  # a turning pass's angle changes along it; this is where it starts
    path = np.concatenate([path[:n_ramp], through_bends(arm, plane, config, alpha, pass_r, path[n_ramp:], swing)])
    intended = arm.pose_of(path)
    path, tip, _ = refine(arm, path, intended.tip, intended.bucket_angle, swing, tol=REFINE_TOL)
    n_ramp = int(np.searchsorted(-tip[:, 0], -intended.tip[n_ramp, 0]))  # knots before the start of the pass
    envelopes = path_envelope(plane, tip, cumulative=True)
    volumes = removed_area(plane.current, envelopes, plane.dr) * arm.width
    over = np.flatnonzero(volumes > v_hi * 0.97)
    end = int(over[0]) if over.size else len(path)
    pours = np.flatnonzero(would_pour(arm, plane, path, tip, volumes, capacity, line_travel))
    poured_at = float(tip[pours[0], 0]) if pours.size else None
    if pours.size and pours[0] > n_ramp + 2:
        # back to where the line is straight: the curl-out cannot start half-way round the crest
        heading = np.unwrap(line_travel[plane.bin_of(tip[:, 0])])
        j = int(pours[0])
        while j > n_ramp + 2 and abs(heading[j - 1] - heading[j - 2]) > 1e-4:
            j -= 1
        end = min(end, j)
    # elsewhere (a floor, the ground beyond the share), the pass ends where the bucket would leave the soil
    # holding more than it keeps: the curl-out starts there, the edge still in the soil
    leaves = np.flatnonzero(pour_excess(arm, plane, path, tip, volumes, capacity)[n_ramp:] > POUR_MIN)
    if leaves.size:
        end = min(end, max(int(leaves[0]) + n_ramp, n_ramp + 2))
    # curl out from the end of the pass (constructed; the DFS if that fails), backing off along the pass
    # until the curl keeps what the bucket holds (the least pouring one if none does)
    reason = ""
    spilling: tuple[float, ProfileAttempt] | None = None
    for back in CURL_BACK_OFF:
        k = max(end - back, n_ramp + 2)
        end_tip = tip[k - 1]
        profile = None
        out = curl_out(arm, plane, config, path[k - 1], float(line_travel[plane.bin_of(end_tip[0])]))
        if out is not None:
            q = np.concatenate([path[:k], out])
            q[:, 0] = swing
            tips = arm.pose_of(q).tip
            env = path_envelope(plane, tips)
            volume = float(removed_area(plane.current, env, plane.dr) * arm.width)
            if volume <= v_hi:
                profile = DiggingProfile(ProfileKind.TIP_GRADING, q, tips, volume, env, 0, True,
                                         float(volumes[k - 1]), grading=slice(n_ramp, k), cutting_angle=start_angle)
        if profile is None:
            goal = CutGoal(aim=float(volumes[k - 1]), v_lo=0.0, v_hi=v_hi, r_end=0.0, r_curl=0.0, floor_margin=0.0,
                           drag_bins=np.array([0]), excess=np.zeros(1), volume_guided=False)
            result = search.run(path[k - 1], goal, envelope=envelopes[k - 1], volume=float(volumes[k - 1]),
                                curl=True, budget=max(3 * config.dfs_budget, 50))
            if result.q is None:
                reason = result.reason
                continue
            q = np.concatenate([path[:k - 1], result.q])
            q[:, 0] = swing
            profile = DiggingProfile(ProfileKind.TIP_GRADING, q, np.concatenate([tip[:k - 1], result.tip]),
                                     result.volume, result.envelope, result.expansions, True,
                                     float(volumes[k - 1]), grading=slice(n_ramp, k), cutting_angle=start_angle)
        if _progress(plane, config, profile.envelope, arm.width) < MIN_PROGRESS:
            break  # backed off so far that the pass takes nothing: curling out earlier takes even less
        attempt = ProfileAttempt(profile, "ok")
        spill = _curl_spill(arm, plane, profile, k - 1, capacity)
        if spill <= POUR_MIN:
            return attempt, None
        if spilling is None or spill < spilling[0]:
            spilling = (spill, attempt)
    if spilling is not None:
        return spilling[1], None
    if reason:
        return ProfileAttempt(None, f"no curl-out after the grading pass: {reason}"), None
    ended_at = poured_at if poured_at is not None else float(tip[end - 1, 0]) if end < len(path) else None
    return ProfileAttempt(None, UNREACHABLE_REST), ended_at


def _curl_spill(arm: ArmModel, plane: ExcavationPlane, profile: DiggingProfile, k: int, capacity: float) -> float:
    """The most the bucket would pour out of the soil from knot ``k`` (where the curl-out starts) on [m^3]."""
    envelopes = path_envelope(plane, profile.tip, cumulative=True)
    held = removed_area(plane.current, envelopes, plane.dr) * arm.width
    excess = pour_excess(arm, plane, profile.q[k:], profile.tip[k:], held[k:], capacity)
    return float(excess.max(initial=0.0))

