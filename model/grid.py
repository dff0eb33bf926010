"""Regular 2D grids over the site: height maps, elevation estimates, error maps.

A grid is cells of ``cell`` metres, ``shape = (ny, nx)``, whose cell (0, 0) has its
lower-left corner at ``origin``. Arrays over a grid are indexed ``[iy, ix]`` (rows
along y), so ``array.ravel()`` is ordered by :meth:`GridSpec.flat_index`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GridSpec:
    origin: tuple[float, float]  # site (x, y) of the lower-left corner of cell (0, 0)
    cell: float  # m
    shape: tuple[int, int]  # (ny, nx)

    @staticmethod
    def covering(x_range: tuple[float, float], y_range: tuple[float, float], cell: float) -> "GridSpec":
        """The grid of ``cell``-sized cells covering a rectangle."""
        nx = int(np.ceil((x_range[1] - x_range[0]) / cell - 1e-9))
        ny = int(np.ceil((y_range[1] - y_range[0]) / cell - 1e-9))
        return GridSpec((float(x_range[0]), float(y_range[0])), float(cell), (ny, nx))

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the covered area."""
        x0, y0 = self.origin
        return x0, x0 + self.shape[1] * self.cell, y0, y0 + self.shape[0] * self.cell

    def x_centres(self) -> FloatArray:
        return self.origin[0] + (np.arange(self.shape[1]) + 0.5) * self.cell

    def y_centres(self) -> FloatArray:
        return self.origin[1] + (np.arange(self.shape[0]) + 0.5) * self.cell

    def centres(self) -> tuple[FloatArray, FloatArray]:
        """Cell-centre coordinate arrays ``(X, Y)``, each of ``shape``."""
        return np.meshgrid(self.x_centres(), self.y_centres())

    def cell_of(self, xy: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """Cell indices ``(iy, ix)`` of points ``(..., >=2)`` and whether they are on the grid."""
        xy = np.asarray(xy, dtype=float)
        ix = np.floor((xy[..., 0] - self.origin[0]) / self.cell).astype(np.intp)
        iy = np.floor((xy[..., 1] - self.origin[1]) / self.cell).astype(np.intp)
        inside = (ix >= 0) & (ix < self.shape[1]) & (iy >= 0) & (iy < self.shape[0])
        return iy, ix, inside

    def flat_index(self, xy: ArrayLike, outside: int | None = None) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
        """Flat cell index of points; off-grid points get ``outside`` (default: one past the end)."""
        iy, ix, inside = self.cell_of(xy)
        spare = self.size if outside is None else outside
        return np.where(inside, iy * self.shape[1] + ix, spare), inside

    def sample(self, values: NDArray[np.float64], xy: ArrayLike, fill: float = np.nan) -> FloatArray:
        """Bilinear interpolation of cell-centred ``values`` at points (``fill`` off the grid and at NaN points)."""
        xy = np.asarray(xy, dtype=float)
        fx = (xy[..., 0] - self.origin[0]) / self.cell - 0.5
        fy = (xy[..., 1] - self.origin[1]) / self.cell - 0.5
        ny, nx = self.shape
        inside = (fx >= -0.5) & (fx <= nx - 0.5) & (fy >= -0.5) & (fy <= ny - 0.5)  # False for NaN points
        fx = np.clip(np.nan_to_num(fx), 0.0, nx - 1.0)
        fy = np.clip(np.nan_to_num(fy), 0.0, ny - 1.0)
        x0 = np.minimum(np.floor(fx).astype(np.intp), max(nx - 2, 0))
        y0 = np.minimum(np.floor(fy).astype(np.intp), max(ny - 2, 0))
        x1 = np.minimum(x0 + 1, nx - 1)
        y1 = np.minimum(y0 + 1, ny - 1)
        tx, ty = fx - x0, fy - y0
        v = (values[y0, x0] * (1 - tx) * (1 - ty) + values[y0, x1] * tx * (1 - ty)
             + values[y1, x0] * (1 - tx) * ty + values[y1, x1] * tx * ty)
        return np.where(inside, v, fill)

    def crop(self, x_range: tuple[float, float], y_range: tuple[float, float]) -> tuple["GridSpec", tuple[slice, slice]]:
        """The sub-grid covering a rectangle (clipped to this grid) and the slices that cut it out."""
        x0, y0 = self.origin
        ix0 = max(int(np.floor((x_range[0] - x0) / self.cell)), 0)
        ix1 = min(int(np.ceil((x_range[1] - x0) / self.cell)), self.shape[1])
        iy0 = max(int(np.floor((y_range[0] - y0) / self.cell)), 0)
        iy1 = min(int(np.ceil((y_range[1] - y0) / self.cell)), self.shape[0])
        ix1, iy1 = max(ix1, ix0), max(iy1, iy0)
        sub = GridSpec((x0 + ix0 * self.cell, y0 + iy0 * self.cell), self.cell, (iy1 - iy0, ix1 - ix0))
        return sub, (slice(iy0, iy1), slice(ix0, ix1))


@dataclass(frozen=True)
class HeightMap:
    """Heights on a grid, with an optional variance per cell (inf/NaN = never observed).

    The common currency between the landscape estimator (which produces it), the
    planners (which read the current and target ground from it) and the report.
    """

    grid: GridSpec
    heights: FloatArray  # (ny, nx) [m]; NaN where unknown
    variance: FloatArray | None = None  # (ny, nx) [m^2]; inf where never observed

    def at(self, xy: ArrayLike, fill: float = np.nan) -> FloatArray:
        """Bilinear height at site points ``(..., 2)``."""
        return self.grid.sample(self.heights, xy, fill)

    def known(self) -> NDArray[np.bool_]:
        mask = np.isfinite(self.heights)
        if self.variance is not None:
            mask &= np.isfinite(self.variance)
        return mask
