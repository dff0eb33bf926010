"""Waypoints of the A* phases: the hover pose of phase 1, the ends of phases 3, 4 and 5.

* **transit** and **hover** (phase 1 passes through them): the start's arm pose turned
  to the cut's swing angle (when it clears the ground over the whole sweep), then the
  bucket a little above the point of attack in the attack's bucket angle, so the
  approach swings high and comes down onto the ground from above;

* **lift** (end of phase 3): at the cut's swing angle, the bucket raised so that its
  lowest point clears the highest ground the swing to the dump will pass over by
  ``lift_clearance``, still holding the soil; the whole machine in that pose must clear
  the map at every swing angle of the sweep, so phase 4 always has a free path;
* **carry** (end of phase 4): turned toward the dump site, the bucket pin so high that
  the bucket hanging open, edge straight down, is ``dump_clearance`` above the ground
  (or the given dump height) there; holding. Radially the pin is placed so that the
  soil lands on the site: opening the bucket about its pin, the soil pours over the
  cutting edge while the opening turns from the spill angle to :data:`EMPTY_TILT` from
  straight up, so it falls around where the edge is once half the load has gone — later for a
  part load, which only starts to pour when the bucket holds less than it (:func:`release_offset`,
  about the pin's radius) — not where the closed bucket's tip was, which is 1.7 m nearer
  the cabin, nor where the opened bucket's tip ends, 1.8 m beyond;
* **dump** (end of phase 5): the same arm pose with the bucket fully opened, so the
  soil falls out.

Each is the first candidate (tip radius and height around the nominal one, bucket
angles that hold the soil) that inverse kinematics reaches and that clears the map.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from earthcut.model.dump_area import CARRY_ANGLES  # bucket angles tried for carrying, opening straight up first
from earthcut.model.frames import BasePose, wrap_angle

from .arm import ArmModel
from .collision import CollisionField, sample_clamped

FloatArray = NDArray[np.float64]

#: How far inside the spill angle the lift and carry poses hold the bucket [rad].
HOLD_MARGIN = np.radians(5.0)
#: Radial offsets of the landing point from the dump site that carry poses are tried at, in order [m].
LANDING_OFFSETS = (0.0, -0.25, 0.25, -0.5, 0.5, -1.0, 1.0, -1.5, -2.0)
#: Tilt of the opening from straight up at which an opening bucket holds nothing any more (its
#: opening turned 45 deg past horizontal) [rad].
EMPTY_TILT = np.radians(135.0)


def _drop(arm: ArmModel, phi: FloatArray) -> FloatArray:
    """How far the shell reaches below the tip at bucket angles ``phi``."""
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    shell = arm.outline_local
    tip_z = arm.lengths[2] * s[:, 0]
    z = s * shell[None, :, 0] + c * shell[None, :, 1]
    return tip_z - z.min(axis=1)


def release_offset(arm: ArmModel, fill: float = 1.0) -> float:
    """Radius of the cutting edge relative to the bucket pin when half of the load has poured out [m].

    The bucket holds less the further its opening tilts past the spill angle, down to nothing at
    :data:`EMPTY_TILT`, so a load of ``fill`` (a share of the capacity) starts to pour only once the
    bucket holds less than it — late for a part load, with the edge already far out — and half of it has
    gone at ``EMPTY_TILT - fill / 2 (EMPTY_TILT - spill angle)``, where the bucket angle (pin -> edge) is
    that tilt less 180 deg.
    """
    fill = float(np.clip(fill, 0.0, 1.0))
    tilt = EMPTY_TILT - 0.5 * fill * (EMPTY_TILT - arm.spill_angle)
    return float(arm.lengths[2] * np.cos(tilt - np.pi))


def hover_pose(arm: ArmModel, field: CollisionField, q_attack: FloatArray, margin: float = 0.15) -> FloatArray | None:
    """A pose a little above the point of attack from which the bucket descends onto it.

    Candidates raise the tip 0.8, 0.5 or 0.3 m, first straight above the point with the
    attack's bucket angle, then slightly toward the cabin and with the bucket turned up
    to 20 deg either way (at the edge of the workspace the straight lift is unreachable).
    """
    pose = arm.pose_of(q_attack)
    tip, phi = pose.tip[0], float(pose.bucket_angle[0])
    dz, dr, dphi = (a.ravel() for a in np.meshgrid([0.8, 0.5, 0.3], [0.0, -0.3, -0.6],
                                                    np.radians([0.0, 10.0, -10.0, 20.0, -20.0]), indexing="ij"))
    order = np.lexsort((np.abs(dphi), -dr, -dz))  # straight above first, then the nearest variants
    dz, dr, dphi = dz[order], dr[order], dphi[order]
    result = arm.machine.kinematics.ik(tip[0] + dr, tip[1] + dz, phi + dphi, float(q_attack[0]))
    for i in np.flatnonzero(result.ok):
        q = result.q[i]
        if field.clearance(field.swing_index(q[None, 0]), arm.pose_of(q))[0] >= min(margin, dz[i] - 0.05):
            return q
    return None


def transit_pose(arm: ArmModel, field: CollisionField, q_start: FloatArray, swing: float,
                 margin: float) -> FloatArray | None:
    """The start's arm pose turned to ``swing``, if it clears the ground over the whole sweep (swing first,
    then unfold: the usual approach from a dump pose)."""
    q = np.array(q_start, dtype=float)
    q[0] = swing
    sweep = np.concatenate([field.swing0 + _sweep(field, float(q_start[0]), swing) * field.dswing, [swing]])
    return q if _valid_over_sweep(arm, field, q, sweep, margin) else None


def _sweep(field: CollisionField, a: float, b: float) -> NDArray[np.intp]:
    """The field's swing lattice indices from swing ``a`` to ``b`` (each rounded to the nearest), increasing."""
    k0, k1 = int(np.rint(field.swing_index(a))), int(np.rint(field.swing_index(b)))
    return np.arange(min(k0, k1), max(k0, k1) + 1)


def _valid_over_sweep(arm: ArmModel, field: CollisionField, q: FloatArray, swings: FloatArray,
                      clearance: float) -> bool:
    """Whether an arm pose clears the ground at every swing angle of a sweep."""
    qs = np.repeat(q[None, :], len(swings), axis=0)
    qs[:, 0] = swings
    return bool(np.all(field.clearance(field.swing_index(swings), arm.pose_of(qs)) >= clearance))


def lift_pose(arm: ArmModel, field: CollisionField, q_end: FloatArray, dump_swing: float,
              clearance: float, margin: float, carry: FloatArray | None = None,
              spill_margin: float = 0.0, step: FloatArray | None = None) -> FloatArray | None:
    """Phase-3 goal over the cut: an arm pose, holding the soil, that clears the ground under it at every
    swing angle between the cut and ``dump_swing`` (so phase 4 has a free path by swinging alone).

    With the ``carry`` pose given, the first such candidate from which the straight segment to it is
    free (clear of the ground by ``margin`` and holding the soil within the spill angle less
    ``spill_margin``, sampled at the A* lattice ``step``) is preferred: a cut that ends with the stick
    pulled in next to the cab otherwise leaves phase 4 a long detour through spilling orientations.
    """
    tip = arm.pose_of(q_end).tip[0]
    ks = _sweep(field, float(q_end[0]), dump_swing)
    swings = field.swing0 + ks * field.dswing
    bins = slice(max(int((tip[0] - 3.0) / field.dr), 0), min(int((tip[0] + 2.5) / field.dr) + 1, field.n_bins))
    ground = max(float(field.column(int(k))[2, bins].max()) for k in ks)
    radii = tip[0] + np.array([0.0, -0.5, 0.5, -1.0, -1.5, 1.0, -2.0])
    rr, pp = (a.ravel() for a in np.meshgrid(radii, CARRY_ANGLES, indexing="ij"))
    base_z = max(ground + clearance, float(tip[1]) + 0.3)
    first = None
    for extra in (0.0, 0.5, 1.0, 2.0, 3.0):
        zz = base_z + _drop(arm, pp) + extra
        result = arm.machine.kinematics.ik(rr, zz, pp, float(q_end[0]))
        candidates = result.q[result.ok]
        for q in candidates[arm.holds(arm.pose_of(candidates).bucket_angle, HOLD_MARGIN)]:
            if _valid_over_sweep(arm, field, q, swings, margin):
                if carry is None or _straight_free(arm, field, q, carry, margin, spill_margin, step):
                    return q
                first = q if first is None else first
    return first


def _straight_free(arm: ArmModel, field: CollisionField, a: FloatArray, b: FloatArray, clearance: float,
                   spill_margin: float, step: FloatArray | None) -> bool:
    """Whether the straight segment ``a`` -> ``b`` clears the ground and holds the soil throughout."""
    step = np.array([np.radians(2.0), 0.04, 0.05, 0.05]) if step is None else np.asarray(step, dtype=float)
    n = max(int(np.ceil(np.max(np.abs(b - a) / step))), 1)
    q = a + (np.arange(n + 1) / n)[:, None] * (b - a)
    pose = arm.pose_of(q)
    ok = field.clearance(field.swing_index(q[:, 0]), pose) >= clearance
    return bool(np.all(ok & arm.holds(pose.bucket_angle, spill_margin)))


def empties(arm: ArmModel, dump: FloatArray) -> bool:
    """Whether the bucket opened at the dump pose ``dump`` tilts past :data:`EMPTY_TILT` (and so lets go of all of
    a part load, not only what is beyond its tilt's share)."""
    return bool(arm.opening_up(arm.pose_of(np.asarray(dump, dtype=float)[None]).bucket_angle)[0] <= np.cos(EMPTY_TILT))


def dump_poses(arm: ArmModel, field: CollisionField, base: BasePose, dump_site: Sequence[float], clearance: float,
               margin: float, fill: float = 1.0, *, edge_z: float | None = None,
               offsets: Sequence[float] = LANDING_OFFSETS) -> tuple[FloatArray, FloatArray] | None:
    """Phase-4 goal (carry over the dump site) and phase-5 goal (bucket opened), or None.

    The bucket hanging open, edge straight down, has its edge at ``edge_z`` (site z), or — without it —
    ``clearance`` (+ 0.1 m) above the ground at the dump site: ``field``'s highest within a metre of it,
    unless ``dump_site`` gives its height as a third value. Candidates put the point where a load of ``fill``
    (share of the capacity) lands (:func:`release_offset` from the bucket pin) at the site's radius
    first, then ``offsets`` off it (radially, in that order).
    """
    dx, dy = float(dump_site[0]) - base.x, float(dump_site[1]) - base.y
    swing = float(wrap_angle(np.arctan2(dy, dx) - base.yaw))
    reach = float(np.hypot(dx, dy))
    if edge_z is not None:
        edge = float(edge_z) - base.z
    elif len(dump_site) > 2:
        edge = float(dump_site[2]) - base.z + clearance + 0.1
    else:
        xs = float(dump_site[0]) + np.linspace(-1.0, 1.0, 9)
        ys = float(dump_site[1]) + np.linspace(-1.0, 1.0, 9)
        gx, gy = np.meshgrid(xs, ys)
        edge = float(sample_clamped(field.grid, field.heights, gx, gy).max()) - base.z + clearance + 0.1
    offsets = np.asarray(offsets, dtype=float)
    extras = np.array([0.0, 0.5, 1.0, 2.0])  # carry heights above the lowest
    # candidates (offset, extra, carry angle), in that order of priority
    oo, ee, pp = (a.ravel() for a in np.meshgrid(np.arange(len(offsets)), extras, CARRY_ANGLES, indexing="ij"))
    length = float(arm.lengths[2])
    rr = reach - release_offset(arm, fill) + offsets[oo] + length * np.cos(pp)  # the carried bucket's tip
    # high enough that the bucket, swinging open through edge-straight-down, still clears the site
    zz = edge + length + length * np.sin(pp) + ee
    result = arm.machine.kinematics.ik(rr, zz, pp, swing)
    carry, rank = result.q[result.ok], oo[result.ok]
    if not len(carry):
        return None
    dump = carry.copy()
    dump[:, 3] = arm.machine.length_min[2] + 0.02  # bucket cylinder retracted: bucket opened
    held, opened = arm.pose_of(carry), arm.pose_of(dump)
    # candidates that clear the ground holding the soil and, opened, let go and still clear it; first those
    # that empty the bucket (opening tilted past EMPTY_TILT: a part load pours out only near the end of the
    # opening, so a pose that merely passes the spill angle may not let go of it at all), among them the
    # nearest the site, then the lowest
    index = field.swing_index(carry[:, 0])
    good = (field.clearance(index, held) >= margin) & arm.holds(held.bucket_angle, HOLD_MARGIN)
    good &= ~arm.holds(opened.bucket_angle, 0.0) & (field.clearance(index, opened) >= margin)
    empties = arm.opening_up(opened.bucket_angle) <= np.cos(EMPTY_TILT)
    hits = np.flatnonzero(good)
    if hits.size:
        best = hits[np.lexsort((hits, rank[hits], ~empties[hits]))[0]]
        return carry[best], dump[best]
    return None
