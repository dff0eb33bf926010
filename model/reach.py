"""Which points of the site the bucket tip can work from which base locations.

A site point can be worked from a base location when its horizontal distance from the
swing axis lies between the nearest and farthest tip radius at the height the tip must
reach there (the initial ground to cut it, the target to grade it), and outside the
crawler's footprint. Reach against height is tabulated per machine (:class:`ReachTable`, rows
filled on demand) and interpolated, so whole ROIs are checked in one array pass.
Used by the mission checks and the preflight behaviour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frames import BasePose
from .workspace import WorkspaceSampler

FloatArray = NDArray[np.float64]


class ReachTable:
    """Nearest and farthest tip radius against height above track bottom.

    Tabulated every ``spacing`` metres and interpolated linearly; table rows are
    computed on first use only (a ROI spans a few metres of height, the workspace
    twenty), each costing one pass over the workspace arcs.
    """

    def __init__(self, sampler: WorkspaceSampler, inner: float, spacing: float = 0.1):
        self.sampler = sampler
        self.inner = inner
        self.spacing = spacing
        self.lowest, self.highest = sampler.lowest_tip(), sampler.highest_tip()
        self.z = np.arange(np.floor(self.lowest / spacing), np.ceil(self.highest / spacing) + 1) * spacing
        self.near = np.full(len(self.z), np.nan)
        self.far = np.full(len(self.z), np.nan)
        self.filled = np.zeros(len(self.z), dtype=bool)

    def _fill(self, rows: NDArray[np.intp]) -> None:
        # the rows asked for and not yet filled, in order, each once (as np.unique gives them, without its sort
        # and without importing numpy.ma, which np.unique asks whether the rows are masked)
        wanted = np.zeros(len(self.z), dtype=bool)
        wanted[rows] = True
        todo = np.flatnonzero(wanted & ~self.filled)
        if todo.size:
            near, far = self.sampler.reach_at_height(self.z[todo])
            self.near[todo] = np.maximum(near, self.inner)
            self.far[todo] = far
            self.filled[todo] = True

    def limits(self, z: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(nearest, farthest) radius at heights ``z``; NaN where the tip cannot get there."""
        z = np.asarray(z, dtype=float)
        finite = np.isfinite(z)
        position = np.clip((np.where(finite, z, self.z[0]) - self.z[0]) / self.spacing, 0.0, len(self.z) - 1.0)
        below = np.floor(position).astype(np.intp)
        above = np.minimum(below + 1, len(self.z) - 1)
        self._fill(np.concatenate([below.ravel(), above.ravel()]))
        t = position - below
        near = (1 - t) * self.near[below] + t * self.near[above]  # NaN beyond the workspace stays NaN
        far = (1 - t) * self.far[below] + t * self.far[above]
        outside = ~finite | (z < self.lowest) | (z > self.highest)
        return np.where(outside, np.nan, near), np.where(outside, np.nan, far)


@dataclass(frozen=True)
class Reach:
    """How each point relates to each base location."""

    distance: FloatArray  # (P, B) horizontal distance from the swing axis [m]
    near: FloatArray  # (P, B) nearest workable radius at the point's heights [m]
    far: FloatArray  # (P, B) farthest (NaN: height out of reach)

    @property
    def ok(self) -> NDArray[np.bool_]:
        """(P, B) whether the point can be worked from the base location."""
        with np.errstate(invalid="ignore"):
            return (self.distance >= self.near) & (self.distance <= self.far)

    @property
    def covered(self) -> NDArray[np.bool_]:
        """(P,) whether at least one base location works the point."""
        return self.ok.any(axis=1)

    def nearest_base(self, point: int) -> int:
        return int(np.argmin(self.distance[point]))


def reach(table: ReachTable, bases: Sequence[BasePose], points: ArrayLike, heights: ArrayLike) -> Reach:
    """Reach of site ``points`` (P, 2) whose tip heights ``heights`` (P, K) must all be reached."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    heights = np.asarray(heights, dtype=float).reshape(len(points), -1)
    xy = np.array([[b.x, b.y] for b in bases], dtype=float).reshape(-1, 2)
    bz = np.array([b.z for b in bases], dtype=float)
    distance = np.linalg.norm(points[:, None, :] - xy[None, :, :], axis=-1)
    near, far = table.limits(heights[:, None, :] - bz[None, :, None])  # (P, B, K)
    return Reach(distance, near.max(axis=-1), far.min(axis=-1))


def sample_outline(vertices: ArrayLike, spacing: float = 0.5) -> tuple[FloatArray, NDArray[np.intp]]:
    """Points along a closed polygon: its vertices and samples at most ``spacing`` apart on its edges.

    Returns the points (N, 2) and, for each, the index of the vertex it is or the edge
    (from that vertex to the next) it lies on.
    """
    v = np.asarray(vertices, dtype=float)
    ends = np.roll(v, -1, axis=0)
    counts = np.maximum(np.ceil(np.linalg.norm(ends - v, axis=1) / spacing).astype(int), 1)
    owners = np.repeat(np.arange(len(v)), counts)
    starts = np.cumsum(counts) - counts
    t = (np.arange(counts.sum()) - starts[owners]) / counts[owners]
    points = v[owners] + t[:, None] * (ends - v)[owners]
    return points, owners.astype(np.intp)
