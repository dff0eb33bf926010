"""Questions the planners and the behaviour tree ask of an elevation estimate.

All of them work on a :class:`~earthcut.model.grid.HeightMap` (heights NaN and
variance inf where never observed), so any mapping plugin can answer them:

* :func:`profile` — the landscape line in the excavation plane at a swing angle
  (the planners' "current landscape");
* :func:`roi_mask`, :func:`coverage` — which cells of an ROI polygon are seen;
* :func:`error_stats` — estimate minus target inside the ROI.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.lazy import lazy_module
from earthcut.model.target import Target, target_heights_at
from earthcut.model.kinematics import ArmKinematics

from .results import ErrorStats, Profile

mpl_path = lazy_module("matplotlib.path")  # imported on first use (model/lazy.py)

FloatArray = NDArray[np.float64]



def variance_at(estimate: HeightMap, xy: ArrayLike) -> FloatArray:
    """Variance of the cell holding each point (inf off the map or where never observed)."""
    xy = np.asarray(xy, dtype=float)
    iy, ix, inside = estimate.grid.cell_of(xy)
    if estimate.variance is None:
        return np.where(inside, 0.0, np.inf)
    ny, nx = estimate.grid.shape
    values = estimate.variance[np.clip(iy, 0, ny - 1), np.clip(ix, 0, nx - 1)]
    return np.where(inside, values, np.inf)


def profile(estimate: HeightMap, kinematics: ArmKinematics, base: BasePose, swing: float, radii: ArrayLike,
            width: float = 0.0, reduce: Literal["max", "mean", "min"] = "max", lateral_step: float | None = None,
            ) -> Profile:
    """Sample the estimate along the excavation plane at ``swing`` from crawler pose ``base``.

    Heights are returned above track bottom (``z - base.z``), as the excavation plane's
    z. With ``width > 0`` the map is sampled at lateral offsets across that width
    (every ``lateral_step``, default one cell) and reduced with ``reduce``; a station
    is unknown (NaN) if any of its samples is.
    """
    r = np.asarray(radii, dtype=float).reshape(-1)
    step = lateral_step or estimate.grid.cell
    n_lat = max(int(np.ceil(width / step)) + 1, 2) if width > 0 else 1
    offsets = np.linspace(-width / 2.0, width / 2.0, n_lat) if width > 0 else np.zeros(1)
    centre = kinematics.plane_to_site(swing, np.stack([r, np.zeros_like(r)], axis=-1), base)[:, :2]
    heading = swing + base.yaw
    lateral = np.array([-np.sin(heading), np.cos(heading)])
    xy = centre[:, None, :] + offsets[None, :, None] * lateral  # (n, n_lat, 2)
    z = estimate.at(xy)
    var = variance_at(estimate, xy)
    unknown = ~np.isfinite(z).all(axis=1)
    with np.errstate(invalid="ignore"):
        zz = {"max": np.max, "mean": np.mean, "min": np.min}[reduce](z, axis=1)
    zz = np.where(unknown, np.nan, zz) - base.z
    return Profile(r=r, z=zz, variance=var.max(axis=1), xy=centre)


@lru_cache(maxsize=32)
def _roi_mask_cached(grid: GridSpec, polygon: tuple[tuple[float, float], ...]) -> NDArray[np.bool_]:
    vertices = np.asarray(polygon, dtype=float)
    mask = np.zeros(grid.shape, dtype=bool)
    sub, (rows, cols) = grid.crop((vertices[:, 0].min(), vertices[:, 0].max()),
                                  (vertices[:, 1].min(), vertices[:, 1].max()))
    if sub.size == 0:
        return mask
    xs, ys = sub.centres()
    inside = mpl_path.Path(vertices).contains_points(np.column_stack([xs.ravel(), ys.ravel()]))
    mask[rows, cols] = inside.reshape(sub.shape)
    mask.setflags(write=False)
    return mask


def roi_mask(grid: GridSpec, polygon: ArrayLike) -> NDArray[np.bool_]:
    """Cells whose centre lies inside a polygon of site ``(x, y)`` vertices ``(m, 2)`` (read-only, cached)."""
    vertices = np.asarray(polygon, dtype=float)
    if vertices.ndim != 2 or vertices.shape[1] != 2 or len(vertices) < 3:
        raise ValueError("an ROI is a polygon of at least 3 (x, y) vertices")
    return _roi_mask_cached(grid, tuple(map(tuple, vertices.tolist())))


def observed(estimate: HeightMap, max_variance: float | None = None) -> NDArray[np.bool_]:
    """Cells with a finite estimate (and variance at most ``max_variance`` if given)."""
    known = estimate.known()
    if max_variance is not None and estimate.variance is not None:
        known &= estimate.variance <= max_variance
    return known


def coverage(estimate: HeightMap, polygon: ArrayLike, max_variance: float | None = None) -> float:
    """Share of the ROI's cells that are observed."""
    mask = roi_mask(estimate.grid, polygon)
    total = int(mask.sum())
    if total == 0:
        return 0.0
    return float((observed(estimate, max_variance) & mask).sum()) / total


def target_heights(target: Target, grid: GridSpec, mask: NDArray[np.bool_]) -> FloatArray:
    """Target heights at the centres of the masked cells."""
    xs, ys = grid.centres()
    return target_heights_at(target, xs[mask], ys[mask])


def _tolerance(tolerance: float | tuple[float, float]) -> tuple[float, float]:
    if np.ndim(tolerance) == 0:
        t = abs(float(tolerance))  # type: ignore[arg-type]
        return t, t
    below, above = tolerance  # type: ignore[misc]
    return abs(float(below)), abs(float(above))


def error_stats(estimate: HeightMap, target: Target, polygon: ArrayLike,
                tolerance: float | tuple[float, float]) -> ErrorStats:
    """Estimate minus target over the observed cells of the ROI.

    ``tolerance`` is symmetric (one value) or ``(below, above)``: a cell is within
    tolerance if ``-below <= error <= above``.
    """
    tol = _tolerance(tolerance)
    roi = roi_mask(estimate.grid, polygon)
    seen = roi & observed(estimate)
    total = int(roi.sum())
    cover = int(seen.sum()) / total if total else 0.0
    error = estimate.heights[seen] - target_heights(target, estimate.grid, seen) if cover else np.zeros(0)
    error = error[np.isfinite(error)]  # a target height map may not cover the whole ROI
    if error.size == 0:
        nan = float("nan")
        return ErrorStats(nan, nan, nan, nan, nan, nan, 0.0, cover, 0, tol)
    within = (error >= -tol[0]) & (error <= tol[1])
    return ErrorStats(
        mean=float(error.mean()),
        median=float(np.median(error)),
        rms=float(np.sqrt(np.mean(error**2))),
        max_abs=float(np.abs(error).max()),
        max_above=float(max(error.max(), 0.0)),
        max_below=float(max(-error.min(), 0.0)),
        fraction_within=float(within.mean()),
        coverage=cover,
        cells=int(error.size),
        tolerance=tol,
        mean_abs=float(np.abs(error).mean()),
        p95_abs=float(np.percentile(np.abs(error), 95.0)),
    )
