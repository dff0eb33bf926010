"""Which stereo pairs see the ROI: choosing the views the dense surface is matched in.

Dense matching costs the same whatever share of an image shows the ROI, so the pairs
to match are the few that together see all of it, each cell at least ``depth`` times
(points from several views average their errors and fill each other's holes). The
ROI is sampled on a coarse lattice at the prior map's heights (level at the median
where the map is unknown); a pair sees a sample when it projects inside its left
image. :func:`choose_views` is a greedy set cover over those samples: coverage first,
then depth.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.grid import HeightMap
from earthcut.model.messages import StereoPair

from .base import roi_grid
from .evaluation import roi_cells

FloatArray = NDArray[np.float64]

VIEW_CELL = 0.1  # m: lattice of ROI samples tested for visibility


def roi_samples(roi: FloatArray, prior: HeightMap | None = None, cell: float = VIEW_CELL) -> FloatArray:
    """Points ``(N, 3)`` on a ``cell`` lattice inside the ROI, at the prior's heights (else level at 0 m)."""
    grid = roi_grid(roi, cell, 0.0)
    xs, ys = grid.centres()
    inside = roi_cells(grid, roi)
    xy = np.column_stack([xs[inside], ys[inside]])
    z = prior.at(xy) if prior is not None else np.zeros(len(xy))
    fill = float(np.nanmedian(z)) if np.isfinite(z).any() else 0.0
    return np.column_stack([xy, np.nan_to_num(z, nan=fill)])


def visibility(pairs: Sequence[StereoPair], poses: Sequence[Transform], points: FloatArray) -> NDArray[np.bool_]:
    """``(n_pairs, N)``: whether each pair's left camera (at ``poses``) sees each point inside its image."""
    k = pairs[0].intrinsics
    rotations = np.stack([np.asarray(p.rotation) for p in poses])
    centres = np.stack([np.asarray(p.translation) for p in poses])
    local = np.einsum("pji,pnj->pni", rotations, points[None, :, :] - centres[:, None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        u = k.fx * local[..., 0] / local[..., 2] + k.cx
        v = k.fy * local[..., 1] / local[..., 2] + k.cy
    return (local[..., 2] > 0) & (u >= 0) & (u <= k.width - 1) & (v >= 0) & (v <= k.height - 1)


def choose_views(visible: NDArray[np.bool_], count: int, depth: int = 2) -> list[int]:
    """Up to ``count`` pairs that cover the samples first, then see them ``depth`` times (greedy).

    Each pick is the pair that sees the most samples no chosen pair sees yet; among pairs
    adding (almost) none, the one adding most of the views the samples still need; ties go
    to the middle of the sweep. Stops early when no pair adds a view a sample needs.
    """
    n_pairs, n_samples = visible.shape
    middle = 0.5 * (n_pairs - 1)
    order = sorted(range(n_pairs), key=lambda i: abs(i - middle))
    seen = np.zeros(n_samples, dtype=np.int64)
    chosen: list[int] = []
    negligible = max(1, n_samples // 50)  # fewer new samples than this: coverage is done
    for _ in range(min(count, n_pairs)):
        candidates = [i for i in order if i not in chosen]
        new = np.array([np.count_nonzero(visible[i] & (seen == 0)) for i in candidates])
        more = np.array([np.count_nonzero(visible[i] & (seen < depth)) for i in candidates])
        key = np.where(new >= negligible, new, 0) * (n_samples + 1) + more  # coverage first, then depth
        best = int(np.argmax(key))
        if more[best] == 0:
            break
        chosen.append(candidates[best])
        seen += visible[candidates[best]]
    return sorted(chosen)


def visible_share(pair: StereoPair, points: FloatArray) -> float:
    """Share of site points ``(N, 3)`` that project into the pair's left image at its pose prior."""
    if not len(points):
        return 0.0
    return float(visibility([pair], [pair.pose_prior], points)[0].mean())


__all__ = ["VIEW_CELL", "choose_views", "roi_samples", "visibility", "visible_share"]
