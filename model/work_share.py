"""Which part of the ROI each base location is responsible for, and the excavation planes that cover it.

One answer used by everyone who asks "what is this base location's work": the dig
cycles (where to plan, which planes), the stopping rule (is *this* share done), the
inspection and the report. A site point belongs to the base location whose swing
axis is nearest (a Voronoi split of the ROI, earlier base locations winning ties),
so neighbouring shares meet half way and never overlap.

The planes are the swing angles of excavation planes one bucket width apart
(measured at the share's far edge, with ``overlap``) that together sweep the share.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frames import BasePose, wrap_angle

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class WorkShare:
    """One base location's share of the ROI: a polygon in the site frame and the planes covering it."""

    index: int  #: position of the base location in the mission's visiting order
    base: BasePose
    polygon: FloatArray  #: (M, 2) site-frame vertices; empty (0, 2) when the share is empty
    planes: tuple[float, ...]  #: swing angles [rad] (base frame) of the excavation planes, ascending

    @property
    def empty(self) -> bool:
        return len(self.polygon) < 3

    def contains(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.bool_]:
        """Whether site points lie inside the share (even-odd rule; boundary points count as inside)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if self.empty:
            return np.zeros(np.broadcast(x, y).shape, dtype=bool)
        return polygon_contains(self.polygon, x, y)


def polygon_contains(polygon: FloatArray, x: FloatArray, y: FloatArray, edge: float = 1e-9) -> NDArray[np.bool_]:
    """Even-odd point-in-polygon test, vectorised over points; points within ``edge`` of a side count as in."""
    px, py = polygon[:, 0], polygon[:, 1]
    qx, qy = np.roll(px, -1), np.roll(py, -1)
    xs, ys = x[..., None], y[..., None]
    straddles = (py > ys) != (qy > ys)
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing = px + (ys - py) * (qx - px) / (qy - py)
    inside = (np.count_nonzero(straddles & (xs < crossing), axis=-1) % 2) == 1
    # distance to each side, for points on the boundary
    dx, dy = qx - px, qy - py
    length2 = np.maximum(dx * dx + dy * dy, 1e-18)
    t = np.clip(((xs - px) * dx + (ys - py) * dy) / length2, 0.0, 1.0)
    near = np.hypot(xs - (px + t * dx), ys - (py + t * dy)).min(axis=-1) <= edge
    return inside | near


def clip_half_plane(polygon: FloatArray, normal: FloatArray, offset: float) -> FloatArray:
    """The part of ``polygon`` where ``normal . p <= offset`` (one Sutherland-Hodgman pass)."""
    if len(polygon) == 0:
        return polygon
    side = polygon @ normal - offset
    out: list[FloatArray] = []
    for i in range(len(polygon)):  # a handful of vertices: no hot path
        a, b = polygon[i], polygon[(i + 1) % len(polygon)]
        sa, sb = side[i], side[(i + 1) % len(polygon)]
        if sa <= 0.0:
            out.append(a)
        if (sa < 0.0 < sb) or (sb < 0.0 < sa):
            out.append(a + (b - a) * (sa / (sa - sb)))
    return np.array(out, dtype=float).reshape(-1, 2)


def share_polygons(roi: ArrayLike, bases: Sequence[BasePose]) -> list[FloatArray]:
    """The ROI split among base locations by nearest swing axis (each polygon possibly empty)."""
    roi = np.asarray(roi, dtype=float)
    centres = np.array([[b.x, b.y] for b in bases], dtype=float)
    shares = []
    for i, c in enumerate(centres):
        part = roi
        for j, other in enumerate(centres):
            if i == j or np.allclose(c, other):
                continue
            # closer to c than to other:  (other - c) . p <= (|other|^2 - |c|^2) / 2
            normal = other - c
            part = clip_half_plane(part, normal, 0.5 * float(other @ other - c @ c))
            if len(part) < 3:
                break
        if len(part) >= 3 and _area(part) < 1e-9:
            part = np.zeros((0, 2))
        shares.append(part if len(part) >= 3 else np.zeros((0, 2)))
    return shares


def _area(polygon: FloatArray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def covering_planes(polygon: FloatArray, base: BasePose, bucket_width: float, overlap: float = 0.2,
                    sample_step: float = 0.05) -> tuple[float, ...]:
    """Swing angles of planes one bucket width apart (less ``overlap``) that sweep ``polygon`` from ``base``.

    The spacing is set at the share's farthest point, where planes fan out most, so
    neighbouring planes' bucket strips overlap everywhere inside the share.
    """
    if len(polygon) < 3:
        return ()
    points = _sample_inside(polygon, sample_step)
    if not len(points):
        return ()
    dx, dy = points[:, 0] - base.x, points[:, 1] - base.y
    bearing = wrap_angle(np.arctan2(dy, dx) - base.yaw)
    # unwrap about the share's mean direction so a share behind the machine does not split at +-pi
    mean = math.atan2(float(np.sin(bearing).mean()), float(np.cos(bearing).mean()))
    rel = wrap_angle(bearing - mean)
    r_far = float(np.hypot(dx, dy).max())
    spacing = (1.0 - overlap) * bucket_width / max(r_far, bucket_width)
    lo, hi = float(rel.min()), float(rel.max())
    half = 0.5 * bucket_width / max(r_far, bucket_width)  # a plane's strip reaches half a bucket either side
    span = max(hi - lo - 2.0 * half, 0.0)
    count = int(math.ceil(span / spacing)) + 1
    centre = 0.5 * (lo + hi)
    offsets = (np.arange(count) - 0.5 * (count - 1)) * (span / max(count - 1, 1) if count > 1 else 0.0)
    return tuple(float(wrap_angle(mean + centre + o)) for o in offsets)


def _sample_inside(polygon: FloatArray, step: float) -> FloatArray:
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    xs = np.arange(lo[0] + 0.5 * step, hi[0], step)
    ys = np.arange(lo[1] + 0.5 * step, hi[1], step)
    gx, gy = np.meshgrid(xs, ys)
    inside = polygon_contains(polygon, gx, gy)
    return np.column_stack([gx[inside], gy[inside]])


def work_shares(roi: ArrayLike, bases: Sequence[BasePose], bucket_width: float,
                overlap: float = 0.2) -> list[WorkShare]:
    """Every base location's share of the ROI and its covering planes, in visiting order."""
    polygons = share_polygons(roi, bases)
    return [WorkShare(i, base, poly, covering_planes(poly, base, bucket_width, overlap))
            for i, (base, poly) in enumerate(zip(bases, polygons))]
