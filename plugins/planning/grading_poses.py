"""Poses of a tip-grading pass: which are feasible, how a pass is entered, how it rounds a bend.

* :func:`feasible`: inverse kinematics of tip poses on the grading line, and
  :func:`clear_of_ground`: the shell above the target (within :data:`SHELL_TOLERANCE` at
  concave kinks) and boom and stick clear of the ground;
* :func:`entry_ramp`: the straight ramp from the current ground down onto the start of a
  pass, at a given angle to the line (so that it comes out of the layer above a sloped
  target too), or nothing when the start is already on the ground — but only if the bucket
  set down there by the approach has its whole shell out of the ground (next to a face its
  back may already be in the bank) and the ramp does come out of the ground at all (on a
  face rising away from the machine faster than the ramp it never does);
* :func:`out_of_bend` and :func:`through_bends`: a pass ends on a straight part of the line,
  not half-way round a rounded kink, and gets knots closer than a bin where the line bends
  (see :mod:`.grading_line`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .arm import ArmModel, ArmPose
from .config import PlannerConfig
from .excavation_plane import ExcavationPlane
from .grading_line import bend_radii, grading_line

FloatArray = NDArray[np.float64]

#: Tolerance for the shell behind the edge dipping below the target at concave kinks [m].
SHELL_TOLERANCE = 0.03
#: How deep in the ground a pass may start without an entry ramp (a thin layer left by the last pass) [m].
CONTACT_TOLERANCE = 0.03


def feasible(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, r: FloatArray, z: FloatArray,
             phi: FloatArray, swing: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """IK and per-point feasibility of tip poses ``(r, z, phi)``: configurations and which are usable."""
    result = arm.machine.kinematics.ik(r, z, phi, swing)
    q = np.where(result.ok[:, None], result.q, arm.machine.mid_stroke(swing))
    return result.q, result.ok & clear_of_ground(arm, plane, config, arm.pose_of(q))


def clear_of_ground(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, pose: ArmPose) -> NDArray[np.bool_]:
    """Per pose: the shell behind the edge above the target (within :data:`SHELL_TOLERANCE`), boom and stick
    ``arm_clearance`` above the highest current ground."""
    sr, sz = arm.bucket_points(pose)
    ok = np.all(sz[:, 1:] >= plane.at(plane.target, sr[:, 1:]) - SHELL_TOLERANCE, axis=1)
    for part in ("boom", "stick"):
        pr, pz = arm.part_points(pose, part)
        ok &= np.all(pz >= plane.at(plane.current_max, pr) + config.arm_clearance, axis=1)
    return ok


#: Largest turn of the grading line between two knots of a pass [rad]: the cutting angle strays by
#: about half of it while the MPC interpolates between them.
BEND_TURN = np.radians(2.0)
#: Closest spacing of the knots added in a bend [m].
BEND_SPACING = 0.006


def out_of_bend(travel: FloatArray, bins: NDArray[np.intp], run: NDArray[np.intp]) -> int:
    """Near end (index into ``bins``) for a run of feasible bins, moved out of a bend it would end in.

    A run that stops part-way round a rounded kink (the bucket cannot open further to follow
    the line down a face) would leave the bucket turned half-way at the end of the pass; it
    ends instead where the line is straight (``travel``, per plane bin, turns less than
    :data:`BEND_TURN` to both neighbours).
    """
    b = bins[run]
    unwrapped = np.unwrap(travel)
    turn = np.maximum(np.abs(np.diff(unwrapped, prepend=unwrapped[0]))[b],
                      np.abs(np.diff(unwrapped, append=unwrapped[-1]))[b])
    straight = np.flatnonzero(turn <= BEND_TURN)
    return int(run[straight[0]]) if straight.size else int(run[-1])


def through_bends(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, alpha: float | FloatArray,
                  radii: FloatArray, q: FloatArray, swing: float) -> FloatArray:
    """The pass's knots ``q`` at ``radii`` with knots added where the grading line bends (see
    :func:`.grading_line.bend_radii`), if all of them are feasible; else ``q`` unchanged. ``alpha``: the
    cutting angle, one for the pass or one per knot (a pass that turns it, :mod:`.turning_pass`)."""
    fine = bend_radii(plane, config.grading_offset, radii, BEND_TURN, BEND_SPACING, config.toe_rounding)
    if len(fine) == len(radii):
        return q
    z, travel = grading_line(plane, config.grading_offset, fine, config.toe_rounding)
    if np.ndim(alpha):  # radii run from the far end toward the cabin: interpolate on the way along
        alpha = np.interp(-fine, -np.asarray(radii, dtype=float), np.asarray(alpha, dtype=float))
    q_fine, ok = feasible(arm, plane, config, fine, z, arm.bucket_angle_for(travel, alpha), swing)
    return q_fine if ok.all() else q


def ramp_angles(config: PlannerConfig, alpha: float, lowest: float) -> list[float]:
    """The entry ramps a pass at cutting angle ``alpha`` may come down, as angles to the line [rad]: the
    configured ``entry_angle``, or as steeply as the angle allows (``alpha`` less the machine's least cutting
    angle ``lowest``) where that is gentler; none steeper than 2 deg apart from the line."""
    steepest = alpha - lowest
    return list(dict.fromkeys(b for b in (min(config.entry_angle, steepest), steepest) if b > np.radians(2.0)))


def entry_ramp(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, r0: float, z0: float, alpha: float,
               ramps: list[float], swing: float, slope_angle: float = 0.0) -> FloatArray | None:
    """Configurations of a feasible entry ramp onto ``(r0, z0)`` (empty if already on the ground), or None.

    Each of ``ramps`` is an angle to the line, which is inclined at ``slope_angle`` there
    (so that a ramp onto a rising floor still comes out of the layer above it). A ramp whose tip
    would pass below the target line is no ramp.
    """
    for beta in ramps:  # the gentle ramp first, a steeper one if it would start out of reach
        descent = beta + slope_angle
        entry = _entry(plane, r0, z0, descent, 2 * plane.dr)
        if entry is None:
            continue  # this ramp never comes out of the ground: it cannot be entered from above
        ramp_r, ramp_z = entry[0][:-1], entry[1][:-1]  # the last ramp point is the start itself
        if np.any(ramp_z < plane.at(plane.target, ramp_r)):
            continue  # the ramp would cut below the target (beyond a region's edge the target is the ground)
        if ramp_r.size == 0:
            start = arm.machine.kinematics.ik(r0, z0, arm.bucket_angle_for(np.pi + slope_angle, alpha), swing)
            return np.zeros((0, 4)) if start.ok and out_of_ground(arm, plane, start.q) else None
        phi = np.full(ramp_r.shape, arm.bucket_angle_for(np.pi + descent, alpha))
        ramp_q, ramp_ok = feasible(arm, plane, config, ramp_r, ramp_z, phi, swing)
        if ramp_ok.all() and out_of_ground(arm, plane, ramp_q[0]):
            return ramp_q
    return None


def out_of_ground(arm: ArmModel, plane: ExcavationPlane, q: FloatArray) -> bool:
    """Whether the whole shell of pose ``q`` is on or above the current ground (within
    :data:`CONTACT_TOLERANCE`): where the approach sets the bucket down, next to a face the
    heel may already be in the bank."""
    sr, sz = arm.bucket_points(arm.pose_of(q))
    return bool(np.all(sz >= plane.at(plane.current_max, sr) - CONTACT_TOLERANCE))


def _entry(plane: ExcavationPlane, r0: float, z0: float, beta: float, step: float,
           length: float = 4.0) -> tuple[FloatArray, FloatArray] | None:
    """Ramp points from the current ground down to ``(r0, z0)`` at ``beta`` below horizontal.

    The ramp starts where it comes out of the ground (across the width, within
    :data:`CONTACT_TOLERANCE`). None when the line up from the start at that angle stays
    deeper in the ground for ``length`` (on a face rising away from the machine faster than
    the ramp): the pass would have to start inside the soil.
    """
    u = np.arange(0.0, length, step)
    r = r0 + u * np.cos(beta)
    z = z0 + u * np.sin(beta)
    above = np.flatnonzero(z >= plane.at(plane.current_max, r) - CONTACT_TOLERANCE)
    if not above.size:
        return None
    n = int(above[0]) + 1
    return r[:n][::-1], z[:n][::-1]
