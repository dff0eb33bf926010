"""The per-cell filter state and its MAP fusion, in information form.

Each cell holds its elevation estimate and its *information* ``1 / variance``;
a never-observed cell has information 0 (infinite variance), which makes the
first measurement simply win without special cases or ``inf`` arithmetic.

Prediction (eq. 1, otherwise-case): a random walk, ``P += Q_w dt``, i.e.
``I <- I / (1 + I Q_w dt)``.

Update (eq. 2): the points of a window in cell c are independent Gaussian
measurements ``y_i ~ N(x_c, r_i)``. The MAP estimate with prior ``N(m, 1/I)`` is

    I' = I + sum_i w_i,   m' = m + sum_i w_i (y_i - m) / I',   w_i = 1 / r_i,

written on the residuals ``e_i = y_i - m`` so that large site heights lose no
precision. The sums are accumulated per flat cell index (``np.add.at``; points
rejected or off the grid sit in the spare bin ``size``), so no loop over points
or cells is needed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from earthcut.model.grid import GridSpec, HeightMap

from .scratch import Scratch

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]


@dataclass
class ElevationState:
    """Elevation mean and information per cell, plus a spare entry at index ``grid.size``."""

    grid: GridSpec
    mean: FloatArray = field(repr=False)  # (size + 1,) [m]
    info: FloatArray = field(repr=False)  # (size + 1,) [1/m^2]; 0 = never observed
    time: float | None = None  # s, end of the last update's window

    @staticmethod
    def empty(grid: GridSpec) -> "ElevationState":
        return ElevationState(grid, np.zeros(grid.size + 1), np.zeros(grid.size + 1))

    def predict(self, dt: float, q_walk: float, work: FloatArray | None = None) -> None:
        """Random walk of every cell over ``dt`` seconds (never-observed cells stay at 0).

        ``work`` is an optional array of the state's length to compute in.
        """
        if dt <= 0.0 or q_walk <= 0.0:
            return
        growth = np.multiply(self.info, q_walk * dt, out=work)
        growth += 1.0
        np.divide(self.info, growth, out=self.info)

    def heights(self) -> FloatArray:
        """``(ny, nx)`` estimates, NaN where never observed."""
        body = self.mean[:-1]
        return np.where(self.info[:-1] > 0.0, body, np.nan).reshape(self.grid.shape)

    def variance(self) -> FloatArray:
        """``(ny, nx)`` variances [m^2], inf where never observed."""
        info = self.info[:-1]
        with np.errstate(divide="ignore"):
            return (1.0 / info).reshape(self.grid.shape)

    def clear_spare(self) -> None:
        """Keep the spare bin neutral (it is never observed)."""
        self.mean[-1] = 0.0
        self.info[-1] = 0.0


@dataclass
class CellSums:
    """Per-cell sums over a window's points (length ``size + 1``; the last bin is the spare)."""

    count: FloatArray  # number of points
    weight: FloatArray  # sum of w = 1 / r
    weighted: FloatArray  # sum of w e
    weighted2: FloatArray  # sum of w e^2


def count_points(cell: IndexArray, size: int, scratch: Scratch) -> FloatArray:
    """Points per cell (length ``size + 1``), into a kept array."""
    count = scratch.filled("sums.count", size + 1, 0.0)
    np.add.at(count, cell, 1.0)
    return count


def accumulate(cell: IndexArray, weight: FloatArray, weighted_residual: FloatArray, residual: FloatArray,
               count: FloatArray, scratch: Scratch) -> CellSums:
    """Sums of ``w``, ``w e`` and ``w e^2`` per cell next to ``count``, into kept arrays.

    ``np.add.at`` into kept arrays rather than ``np.bincount``, whose fresh 1.3 MB
    result per call costs more in page faults than the sum itself (see :mod:`.scratch`).
    """
    size = count.shape[0] - 1
    sums = CellSums(count, *(scratch.filled(f"sums.{name}", size + 1, 0.0) for name in ("weight", "weighted",
                                                                                          "weighted2")))
    np.add.at(sums.weight, cell, weight)
    np.add.at(sums.weighted, cell, weighted_residual)
    second = np.multiply(weighted_residual, residual, out=scratch.get("sums.tmp", cell.shape[0]))
    np.add.at(sums.weighted2, cell, second)
    return sums


def fuse(state: ElevationState, cells: IndexArray, prior_info: FloatArray, weight: FloatArray,
         weighted_residual: FloatArray) -> FloatArray:
    """MAP update of ``cells`` from prior information ``prior_info`` and the sums of their points.

    Residuals are against ``state.mean``. Returns how far each cell's mean moved [m].
    """
    posterior = prior_info + weight
    step = np.divide(weighted_residual, posterior, out=np.zeros_like(posterior), where=posterior > 0.0)
    state.mean[cells] += step
    state.info[cells] = posterior
    return step


def coarsen(measurement: HeightMap, grid: GridSpec, min_fill: float = 0.5,
            floor_variance: float = 0.005**2) -> tuple[IndexArray, FloatArray, FloatArray]:
    """A finer height map as measurements of ``grid``'s cells: ``(cells, heights, information)``.

    Each map cell gets the inverse-variance mean of the measurement cells whose centres
    fall in it, if they fill at least ``min_fill`` of it (a cell half seen would stand
    for the wrong area). Its variance is that of the mean but no less than
    ``floor_variance``: the finer cells' errors are correlated (poses, calibration),
    so averaging many does not make the coarse cell that much better.
    """
    xs, ys = measurement.grid.centres()
    known = measurement.known()
    variance = measurement.variance if measurement.variance is not None else np.full(known.shape, floor_variance)
    z, v = measurement.heights[known], np.maximum(variance[known], 1e-12)
    flat, inside = grid.flat_index(np.column_stack([xs[known], ys[known]]))
    flat, z, w = flat[inside], z[inside], 1.0 / v[inside]
    size = grid.size
    count = np.bincount(flat, minlength=size)
    weight = np.bincount(flat, weights=w, minlength=size)
    weighted = np.bincount(flat, weights=w * z, minlength=size)
    per_cell = (grid.cell / measurement.grid.cell) ** 2
    cells = np.flatnonzero(count >= max(1.0, min_fill * per_cell))
    heights = weighted[cells] / weight[cells]
    information = 1.0 / np.maximum(1.0 / weight[cells], floor_variance)
    return cells, heights, information
