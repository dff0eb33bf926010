"""Points from many stereo pairs into a fine elevation grid, robust to outliers.

Vectorised passes over a flat cell index (``np.bincount`` and sorts, no loop over
points or cells):

1. **Local slope.** Each cell's median height (one ``argsort`` of the key
   ``cell + rank-preserving height fraction`` orders every cell's points at once)
   and, from the neighbouring medians (central differences), the ground's slope;
   each point's height is carried to its cell's centre along that slope. On a 30 deg
   face a 3 cm cell spans 1.7 cm of height: without this the spread (and so the
   gate and the variance) would be the slope's, not the measurement's.
2. **Gate.** Points farther than ``reject_sigma`` robust sigmas (``1.4826 MAD`` of
   the carried heights, at least ``min_spread``) from their cell's median are
   dropped: mismatches, the machine's edges, a leftover occlusion.
3. **Estimate.** Per cell either the mean of the kept carried heights
   (``fit="mean"``, the default) or a least-squares plane ``z = a + b dx + c dy``
   about the cell centre (``fit="plane"``, the cell's own slope), ``a`` being the
   height at the centre. The spread is the std of the residuals, the variance of the
   estimate ``max(std, min_spread)^2 / n * correlation`` (``correlation``: points per
   independent measurement — neighbouring stereo points share matching windows).
   The two fits gave the same 1.04-1.07 mm median error on the Fig. 9 sweeps (dense
   points spread evenly); the plane is for sparse or uneven clouds.

Cells with fewer than ``min_count`` kept points stay unknown (NaN). About 0.2 s for
840k points on one core.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.grid import GridSpec

from .base import Reconstruction
from .config import GriddingSettings  # re-exported: the settings live apart (config.py)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAD_TO_SIGMA = 1.4826  # sigma of a normal distribution per median absolute deviation
MAX_SLOPE = 3.0  # dz/dx beyond which neighbouring medians are not trusted as the ground's slope (72 deg)


@dataclass(frozen=True)
class CellStats:
    """Per-cell results on a grid (arrays of ``grid.shape``; NaN / 0 where unknown)."""

    grid: GridSpec
    heights: FloatArray  # [m]
    std: FloatArray  # spread of the kept points about the cell's fit [m]
    counts: IntArray  # kept points
    variance: FloatArray  # of the height estimate [m^2]
    median: FloatArray  # of all points' heights, before the gate [m]
    rejected: int  # points the gate dropped
    points: int  # points on the grid


def cell_medians(cell: IntArray, values: FloatArray, n_cells: int) -> tuple[FloatArray, IntArray]:
    """Median of ``values`` per cell index ``0..n_cells-1`` (NaN where empty) and the counts, by one sort."""
    counts = np.bincount(cell, minlength=n_cells)
    median = np.full(n_cells, np.nan)
    if values.size == 0:
        return median, counts
    lo, hi = float(values.min()), float(values.max())
    fraction = (values - lo) / (hi - lo) * 0.5 if hi > lo else np.zeros_like(values)  # keeps cells apart
    ordered = values[np.argsort(cell + fraction)]
    starts = np.cumsum(counts) - counts
    has = counts > 0
    low = starts[has] + (counts[has] - 1) // 2
    high = starts[has] + counts[has] // 2
    median[has] = 0.5 * (ordered[low] + ordered[high])
    return median, counts


def _offsets(cell: IntArray, xy: FloatArray, grid: GridSpec) -> FloatArray:
    """Each point's ``(dx, dy)`` from its cell's centre [m]."""
    iy, ix = np.divmod(cell, grid.shape[1])
    return xy - np.asarray(grid.origin) - (np.column_stack([ix, iy]) + 0.5) * grid.cell


def _slopes(median: FloatArray, grid: GridSpec) -> FloatArray:
    """Per cell ``(dz/dx, dz/dy)`` from the neighbouring cells' medians (0 where they are unknown)."""
    heights = median.reshape(grid.shape)
    gy, gx = (np.gradient(heights, grid.cell, axis=a) if heights.shape[a] > 1 else np.zeros_like(heights)
              for a in (0, 1))
    return np.clip(np.nan_to_num(np.column_stack([gx.ravel(), gy.ravel()])), -MAX_SLOPE, MAX_SLOPE)


def _gate(cell: IntArray, z: FloatArray, n_cells: int, settings: GriddingSettings
          ) -> tuple[NDArray[np.bool_], FloatArray]:
    """Points within ``reject_sigma`` robust sigmas of their cell's median; the medians."""
    median, _ = cell_medians(cell, z, n_cells)
    deviation = np.abs(z - median[cell])
    mad, _ = cell_medians(cell, deviation, n_cells)
    sigma = np.maximum(MAD_TO_SIGMA * mad, settings.min_spread)
    return deviation <= settings.reject_sigma * sigma[cell], median


def _mean_fit(cell: IntArray, z: FloatArray, n_cells: int, reference: FloatArray
              ) -> tuple[FloatArray, FloatArray, IntArray]:
    """Per-cell mean and residual std (ddof 1), summed about ``reference`` (the median) for precision."""
    dz = z - reference[cell]
    n = np.bincount(cell, minlength=n_cells)
    s1 = np.bincount(cell, dz, n_cells)
    s2 = np.bincount(cell, dz * dz, n_cells)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / n
        var = (s2 - s1 * mean) / (n - 1)
    return reference + mean, np.sqrt(np.maximum(var, 0.0)), n


def _plane_fit(cell: IntArray, uv: FloatArray, z: FloatArray, n_cells: int, reference: FloatArray
               ) -> tuple[FloatArray, FloatArray, IntArray]:
    """Per-cell plane ``z = a + b u + c v`` (``u, v``: offsets from the cell centre in cells): ``a``, residual std.

    Batched 3x3 normal equations from nine bincounts; cells with fewer than four points
    or nearly collinear ones fall back to their mean (residual std with ddof 1, else 3).
    """
    u, v = uv.T
    dz = z - reference[cell]
    basis = (np.ones_like(u), u, v)
    normal = np.empty((n_cells, 3, 3))
    rhs = np.empty((n_cells, 3))
    for i in range(3):
        rhs[:, i] = np.bincount(cell, basis[i] * dz, n_cells)
        for j in range(i, 3):
            normal[:, i, j] = normal[:, j, i] = np.bincount(cell, basis[i] * basis[j], n_cells)
    n = np.rint(normal[:, 0, 0]).astype(np.int64)
    # points spread evenly over the cell give det / n^3 = 1/144; collinear ones give 0
    solvable = (n >= 4) & (np.linalg.det(normal) > 1e-3 * np.maximum(n, 1) ** 3.0)
    coef = np.zeros((n_cells, 3))
    coef[:, 0] = rhs[:, 0] / np.maximum(n, 1)
    if solvable.any():
        coef[solvable] = np.linalg.solve(normal[solvable], rhs[solvable][..., None])[..., 0]
    residual = dz - coef[cell, 0] - coef[cell, 1] * u - coef[cell, 2] * v
    dof = np.where(solvable, n - 3, n - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.where(dof > 0, np.bincount(cell, residual * residual, n_cells) / dof, np.nan)
    return reference + coef[:, 0], np.sqrt(var), n


def cell_stats(points: FloatArray, grid: GridSpec, settings: GriddingSettings = GriddingSettings()) -> CellStats:
    """Robust per-cell heights, spreads, counts and estimate variances of site points ``(N, 3)``."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    points = points[np.isfinite(points).all(axis=1)]
    flat, inside = grid.flat_index(points[:, :2])
    cell, pts = flat[inside].astype(np.int64), points[inside]
    n_cells = grid.size
    offset = _offsets(cell, pts[:, :2], grid)
    median, _ = cell_medians(cell, pts[:, 2], n_cells)
    carried = pts[:, 2] - np.sum(_slopes(median, grid)[cell] * offset, axis=1)  # heights at the cell centres
    keep, centre = _gate(cell, carried, n_cells, settings)
    cell, pts, offset, carried = cell[keep], pts[keep], offset[keep], carried[keep]
    if settings.fit == "plane":
        heights, std, counts = _plane_fit(cell, offset / grid.cell, pts[:, 2], n_cells, centre)
    else:
        heights, std, counts = _mean_fit(cell, carried, n_cells, centre)
    known = counts >= settings.min_count
    spread = np.maximum(np.nan_to_num(std, nan=settings.min_spread), settings.min_spread)
    with np.errstate(divide="ignore"):
        variance = np.where(known, spread**2 * settings.correlation / np.maximum(counts, 1), np.inf)
    shape = grid.shape
    return CellStats(grid, np.where(known, heights, np.nan).reshape(shape),
                     np.where(known, std, np.nan).reshape(shape), np.where(known, counts, 0).reshape(shape),
                     variance.reshape(shape), median.reshape(shape), int((~keep).sum()), int(keep.size))


def reconstruction(stats: CellStats, poses: Sequence[Transform], timings: dict[str, float] | None = None,
                   info: dict[str, float] | None = None) -> Reconstruction:
    """The inspection result of gridded points: ``Reconstruction`` with the grid's statistics."""
    details = {"points": float(stats.points), "rejected": float(stats.rejected),
               "cells": float(np.isfinite(stats.heights).sum()), **(info or {})}
    return Reconstruction(stats.grid, stats.heights, stats.variance, stats.std, stats.counts, list(poses),
                          dict(timings or {}), details)


def grid_points(points: FloatArray, grid: GridSpec, poses: Sequence[Transform] = (),
                settings: GriddingSettings = GriddingSettings(), timings: dict[str, float] | None = None,
                info: dict[str, float] | None = None) -> Reconstruction:
    """Points straight to a :class:`Reconstruction` (:func:`cell_stats` then :func:`reconstruction`)."""
    return reconstruction(cell_stats(points, grid, settings), poses, timings, info)


__all__ = ["CellStats", "GriddingSettings", "cell_medians", "cell_stats", "grid_points", "reconstruction"]
