"""The dump area: the part of the site where the bucket is emptied and the spoil pile may stand.

The mission's ``dump_site`` becomes one :class:`DumpArea` on the blackboard — a polygon (a disc
is a fine polygon, :meth:`DumpArea.disc`); the planner chooses where in it each load lands,
and the report judges the pile against it. Heights are measured from the *original* ground
(``floor``, the site before the mission), so that a pile's height means the same on level and
on sloping ground.

The machine's *tail-swing envelope* is the cylinder the house and counterweight sweep round
the swing axis (``upper.tail_swing_radius`` of the machine file): a pile inside it would be hit
when the house swings. :func:`envelope_clearance` says how far points are outside it, per base
location; :func:`can_dump_over` whether the bucket can be held over a point at a height.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frames import BasePose
from .grid import HeightMap
from .kinematics import ArmKinematics
from .work_share import polygon_contains
from .zones import ExclusionZone, OverheadLine

FloatArray = NDArray[np.float64]

#: default clearance of the pile below the release height [m] (``max_pile_height`` when a mission
#: gives none): the opened bucket hangs its cutting edge this far above the highest pile it allows
PILE_CLEARANCE = 0.5
#: least clearance the pile keeps outside the tail-swing envelope [m]: where loads land is a few
#: decimetres uncertain, and the house's body box (its corners 3.53 m out on the HX300) lies
#: outside the rounded counterweight's 3.20 m
SWING_CLEARANCE = 0.5
#: bucket angles (pin -> edge, from the horizontal) a load is carried at: opening straight up, +-20 deg [rad]
CARRY_ANGLES = np.radians([-180.0, -170.0, -190.0, -160.0, -200.0])
#: sides of the polygon a disc is drawn with (its edge within 0.1 % of the radius)
DISC_SIDES = 72


@dataclass(frozen=True, eq=False)
class DumpArea:
    """Where loads are dumped: a polygon on the site, the release height and the pile's limit."""

    outline: FloatArray  #: (N, 2) vertices in order (either way round) [m, site frame]; the pile stays inside
    release_height: float  #: cutting edge above the original ground when the bucket opens [m]
    max_pile_height: float  #: highest the pile may rise above the original ground [m]
    floor: HeightMap | float = 0.0  #: the original ground under the area (a height map or one level) [m]
    #: exclusion zones the arm must not swing over and overhead lines it must keep clear of on its way to and from
    #: the area (the mission's, :mod:`.zones`): the planner chooses the swing direction and the place in the area by
    #: them, and checks every planned cycle against them
    keep_out: tuple[ExclusionZone | OverheadLine, ...] = ()

    @staticmethod
    def disc(x: float, y: float, radius: float, release_height: float, max_pile_height: float,
             floor: HeightMap | float = 0.0) -> "DumpArea":
        """A round dump area (a polygon of :data:`DISC_SIDES` sides through the circle)."""
        angle = np.arange(DISC_SIDES) * 2.0 * np.pi / DISC_SIDES
        outline = np.column_stack([x + radius * np.cos(angle), y + radius * np.sin(angle)])
        return DumpArea(outline, release_height, max_pile_height, floor)

    @property
    def centre(self) -> tuple[float, float]:
        """The polygon's centroid [m]."""
        return polygon_centroid(self.outline)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) [m]."""
        v = np.asarray(self.outline, dtype=float)
        return float(v[:, 0].min()), float(v[:, 0].max()), float(v[:, 1].min()), float(v[:, 1].max())

    @property
    def clearance(self) -> float:
        """How far the release stays above the highest pile the area allows [m]."""
        return self.release_height - self.max_pile_height

    def contains(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.bool_]:
        """Whether site points lie in the area (its edge included)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return polygon_contains(np.asarray(self.outline, dtype=float), x, y)

    def floor_at(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Original ground at site points (the height map's border values beyond it)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if not isinstance(self.floor, HeightMap):
            return np.full(x.shape, float(self.floor))
        grid = self.floor.grid
        xs, ys = grid.x_centres(), grid.y_centres()
        points = np.stack([np.clip(x, xs[0], xs[-1]), np.clip(y, ys[0], ys[-1])], axis=-1)
        return grid.sample(self.floor.heights, points)


def polygon_centroid(vertices: ArrayLike) -> tuple[float, float]:
    """Area centroid of a polygon (N, 2), either way round; the vertices' mean when it has no area."""
    v = np.asarray(vertices, dtype=float)
    w = np.roll(v, -1, axis=0)
    cross = v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]
    if abs(cross.sum()) < 1e-12:
        return float(v[:, 0].mean()), float(v[:, 1].mean())
    c = ((v + w) * cross[:, None]).sum(axis=0) / (3.0 * cross.sum())
    return float(c[0]), float(c[1])


def envelope_clearance(points: ArrayLike, bases: Sequence[BasePose], tail_swing_radius: float) -> FloatArray:
    """(N, B): horizontal distance of site points (N, 2) outside each base location's tail-swing circle [m]
    (negative inside it)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    axes = np.array([[b.x, b.y] for b in bases], dtype=float).reshape(-1, 2)
    return np.linalg.norm(points[:, None, :] - axes[None, :, :], axis=-1) - tail_swing_radius


def can_dump_over(kinematics: ArmKinematics, distance: ArrayLike, edge_height: ArrayLike) -> NDArray[np.bool_]:
    """Whether the bucket pin can stand over points ``distance`` from the swing axis with a load held (one of
    :data:`CARRY_ANGLES`) and the opened bucket's edge hanging down to ``edge_height`` above track bottom."""
    d, z = np.broadcast_arrays(np.asarray(distance, dtype=float), np.asarray(edge_height, dtype=float))
    length = float(kinematics.link_lengths[2])
    phi = CARRY_ANGLES.reshape((1,) * d.ndim + (-1,))
    result = kinematics.ik(d[..., None] + length * np.cos(phi), z[..., None] + length + length * np.sin(phi), phi)
    return np.asarray(result.ok).any(axis=-1)


__all__ = ["CARRY_ANGLES", "DumpArea", "PILE_CLEARANCE", "SWING_CLEARANCE", "can_dump_over", "envelope_clearance",
           "polygon_centroid"]
