"""How far each part of the machine can travel before it stops: the margin kept round site zones.

A part moving at speed ``v`` when a zone check trips keeps moving while the check's tick ends,
the valves go neutral and the actuators stop: a *reaction and stopping time* ``t``. The margin
is a bound on the distance covered in it, computed from the machine's maximum joint speeds:

    margin(part) = t * (v_drive + sum_j w_j * r_j(part))

with ``w_j`` the largest rate of joint ``j`` at the pose (swing: ``swing.max_rate``; boom, stick, bucket:
the cylinder's ``max_speed`` over its moment arm at the pose), ``r_j(part)`` the
farthest corner of the part's box from joint ``j``'s axis at the pose (a rotating box moves
fastest at a corner), the sum over the joints that move the part, and ``v_drive`` the crawler's
travel speed (``undercarriage.drive_speed``). Against a buried service only the downward motion
counts: the margin without the swing and the drive (``vertical``). Nothing here is measured: it bounds the machine's
own limits, it does not describe a real machine's braking (docs/site-safety.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bodies import BoxSet
from .frames import BasePose
from .machine import Machine

FloatArray = NDArray[np.float64]

#: default reaction plus stopping time [s]: one 10 Hz tick to see the entry, the valves' neutral command,
#: the spools' closing lag (about 80 ms on the sim) and the actuators' run-down
STOPPING_TIME = 0.3
#: the arm joints and the links each one moves (the swing moves every link but the crawler's)
_MOVED_BY = {"boom": ("boom", "stick", "bucket"), "stick": ("stick", "bucket"), "bucket": ("bucket",)}
#: least moment arm a joint rate is computed with [m]: a linkage at its dead point has none
_LEAST_ARM = 0.05


def joint_rate_limits(machine: Machine, q: ArrayLike) -> FloatArray:
    """Largest rates of the swing, boom, stick and bucket joints at configurations ``q`` (``(..., 4)``) [rad/s]: the
    swing's ``max_rate``; each cylinder's ``max_speed`` over its moment arm there (d(angle) = d(length) / arm)."""
    q = np.asarray(q, dtype=float)
    _, arms = machine.kinematics.joint_angles_and_arms(q)
    cyl = machine.spec.cylinders
    speed = np.array([cyl.boom.max_speed, cyl.stick.max_speed, cyl.bucket.max_speed])
    swing = np.full(q.shape[:-1] + (1,), np.radians(machine.spec.swing.max_rate))
    return np.concatenate([swing, speed / np.maximum(np.abs(arms), _LEAST_ARM)], axis=-1)


def part_speed_bounds(machine: Machine, q: ArrayLike, base: BasePose | None = None,
                      boxes: BoxSet | None = None, vertical: bool = False, rates: ArrayLike | None = None,
                      drive_speed: float | None = None, frames: dict | None = None) -> FloatArray:
    """Per body box (``(..., B)``, batched like ``q``): the fastest any of its points can move at the pose with every
    joint at its largest rate and the crawler driving [m/s]; ``vertical``: the fastest it can move down (the swing
    and the drive, level, move it sideways only: the boom, stick and bucket joints alone). ``rates`` (``(..., 4)``,
    rad/s) and ``drive_speed`` (m/s), when given, replace the largest joint rates and the travel speed (the bound
    at the rates the joints have now: :mod:`.intrusion`'s envelope); ``frames``: the link frames at ``q`` if the caller
    has them."""
    q = np.asarray(q, dtype=float)
    base = base or BasePose()
    boxes = boxes if boxes is not None else machine.body_boxes(q, base)
    corners = boxes.corners()  # (..., B, 8, 3)
    frames = frames if frames is not None else machine.link_transforms(q, base)
    rates = joint_rate_limits(machine, q) if rates is None else np.abs(np.asarray(rates, dtype=float))
    model = machine.bodies
    links = [model.links[model.names.index(name)] for name in boxes.names]  # boxes may be a selection
    travel = machine.spec.undercarriage.drive_speed if drive_speed is None else drive_speed
    drive = 0.0 if vertical else float(travel)
    speed = np.full(corners.shape[:-2], drive)

    def lever(origin: FloatArray, axis: FloatArray) -> FloatArray:
        """Farthest corner of each box from the axis through ``origin`` along ``axis`` (both (..., 3))."""
        rel = corners - origin[..., None, None, :]
        along = np.einsum("...bki,...i->...bk", rel, axis)
        return np.linalg.norm(rel - along[..., None] * axis[..., None, None, :], axis=-1).max(axis=-1)

    cabin = frames["cabin"]
    swung = np.array([link != "base" for link in links])
    if not vertical:
        speed = speed + rates[..., :1] * swung * lever(cabin.translation, cabin.rotation[..., :, 2])
    for j, (joint, moved) in enumerate(_MOVED_BY.items(), start=1):
        frame = frames[joint]
        mask = np.array([link in moved for link in links])
        speed = speed + rates[..., j:j + 1] * mask * lever(frame.translation, frame.rotation[..., :, 1])
    return speed


def stopping_margins(machine: Machine, q: ArrayLike, base: BasePose | None = None, time: float = STOPPING_TIME,
                     boxes: BoxSet | None = None, vertical: bool = False) -> FloatArray:
    """Per body box: the distance it may cover within ``time`` [m] (:func:`part_speed_bounds` times ``time``)."""
    return time * part_speed_bounds(machine, q, base, boxes, vertical)


__all__ = ["STOPPING_TIME", "joint_rate_limits", "part_speed_bounds", "stopping_margins"]
