"""Which profile the plane calls for: nothing, normal digging or tip grading, and where to attack.

Two intervals of the plane (paper VI-A): the *dig interval*, from the nearest radius the
bucket may dig at to the farthest at which the tip still reaches the target, and within
it the *grading interval*, the longest stretch where the tip can stand on the grading
line in a grading pose (and on the start of an entry ramp onto it). Then:

* a stretch of ground above the threshold in the dig interval that holds
  ``min_normal_volume`` of a bucketful and where the bucket can take a penetrating pose
  (right after a tip-grading cycle only once the ground somewhere rises ``hysteresis``
  above the threshold) -> normal digging, attacking at the farthest intersection of the current line and the
  threshold line that ends such a stretch (or, if the ground is above the threshold out
  to the reach, at the farthest reachable point of the current line);
* otherwise ground more than ``done_tolerance`` above the target in the grading
  interval -> tip grading;
* otherwise NOTHING_TO_DIG (saying how much soil is left where this base cannot finish it).

Re-evaluated every cycle, so soil that piles up or slips back switches tip grading
back to normal digging.

The caller (the task tree) may ``force`` the profile: normal digging then ignores the
hysteresis and is never replaced by tip grading here (the planner lowers the threshold
when no stretch qualifies, :func:`lowered`); tip grading skips normal digging. A forced
profile that the plane cannot take answers NO_FEASIBLE_PROFILE, or NOTHING_TO_DIG when
the dig interval holds no soil above the target.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from earthcut.model.reach import ReachTable

from .arm import ArmModel
from .config import PlannerConfig
from .excavation_plane import ExcavationPlane
from .grading_line import grading_line, incline, ramp_start
from .results import Outcome, ProfileKind, Selection


#: Stretches of ground above the threshold a normal-digging cycle tries, farthest first.
MAX_STRETCHES = 3


def work_mask(plane: ExcavationPlane, reach: ReachTable, r_near: float, r_max: float | None,
              margin: float, arm: ArmModel | None = None, grading_angles: tuple[float, ...] = (),
              ramp: tuple[float, float] = (0.0, 0.0), offset: float = 0.0, toe: float = 0.0,
              only: np.ndarray | None = None) -> np.ndarray:
    """Bins of the plane that can be worked from this base, between ``r_near`` and ``r_max``.

    The target point must be within reach, and — since tip grading finishes the surface —
    the tip must be able to stand on it in a grading pose (one of ``grading_angles`` to the
    target line's direction), when ``arm`` is given; ``ramp`` = (height, angle): a grading
    pass enters from ground that high above the target down a ramp at that angle to the
    line, so the ramp's start must be reachable in the same pose too. The tip stands on the
    grading line (:mod:`.grading_line`, ``offset`` above the target, concave kinks rounded over ``toe``).
    For a stack of planes, one row of bins per plane; ``only``: the bins asked about (the others come
    back False), so that a caller asking about a few bins does not pay for the grading poses of the rest.
    """
    far = reach.limits(plane.target)[1] - margin
    mask = (plane.r >= r_near) & np.isfinite(far) & (plane.r <= np.nan_to_num(far, nan=-1.0))
    if r_max is not None:
        mask &= plane.r <= r_max
    if only is not None:
        mask &= only
    if arm is not None and grading_angles and mask.any():
        bins = np.flatnonzero(mask)
        mask.flat[bins] = _grading_pose_stands(plane, bins, arm, grading_angles, ramp, offset, toe)
    return mask


def _grading_pose_stands(plane: ExcavationPlane, bins: np.ndarray, arm: ArmModel, grading_angles: tuple[float, ...],
                         ramp: tuple[float, float], offset: float, toe: float) -> np.ndarray:
    """Per bin (flat indices into the plane's lines): whether the tip stands on the grading line there in one of
    the grading poses, with the entry ramp's start reachable in the same pose (see :func:`work_mask`); one
    inverse-kinematics call over all bins and angles (two with the ramp)."""
    line, travel = grading_line(plane, offset, toe=toe, bins=bins)
    index = np.unravel_index(bins, np.shape(plane.target))
    alpha = np.asarray(grading_angles, dtype=float)
    phi = arm.bucket_angle_for(travel[:, None], alpha[None, :])
    r = np.broadcast_to(plane.r[index[-1]][:, None], phi.shape)
    z = np.broadcast_to(line[:, None], phi.shape)
    swing = np.asarray(plane.swing)[index[:-1]][..., None]
    kin = arm.machine.kinematics
    ok = kin.ik(r, z, phi, swing).ok
    height, angle = ramp
    if height > 0.0 and angle > 0.0:
        r0, z0 = ramp_start(r, z, incline(travel)[:, None], height, angle)
        ok &= kin.ik(r0, z0, phi, swing).ok
    return ok.any(axis=1)


def _longest_run(mask: np.ndarray) -> np.ndarray:
    """The longest run of True bins (the tools work one contiguous stretch)."""
    out = np.zeros_like(mask)
    bins = np.flatnonzero(mask)
    if bins.size:
        run = max(np.split(bins, np.flatnonzero(np.diff(bins) > 1) + 1), key=len)
        out[run] = True
    return out


def select_profile(plane: ExcavationPlane, reach: ReachTable, config: PlannerConfig, r_near: float,
                   capacity: float, width: float, previous: ProfileKind | None = None,
                   arm: ArmModel | None = None,
                   can_attack: Callable[[tuple[float, float]], bool] | None = None,
                   force: ProfileKind | None = None, min_volume: float | None = None) -> Selection:
    """Profile selection and point of attack for one plane.

    Normal digging works the reachable interval; tip grading the part of it where the
    tip can stand on the target in a grading pose (``grade_near`` - ``grade_far``).
    ``force``: the profile the caller decided on (see the module); ``min_volume``: the
    soil [m^3] a stretch needs for normal digging (default ``min_normal_volume`` bucketfuls).
    """
    dig = _longest_run(work_mask(plane, reach, r_near, config.r_max, config.reach_margin))
    if not dig.any():
        return Selection(Outcome.TARGET_UNREACHABLE,
                         f"no point of the target line between {r_near:.1f} m and the reach is reachable "
                         f"at swing {np.degrees(plane.swing):.1f} deg")
    grade = _longest_run(dig & work_mask(plane, reach, r_near, config.r_max, config.reach_margin, arm,
                                         config.grading_angles, (config.grading_threshold, config.entry_angle),
                                         config.grading_offset, config.toe_rounding))
    r_lo, r_hi = float(plane.r[dig][0]), float(plane.r[dig][-1])
    g_lo, g_hi = (float(plane.r[grade][0]), float(plane.r[grade][-1])) if grade.any() else (np.nan, np.nan)
    unknown = 1.0 - float(plane.known[dig].mean())
    if unknown > config.max_unknown_fraction or not np.all(np.isfinite(plane.current[dig])):
        return Selection(Outcome.MAP_UNKNOWN,
                         f"{100 * unknown:.0f} % of the worked interval {r_lo:.1f}-{r_hi:.1f} m is unobserved",
                         r_near=r_lo, r_far=r_hi)
    excess = plane.current - plane.target
    above = plane.current - plane.threshold
    common = dict(r_near=r_lo, r_far=r_hi, grade_near=g_lo, grade_far=g_hi,
                  soil_above_threshold=plane.area_between(plane.current, plane.threshold, dig) * width,
                  soil_above_target=plane.area_between(plane.current, plane.target, dig) * width)
    # normal digging where a stretch above the threshold holds enough soil
    high = float(above[dig].max())
    limit = config.hysteresis if previous == ProfileKind.TIP_GRADING and force is None else 0.0
    needed = config.min_normal_volume * capacity if min_volume is None else min_volume
    if high > limit and force != ProfileKind.TIP_GRADING:
        attacks = attack_points(plane, dig, reach, config.reach_margin, needed, width, can_attack)
        if attacks:
            attack = attacks[0]
            return Selection(Outcome.OK, f"normal digging, attack at r = {attack[0]:.2f} m, z = {attack[1]:.2f} m",
                             kind=ProfileKind.NORMAL, attack=attack, attacks=tuple(attacks), **common)
    left = float(excess[dig].max()) > config.done_tolerance  # soil above the target in the dig interval
    if force == ProfileKind.NORMAL and left:
        return Selection(Outcome.NO_FEASIBLE_PROFILE, f"normal digging: no stretch above the threshold holding "
                         f"{needed:.2f} m^3 where the bucket can attack", **common)
    # tip grading where the ground is still above the target and a grading pass reaches
    if force != ProfileKind.NORMAL and grade.any() and float(excess[grade].max()) > config.done_tolerance:
        return Selection(Outcome.OK, f"tip grading over {g_lo:.1f}-{g_hi:.1f} m (ground at most "
                         f"{float(excess[grade].max()) * 100:.0f} cm above the target; no stretch above the "
                         f"threshold holding {config.min_normal_volume * capacity:.2f} m^3)",
                         kind=ProfileKind.TIP_GRADING, **common)
    where = f"grading reaches {g_lo:.1f}-{g_hi:.1f} m" if grade.any() else "no grading pass reaches the target"
    if force == ProfileKind.TIP_GRADING and left:
        soil = plane.area_between(plane.current, plane.target + config.done_tolerance, dig) * width
        return Selection(Outcome.NO_FEASIBLE_PROFILE, f"tip grading: {soil:.2f} m^3 above the target in "
                         f"{r_lo:.1f}-{r_hi:.1f} m lie where no grading pass reaches ({where})", **common)
    rest = plane.area_between(plane.current, plane.target + config.done_tolerance,
                              (plane.r >= r_near) & (excess > config.done_tolerance)) * width
    note = f"; {rest:.2f} m^3 remain where this base cannot finish them" if rest > 0.005 else ""
    return Selection(Outcome.NOTHING_TO_DIG, f"nothing left to dig or grade from here ({where}){note}", **common)


def point_of_attack(plane: ExcavationPlane, mask: np.ndarray, reach: ReachTable, margin: float,
                    min_volume: float = 0.0, width: float = 1.0,
                    can_attack: Callable[[tuple[float, float]], bool] | None = None) -> tuple[float, float] | None:
    """Farthest intersection of current and threshold lines within reach (paper Fig. 5b): the first of
    :func:`attack_points`, None when no stretch qualifies."""
    points = attack_points(plane, mask, reach, margin, min_volume, width, can_attack, limit=1)
    return points[0] if points else None


def attack_points(plane: ExcavationPlane, mask: np.ndarray, reach: ReachTable, margin: float,
                  min_volume: float = 0.0, width: float = 1.0,
                  can_attack: Callable[[tuple[float, float]], bool] | None = None,
                  limit: int = MAX_STRETCHES) -> list[tuple[float, float]]:
    """A point of attack per stretch of ground above the threshold, farthest stretch first (at most ``limit``).

    The ground above the threshold falls into stretches; each attack is at the far end of a
    stretch that holds at least ``min_volume`` of soil above the threshold (small wedges a
    pass leaves behind are left to tip grading). The point's height is the highest ground
    across the bucket width there, so the bucket arrives on, not in, the ground.
    ``can_attack`` may reject a point (no penetrating pose of the bucket reaches it, e.g.
    right in front of the machine); that stretch gives no point then. The planner digs the
    farthest stretch whose cut is worth a cycle: a stretch at the edge of the workspace may
    give only a sliver while the one in front of it holds a bucketful.
    """
    above = plane.current - plane.threshold
    reachable = plane.r <= np.nan_to_num(reach.limits(plane.current)[1] - margin, nan=-1.0)
    high = mask & (above > 0.0)
    points: list[tuple[float, float]] = []
    if not high.any():
        return points
    # stretches: runs of bins above the threshold (gaps of up to 0.3 m bridged)
    idx = np.flatnonzero(high)
    breaks = np.flatnonzero(np.diff(idx) > max(int(round(0.3 / plane.dr)), 1))
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [len(idx) - 1]])
    for a, b in zip(starts[::-1], ends[::-1]):  # farthest first
        run = idx[a:b + 1]
        if float(np.clip(above[run], 0.0, None).sum() * plane.dr * width) < min_volume:
            continue
        candidates = run[reachable[run]]
        if candidates.size == 0:
            continue
        k = int(candidates[-1])
        point = (float(plane.r[k]), float(plane.current_max[k]))
        if k + 1 < len(plane.r) and above[k + 1] <= 0.0:
            t = above[k] / (above[k] - above[k + 1])  # the crossing between bins k and k+1
            r = float(plane.r[k] + t * plane.dr)
            if reachable[k + 1] or r <= plane.r[k] + 0.5 * plane.dr:
                point = (r, float(plane.at(plane.current_max, r)))
        if can_attack is None or can_attack(point):
            points.append(point)
            if len(points) >= limit:
                break
    return points


def lowered(plane: ExcavationPlane, height: float) -> ExcavationPlane:
    """The plane with its threshold line ``height`` above the target (forced normal digging on ground the
    planner's threshold would leave to tip grading)."""
    return replace(plane, threshold=plane.target + height)


def fallback_attacks(plane: ExcavationPlane, attack: tuple[float, float], r_near: float, step: float = 0.4,
                     count: int = 4) -> list[tuple[float, float]]:
    """Points of attack nearer the cabin on the same stretch, for when no cut starts at ``attack``.

    Down a face that rises away from the machine the bucket cannot always open far enough
    to start at the stretch's far end; attacking lower down (toward the toe) takes the soil
    from below, and what stands above slides down or is attacked again in a later cycle.
    Every ``step`` toward the cabin while the ground stays above the threshold, at most
    ``count`` points, each on the highest ground across the bucket width there.
    """
    radii = attack[0] - step * np.arange(1, count + 1)
    radii = radii[radii >= r_near]
    above = plane.at(plane.current, radii) > plane.at(plane.threshold, radii)
    stop = np.flatnonzero(~above)
    radii = radii[:int(stop[0]) if stop.size else len(radii)]
    return [(float(r), float(z)) for r, z in zip(radii, plane.at(plane.current_max, radii))]
