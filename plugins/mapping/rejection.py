"""Dropping LiDAR points that cannot be ground: out of range, or on the machine itself.

Body-box rejection follows the paper (section V, Fig. 4c): every point inside one
of the machine's boxes at the scan's configuration is dropped, using the model's
:meth:`earthcut.model.bodies.BoxSet.contains_xyz` (pre-checks against the boxes'
bounds and footprint raster keep the exact test to the few points near the machine).

A scan's pose and configuration are *measured*: boxes on the links that turn with
the sensor (cabin, boom, stick, bucket for a LiDAR on the cabin or boom) share its
swing error, but the crawler's boxes do not swing, so a swing error of ``delta``
moves the sensor's hits on the crawler by ``rho * delta`` (``rho`` their distance from the
swing axis: ~10 cm per degree at the crawler's corners) out of the crawler's box.
:func:`swing_turned` gives those boxes turned through the swing's uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.bodies import BoxSet
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.model.machine import Machine

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]


def range_mask(points: FloatArray, min_range: float, max_range: float, out: NDArray[np.bool_],
               tmp: FloatArray, tmp2: FloatArray) -> None:
    """``out = min_range <= |p| <= max_range`` for sensor-frame points ``(n, 3)`` (False for NaN)."""
    np.multiply(points[:, 0], points[:, 0], out=tmp)
    np.multiply(points[:, 1], points[:, 1], out=tmp2)
    tmp += tmp2
    np.multiply(points[:, 2], points[:, 2], out=tmp2)
    tmp += tmp2
    np.less_equal(tmp, max_range**2, out=out)
    out &= tmp >= min_range**2


def boxes_at(machine: Machine, qs: list[FloatArray], bases: list[BasePose]) -> list[BoxSet]:
    """The machine's body boxes at several configurations (one batched kinematics call when the base is shared).

    Points inside them, grown by a margin, are the machine seeing itself:
    :meth:`BoxSet.contains_xyz` finds them.
    """
    if not qs:
        return []
    if all(b == bases[0] for b in bases):
        batch = machine.body_boxes(np.stack(qs), bases[0])
        return [BoxSet(batch.names, batch.centres[i], batch.rotations[i], batch.half_extents)
                for i in range(len(qs))]
    return [machine.body_boxes(q, b) for q, b in zip(qs, bases)]


#: largest distance from a swung box to the nearest of its sampled copies [m] (added to their size)
SWING_SAMPLE_GAP = 0.05


@dataclass(frozen=True)
class TurnedBoxes:
    """Copies of boxes turned about the swing axis, grown, with their common bounds (see :func:`swing_turned`)."""

    centres: FloatArray  # (K, 3)
    rotations: FloatArray  # (K, 3, 3); columns are the box axes
    half_extents: FloatArray  # (K, 3), grown already
    lo: FloatArray  # (3,) common axis-aligned bounds
    hi: FloatArray

    def contains_xyz(self, x: FloatArray, y: FloatArray, z: FloatArray,
                     known: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
        """Which points lie inside any copy (or are ``known`` to be on the machine already).

        The bounds first, skipping the ``known`` points, then the exact test per copy on the few left.
        """
        lo, hi = self.lo, self.hi
        near = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])
        inside = np.zeros(len(x), dtype=bool) if known is None else known.copy()
        if known is not None:
            near &= ~known
        candidates = np.flatnonzero(near)
        if candidates.size:
            cx, cy, cz = x[candidates], y[candidates], z[candidates]
            hit = np.zeros(candidates.size, dtype=bool)
            for centre, rotation, half in zip(self.centres, self.rotations, self.half_extents):  # a few copies
                dx, dy, dz = cx - centre[0], cy - centre[1], cz - centre[2]  # local = R^T (p - c)
                ok = np.abs(dx * rotation[0, 0] + dy * rotation[1, 0] + dz * rotation[2, 0]) <= half[0]
                ok &= np.abs(dx * rotation[0, 1] + dy * rotation[1, 1] + dz * rotation[2, 1]) <= half[1]
                ok &= np.abs(dx * rotation[0, 2] + dy * rotation[1, 2] + dz * rotation[2, 2]) <= half[2]
                hit |= ok
            inside[candidates] = hit
        return inside


def swing_turned(boxes: BoxSet, fixed: NDArray[np.bool_], base: BasePose, angle: float,
                 margin: float = 0.0) -> TurnedBoxes | None:
    """Copies of the ``fixed`` boxes grown by ``margin`` and turned about the swing axis through
    ``[-angle, angle]`` (None without an angle or such boxes).

    The copies are spaced so that every point of a grown box, turned by any angle in the
    range, lies within ``SWING_SAMPLE_GAP`` of the same point of one of them, and are grown
    by that much more. So a point inside the grown box at any swing offset up to ``angle``
    is inside a copy.
    """
    if angle <= 0.0 or not fixed.any():
        return None
    axis = np.array([base.x, base.y, 0.0])
    index = np.flatnonzero(fixed)
    signs = np.array(np.meshgrid([-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0])).reshape(3, -1).T  # (8, 3)
    offsets = signs[None] * (boxes.half_extents[index] + margin)[:, None, :]  # (F, 8, 3) in the box frames
    corners = np.einsum("bij,bkj->bki", boxes.rotations[index], offsets) + (boxes.centres[index] - axis)[:, None, :]
    reach = float(np.hypot(corners[..., 0], corners[..., 1]).max())  # a box's farthest point from the axis: a corner
    # a turn by t moves a point at reach by <= reach * t: copies every 2 * gap / reach radians
    count = int(np.ceil(2.0 * angle * reach / (2.0 * SWING_SAMPLE_GAP))) + 1
    turns = np.linspace(-angle, angle, count)
    c, s = np.cos(turns), np.sin(turns)
    turn = np.zeros((count, 3, 3))
    turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1], turn[:, 2, 2] = c, -s, s, c, 1.0
    centres = (np.einsum("tij,bj->tbi", turn, boxes.centres[index] - axis) + axis).reshape(-1, 3)
    rotations = np.einsum("tij,bjk->tbik", turn, boxes.rotations[index]).reshape(-1, 3, 3)
    half = np.tile(boxes.half_extents[index] + margin + SWING_SAMPLE_GAP, (count, 1))
    reach_xyz = (np.abs(rotations) @ half[..., None])[..., 0]
    return TurnedBoxes(centres, rotations, half, (centres - reach_xyz).min(axis=0), (centres + reach_xyz).max(axis=0))


def footprint_cells(boxes: BoxSet, select: NDArray[np.bool_] | None, margin: float, grid: GridSpec) -> IndexArray:
    """Flat indices of the map cells under the axis-aligned footprints of the selected boxes, grown by ``margin``."""
    lo, hi = boxes.bounds(margin)
    if select is not None:
        lo, hi = lo[select], hi[select]
    ny, nx = grid.shape
    (x0, y0), cell = grid.origin, grid.cell
    ix0 = np.clip(np.floor((lo[:, 0] - x0) / cell).astype(int), 0, nx)
    ix1 = np.clip(np.floor((hi[:, 0] - x0) / cell).astype(int) + 1, 0, nx)
    iy0 = np.clip(np.floor((lo[:, 1] - y0) / cell).astype(int), 0, ny)
    iy1 = np.clip(np.floor((hi[:, 1] - y0) / cell).astype(int) + 1, 0, ny)
    blocks = [(np.arange(iy0[b], iy1[b])[:, None] * nx + np.arange(ix0[b], ix1[b])[None, :]).ravel()
              for b in range(len(lo))]  # one small block per box
    return np.concatenate(blocks) if blocks else np.zeros(0, dtype=np.intp)
