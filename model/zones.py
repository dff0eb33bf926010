"""Site zones the machine must keep out of: exclusion zones, overhead lines and buried services.

* An :class:`ExclusionZone` is a prism: a polygon in the site frame between two heights
  (default: the whole column). No part of the machine may enter it or swing over it.
* An :class:`OverheadLine` is a polyline of 3-D points with a clearance radius: no part may
  come within ``clearance`` of it.
* A :class:`BuriedService` is a polygon with a depth below the *initial* ground: the bucket must
  stay above ``ground - depth`` over it.

The geometry is vectorised over points: the machine's body boxes are sampled on a lattice
(:func:`box_points`), whose every point of a box lies within ``slack`` of a lattice point, so a
distance from the samples less ``slack`` is a lower bound on the box's own distance.
:func:`intrusions` compares those bounds with a margin per box (the machine's stopping
distance, :mod:`.stopping`). Used by the mission checks, ``WithinWorkspace?`` every tick and
the planner's choice of the swing to the dump.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bodies import BoxSet
from .grid import HeightMap

FloatArray = NDArray[np.float64]

#: lattice spacing the body boxes are sampled with for the check every tick [m]
TICK_STEP = 0.25
#: the parts a buried service's depth applies to (the only part that digs)
DIGGING_PARTS = ("bucket",)


@dataclass(frozen=True, eq=False)
class ExclusionZone:
    """A polygon (N, 2) between ``z_low`` and ``z_high`` (site frame) no part may enter or swing over."""

    name: str
    polygon: FloatArray
    z_low: float = -math.inf
    z_high: float = math.inf

    def distances(self, points: ArrayLike) -> FloatArray:
        """Euclidean distance of site points (..., 3) to the prism (0 inside)."""
        p = np.asarray(points, dtype=float)
        flat = polygon_distances(p[..., :2], self.polygon)
        below, above = self.z_low - p[..., 2], p[..., 2] - self.z_high
        return np.hypot(flat, np.maximum(np.maximum(below, above), 0.0))

    def signed_distances(self, points: ArrayLike) -> FloatArray:
        """:meth:`distances` outside the prism, minus the depth to its nearest face inside (a direction out of it
        for a constraint's gradient, where the distance is flat at 0)."""
        p = np.asarray(points, dtype=float)
        gap = edge_distances(p[..., :2], self.polygon)
        inside = contains(self.polygon, p[..., :2].reshape(-1, 2)).reshape(p.shape[:-1])
        below, above = self.z_low - p[..., 2], p[..., 2] - self.z_high
        vertical = np.maximum(below, above)
        outside = np.hypot(np.where(inside, 0.0, gap), np.maximum(vertical, 0.0))
        depth = np.minimum(gap, -vertical)
        return np.where(inside & (vertical <= 0.0), -depth, outside)


@dataclass(frozen=True, eq=False)
class OverheadLine:
    """A polyline (M >= 2, 3) no part may come within ``clearance`` of."""

    name: str
    points: FloatArray
    clearance: float

    def distances(self, points: ArrayLike) -> FloatArray:
        """Distance of site points (..., 3) to the clearance tube round the line (0 inside)."""
        return np.maximum(self.signed_distances(points), 0.0)

    def signed_distances(self, points: ArrayLike) -> FloatArray:
        """Distance to the line less the clearance: negative inside the tube."""
        return polyline_distances(points, self.points) - self.clearance


@dataclass(frozen=True, eq=False)
class BuriedService:
    """A polygon (N, 2) over which the bucket stays above ``depth`` below the initial ground (``ground``)."""

    name: str
    polygon: FloatArray
    depth: float
    ground: HeightMap | float = 0.0

    def lowest(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Lowest height the bucket may reach at site points: the initial ground less ``depth``."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if not isinstance(self.ground, HeightMap):
            return np.full(x.shape, float(self.ground) - self.depth)
        grid = self.ground.grid
        xs, ys = grid.x_centres(), grid.y_centres()
        pts = np.stack([np.clip(x, xs[0], xs[-1]), np.clip(y, ys[0], ys[-1])], axis=-1)
        return grid.sample(self.ground.heights, pts) - self.depth

    def heights_above(self, points: ArrayLike) -> FloatArray:
        """Height of site points (..., 3) above the lowest allowed height; +inf outside the polygon."""
        p = np.asarray(points, dtype=float)
        inside = polygon_distances(p[..., :2], self.polygon) == 0.0
        return np.where(inside, p[..., 2] - self.lowest(p[..., 0], p[..., 1]), np.inf)


@dataclass(frozen=True)
class SiteZones:
    """Every zone of a site (a mission's ``zones:`` section once loaded)."""

    exclusions: tuple[ExclusionZone, ...] = ()
    lines: tuple[OverheadLine, ...] = ()
    services: tuple[BuriedService, ...] = ()

    @property
    def empty(self) -> bool:
        return not (self.exclusions or self.lines or self.services)


@dataclass(frozen=True)
class Intrusion:
    """A body box within its margin of a zone: which zone, which part, how far it is and the margin kept."""

    zone: str
    kind: str  #: "exclusion zone", "overhead line" or "buried service"
    part: str
    distance: float  #: lower bound of the part's distance to the zone [m] (0: in it); for a service, its height
    margin: float  #: the distance the part must keep (its stopping distance) [m]
    index: int = field(default=0)  #: configuration of a batch it was found at

    def sentence(self) -> str:
        if self.kind == "buried service":
            return (f"bucket {max(self.distance, 0.0):.2f} m above buried service '{self.zone}''s allowed depth, "
                    f"within its stopping margin {self.margin:.2f} m")
        where = "in" if self.distance <= 0.0 else f"{self.distance:.2f} m from"
        return f"{self.part} {where} {self.kind} '{self.zone}', within its stopping margin {self.margin:.2f} m"


# ----------------------------------------------------------------------------- plane and space distances


def polygon_distances(points: ArrayLike, polygon: ArrayLike) -> FloatArray:
    """Distance of plane points (..., 2) to a polygon (N, 2) [m]: 0 inside or on it, else to its nearest edge."""
    p = np.asarray(points, dtype=float)
    gap = edge_distances(p, polygon)
    return np.where(contains(polygon, p.reshape(-1, 2)).reshape(p.shape[:-1]), 0.0, gap)


def edge_distances(points: ArrayLike, polygon: ArrayLike) -> FloatArray:
    """Distance of plane points (..., 2) to a polygon's nearest edge [m], inside or out."""
    p = np.asarray(points, dtype=float)
    v = np.asarray(polygon, dtype=float)
    flat = p.reshape(-1, 2)
    x, y = flat[:, :1], flat[:, 1:]  # (P, 1): coordinate arithmetic against the edges (N,), no (P, N, 2) arrays
    ax, ay = v[:, 0], v[:, 1]
    bx, by = np.roll(ax, -1) - ax, np.roll(ay, -1) - ay
    dx, dy = x - ax, y - ay
    t = np.clip((dx * bx + dy * by) / np.maximum(bx * bx + by * by, 1e-12), 0.0, 1.0)
    return np.sqrt(((dx - t * bx) ** 2 + (dy - t * by) ** 2).min(axis=1)).reshape(p.shape[:-1])


def contains(polygon: ArrayLike, points: ArrayLike) -> NDArray[np.bool_]:
    """Even-odd point-in-polygon test of plane points (P, 2)."""
    v = np.asarray(polygon, dtype=float)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    (x1, y1), (x2, y2) = v.T[:, None, :], np.roll(v, -1, axis=0).T[:, None, :]
    x, y = p[:, :1], p[:, 1:]
    crosses = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    return (np.count_nonzero(crosses & (x < x_at), axis=1) % 2) == 1


def polyline_distances(points: ArrayLike, line: ArrayLike) -> FloatArray:
    """Distance of points (..., 3) to a polyline (M, 3) [m]: to its nearest segment."""
    p = np.asarray(points, dtype=float)
    v = np.asarray(line, dtype=float)
    flat = p.reshape(-1, 3)
    a, ab = v[:-1], v[1:] - v[:-1]
    d = [flat[:, i:i + 1] - a[:, i] for i in range(3)]  # (P, M-1) per coordinate
    t = np.clip(sum(d[i] * ab[:, i] for i in range(3)) / np.maximum((ab * ab).sum(axis=1), 1e-12), 0.0, 1.0)
    return np.sqrt(sum((d[i] - t * ab[:, i]) ** 2 for i in range(3)).min(axis=1)).reshape(p.shape[:-1])


# ----------------------------------------------------------------------------- body boxes


@functools.lru_cache(maxsize=32)
def _lattice(half_extents: tuple[tuple[float, float, float], ...], step: float) -> tuple[FloatArray, NDArray, float]:
    offsets, owner, slack = [], [], 0.0
    for b, half in enumerate(half_extents):  # a handful of boxes, once per machine and step
        counts = [max(int(math.ceil(2.0 * h / step)) + 1, 2) for h in half]
        axes = [np.linspace(-h, h, n) for h, n in zip(half, counts)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        offsets.append(grid)
        owner.append(np.full(len(grid), b))
        slack = max(slack, math.sqrt(sum((h / (n - 1)) ** 2 for h, n in zip(half, counts))))
    return np.concatenate(offsets), np.concatenate(owner), slack


def box_points(boxes: BoxSet, step: float = TICK_STEP) -> tuple[FloatArray, NDArray[np.intp], float]:
    """Lattice points of every box, ``(..., K, 3)`` (batched like the boxes), the box each belongs to ``(K,)``, and
    ``slack``: every point of a box lies within it of one of its lattice points [m]."""
    halves = tuple(tuple(float(v) for v in row) for row in np.asarray(boxes.half_extents))
    offsets, owner, slack = _lattice(halves, float(step))
    rotations = boxes.rotations[..., owner, :, :]
    points = np.einsum("...kij,kj->...ki", rotations, offsets) + boxes.centres[..., owner, :]
    return points, owner, slack


def _per_box(values: FloatArray, owner: NDArray[np.intp], boxes: int) -> FloatArray:
    """Smallest of ``values`` (..., K) per box (..., B); the lattice lists each box's points together."""
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    out = np.full(values.shape[:-1] + (boxes,), np.inf)
    out[..., owner[starts]] = np.minimum.reduceat(values, starts, axis=-1)
    return out


def clearances(zones: SiteZones, boxes: BoxSet, margins: ArrayLike, depth_margins: ArrayLike | None = None,
               step: float = TICK_STEP) -> list[tuple[str, str, FloatArray, FloatArray]]:
    """Per zone ``(name, kind, distance (..., B), margin (..., B))``: each box's distance to it (a lower bound;
    for a buried service the height above its allowed depth, +inf for the parts that do not dig) and the margin
    it must keep (``margins``; for a buried service ``depth_margins``, default ``margins``)."""
    points, owner, slack = box_points(boxes, step)
    count = len(boxes.names)
    margins = np.broadcast_to(np.asarray(margins, dtype=float), boxes.centres.shape[:-1])
    depth = margins if depth_margins is None else np.broadcast_to(np.asarray(depth_margins, float), margins.shape)
    out = []
    for zone in zones.exclusions:
        out.append((zone.name, "exclusion zone", _per_box(zone.distances(points), owner, count) - slack, margins))
    for line in zones.lines:
        out.append((line.name, "overhead line", _per_box(line.distances(points), owner, count) - slack, margins))
    digs = np.array([name in DIGGING_PARTS for name in boxes.names])
    for service in zones.services:
        above = _per_box(service.heights_above(points), owner, count) - slack
        out.append((service.name, "buried service", np.where(digs, above, np.inf), depth))
    return out


def intrusions(zones: SiteZones, boxes: BoxSet, margins: ArrayLike, depth_margins: ArrayLike | None = None,
               step: float = TICK_STEP) -> list[Intrusion]:
    """Every zone a box comes within its margin of, worst first (one per zone: its worst box and configuration)."""
    found = []
    for name, kind, distance, margin in clearances(zones, boxes, margins, depth_margins, step):
        short = np.asarray(distance - margin).reshape(-1)
        worst = int(np.argmin(short))
        if short[worst] < 0.0:
            index, box = divmod(worst, len(boxes.names))
            found.append((float(short[worst]), Intrusion(name, kind, boxes.names[box],
                                                         float(np.asarray(distance).reshape(-1)[worst]),
                                                         float(np.asarray(margin).reshape(-1)[worst]), index)))
    return [i for _, i in sorted(found, key=lambda pair: pair[0])]


__all__ = ["BuriedService", "ExclusionZone", "Intrusion", "OverheadLine", "SiteZones", "box_points", "clearances",
           "contains", "edge_distances", "intrusions", "polygon_distances", "polyline_distances"]
