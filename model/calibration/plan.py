"""A guided capture: where to hold the board next, so the views condition the calibration well.

Zhang's method wants the board over the whole image (the distortion is strongest at
the edges), at different distances and tilted by 20-40 deg about two axes (the focal
length is seen in the foreshortening). :func:`plan_captures` turns a fixed pattern of
views — nine places in the image, eight tilt directions and a few heights above the
ground — into board poses for one camera pose, each moved toward the middle of the image
(and, failing that, tilted less) until the whole board with its border is in view of both
cameras and clear of the ground. :func:`instructions` says the same to a person holding
the board at a real machine, in the machine's frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform, rot_x, rot_y, rot_z

from .board import BoardSpec
from .lens import StereoRig

FloatArray = NDArray[np.float64]
Ground = Callable[[float, float], float]

MARGIN_PX = 12.0  # the board's outline (border included) stays this far inside both images
CLEARANCE = 0.25  # m: the board's lowest edge above the ground
SHRINK = (1.0, 0.8, 0.6, 0.4, 0.2, 0.0)  # fractions of a view's image position tried in turn
TILT_SCALE = (1.0, 0.75, 0.5)

#: (image position as fractions of the half width and height, tilt about the board's x and y [deg],
#: turn about its normal [deg], the board centre's height above the ground [m])
PATTERN: tuple[tuple[float, float, float, float, float, float], ...] = (
    (0.0, 0.0, 0.0, 0.0, 0.0, 1.2),
    (-0.6, -0.6, 30.0, 0.0, 0.0, 1.0),
    (0.6, -0.6, 0.0, 30.0, 10.0, 1.0),
    (0.6, 0.6, -30.0, 0.0, 0.0, 1.0),
    (-0.6, 0.6, 0.0, -30.0, -10.0, 1.0),
    (0.0, -0.6, 25.0, 25.0, 0.0, 1.5),
    (0.6, 0.0, -25.0, 25.0, 0.0, 1.5),
    (0.0, 0.6, -25.0, -25.0, 0.0, 1.5),
    (-0.6, 0.0, 25.0, -25.0, 0.0, 1.5),
    (0.0, 0.0, 35.0, 0.0, 15.0, 0.8),
    (0.0, 0.0, 0.0, 35.0, -15.0, 0.8),
    (-0.6, -0.6, -20.0, 30.0, 0.0, 1.6),
    (0.6, 0.6, 20.0, -30.0, 0.0, 1.6),
    (0.6, -0.6, -30.0, -20.0, 0.0, 0.9),
    (-0.6, 0.6, 30.0, 20.0, 0.0, 0.9),
    (0.0, 0.0, -35.0, 0.0, 0.0, 1.3),
    (0.0, 0.0, 0.0, -35.0, 0.0, 1.3),
    (0.3, -0.3, 15.0, 15.0, 20.0, 1.1),
    (-0.3, 0.3, -15.0, -15.0, -20.0, 1.1),
    (0.0, 0.0, 20.0, -20.0, 0.0, 1.7),
)


@dataclass(frozen=True)
class PlannedView:
    """One board pose of the plan: the pose (board frame -> site) and what it was made from."""

    pose: Transform
    image_position: tuple[float, float]  # fractions of the half width and height actually used
    tilt_deg: tuple[float, float]  # about the board's x and y, from facing the camera
    turn_deg: float
    height: float  # of the board's centre above the ground [m]
    distance: float  # from the left camera to the board's centre [m]


def _flat(_x: float, _y: float) -> float:
    return 0.0


def _facing(camera: Transform, centre: FloatArray) -> FloatArray:
    """The board frame's axes (columns) facing the camera: z along the ray from the camera, x near the image's x."""
    z = centre - np.asarray(camera.translation)
    z /= np.linalg.norm(z)
    x = np.asarray(camera.rotation)[:, 0] - z * float(np.asarray(camera.rotation)[:, 0] @ z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def _along_ray(camera: Transform, direction: FloatArray, height: float, ground: Ground) -> FloatArray | None:
    """The point on the ray from the camera that is ``height`` above the ground, or None (the ray looks up)."""
    origin = np.asarray(camera.translation, dtype=float)
    d = np.asarray(camera.rotation) @ direction
    d /= np.linalg.norm(d)
    if d[2] > -0.05:
        return None
    level = ground(origin[0], origin[1])
    for _ in range(6):  # the ground's height where the point lands, refined
        t = (origin[2] - level - height) / -d[2]
        if t <= 0.3:
            return None
        point = origin + t * d
        level = ground(point[0], point[1])
    return origin + ((origin[2] - level - height) / -d[2]) * d


def fits(board: BoardSpec, pose: Transform, camera: Transform, rig: StereoRig, ground: Ground = _flat) -> bool:
    """Whether the whole board (border included) is in both images with a margin, faces both cameras and clears
    the ground."""
    corners = board.outline()
    s = np.linspace(0.0, 1.0, 16, endpoint=False)[:, None]
    outline = pose.apply(np.concatenate([a + s * (b - a) for a, b in zip(corners, np.roll(corners, -1, 0))]))
    lowest = min(float(p[2]) - ground(float(p[0]), float(p[1])) for p in pose.apply(corners))
    if lowest < CLEARANCE:
        return False
    normal = np.asarray(pose.rotation)[:, 2]
    for cam, lens in ((camera, rig.left), (rig.right_pose(camera), rig.right)):
        local = cam.inverse().apply(outline)
        if np.any(local[:, 2] < 0.3):
            return False
        if float(normal @ (np.asarray(pose.translation) - np.asarray(cam.translation))) <= 0.0:
            return False  # seen from behind
        uv = lens.project(local)
        inside = ((uv[:, 0] >= MARGIN_PX) & (uv[:, 0] <= lens.width - 1 - MARGIN_PX)
                  & (uv[:, 1] >= MARGIN_PX) & (uv[:, 1] <= lens.height - 1 - MARGIN_PX))
        if not inside.all():
            return False
    return True


def plan_captures(camera: Transform, rig: StereoRig, board: BoardSpec, ground: Ground | None = None,
                  count: int = 15) -> list[PlannedView]:
    """Up to ``count`` board poses (site frame) in front of the left camera at ``camera`` (optical frame -> site),
    each wholly in view of both cameras of ``rig`` (nominal values are enough) and clear of ``ground``."""
    ground = ground or _flat
    lens = rig.left
    views: list[PlannedView] = []
    for a, b, tx, ty, turn, height in PATTERN:
        found = None
        for tilt_scale in TILT_SCALE:
            for shrink in SHRINK:
                u = lens.cx + shrink * a * lens.width / 2.0
                v = lens.cy + shrink * b * lens.height / 2.0
                direction = lens.rays(np.array(u), np.array(v))
                centre = _along_ray(camera, direction, height, ground)
                if centre is None:
                    continue
                rotation = (_facing(camera, centre) @ rot_x(math.radians(tx * tilt_scale))
                            @ rot_y(math.radians(ty * tilt_scale)) @ rot_z(math.radians(turn)))
                pose = Transform(rotation, centre - rotation @ board.centre())
                if fits(board, pose, camera, rig, ground):
                    found = PlannedView(pose, (shrink * a, shrink * b), (tx * tilt_scale, ty * tilt_scale), turn,
                                        height, float(np.linalg.norm(centre - np.asarray(camera.translation))))
                    break
            if found is not None:
                break
        if found is not None:
            views.append(found)
        if len(views) == count:
            break
    return views


def instructions(views: Sequence[PlannedView], board: BoardSpec, machine: Transform,
                 ground: Ground | None = None) -> list[str]:
    """What a person does for each view, in the machine's frame ``machine`` (cabin -> site: x forward, y left)."""
    ground = ground or _flat
    to_machine = machine.inverse()
    lines = [f"Calibration board: {board.describe()}. The machine stands still with the arm as for the capture; "
             f"hold the board printed side toward the boom camera, its long edge across the machine, the whole "
             f"board and its white border in view. Directions are seen from above, on a clock face with 12 o'clock "
             f"straight ahead of the machine and 6 o'clock toward it. Capture one stereo pair at each of these "
             f"{len(views)} poses:"]
    for i, view in enumerate(views, 1):
        centre = view.pose.apply(board.centre())
        local = to_machine.apply(centre)
        face = to_machine.rotation @ -np.asarray(view.pose.rotation)[:, 2]  # out of the printed side
        tilt = math.degrees(math.acos(float(np.clip(face[2], -1.0, 1.0))))  # from lying level, face up
        azimuth = math.degrees(math.atan2(face[1], face[0]))  # where the face looks, 0: ahead, 90: left
        hour = round(-azimuth / 30.0) % 12 or 12  # a clock face over the site: 12 ahead, 6 toward the machine
        long_edge = to_machine.rotation @ np.asarray(view.pose.rotation)[:, 0]
        turn = (math.degrees(math.atan2(-long_edge[0], long_edge[1])) + 90.0) % 180.0 - 90.0  # from across
        side = "left" if local[1] >= 0 else "right"
        facing = "level, face up" if tilt < 3 else f"face tilted {tilt:.0f} deg from level toward {hour} o'clock"
        edge = ("long edge across the machine" if abs(turn) < 3 else
                f"long edge turned {abs(turn):.0f} deg {'anticlockwise' if turn > 0 else 'clockwise'} "
                f"from across the machine")
        lines.append(f"{i:2d}. centre {local[0]:.1f} m in front of the swing axis, {abs(local[1]):.1f} m to the "
                     f"{side}, {view.height:.1f} m above the ground ({view.distance:.1f} m from the camera); "
                     f"{facing}; {edge}")
    return lines


__all__ = ["PATTERN", "PlannedView", "fits", "instructions", "plan_captures"]
