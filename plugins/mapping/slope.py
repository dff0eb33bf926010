"""Slope correction: referring every point to its cell's centre with the local gradient of the map.

The paper's measurement model (eq. 2) treats a point's horizontal distance ``d``
from the cell centre as extra noise, ``(1 + C d^2) v``. On the 45 deg faces it was
built for, a 10 cm cell spans 10 cm of height; a cell whose points happen to fall
on one side of it (a LiDAR's rings do that) is then biased by up to half of that,
persistently, since the rings fall the same way scan after scan. Here each point
is moved along the local gradient of the current estimate to the cell centre,
``y' = y - g . (p - c)``, before it is fused; ``(1 + C d^2) v`` still accounts
for the error of that gradient. The gradient is the central difference of the
neighbouring estimates, none along an axis where a neighbour is unknown, limited
to ``max_slope`` so that a wall or a fresh cut cannot throw points far.

Why no one-sided difference at the edge of the seen area: it uses the cell's own
estimate, and the correction then feeds itself. Two cells seen only through a ring
of points along their common edge (common beside the crawler) drift apart without
bound: a difference between them tilts the gradient, which moves the points of
each away from the other (by half the difference), which the fused estimates keep.
The central difference leaves out the cell itself; the correction of a point
(at most half a cell from the centre along each axis) is then at most half the
neighbours' errors per axis, and the noise no longer accumulates. (Seen on the
simulator: +-10 cm pairs of cells after 15 s of scans on level ground.)

Computed only for the cells that received points, so the cost follows the points,
not the map.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]


def _axis_gradient(mean: FloatArray, known: NDArray[np.bool_], cells: IndexArray, step: int,
                   has_low: NDArray[np.bool_], has_high: NDArray[np.bool_]) -> FloatArray:
    """Rise per cell along one grid axis (``step`` 1 for x, ``nx`` for y) at known ``cells``.

    The central difference of the two neighbours; 0 where one is unknown or off the grid.
    """
    low = cells - step
    high = cells + step
    np.copyto(low, cells, where=~has_low)  # off the grid: the cell itself, then marked unusable below
    np.copyto(high, cells, where=~has_high)
    both = known[low] & known[high] & has_low & has_high
    return np.where(both, 0.5 * (mean[high] - mean[low]), 0.0)


def cell_gradients(mean: FloatArray, info: FloatArray, cells: IndexArray, shape: tuple[int, int],
                   max_rise: float) -> tuple[FloatArray, FloatArray]:
    """Gradient of the estimate at ``cells`` as rise per cell ``(gx, gy)``, each clipped to ``max_rise``.

    ``cells`` with no estimate yet get no gradient.
    """
    ny, nx = shape
    known = info > 0.0
    iy, ix = np.divmod(cells, nx)
    gx = _axis_gradient(mean, known, cells, 1, ix > 0, ix < nx - 1)
    gy = _axis_gradient(mean, known, cells, nx, iy > 0, iy < ny - 1)
    unknown = ~known[cells]
    gx[unknown] = 0.0
    gy[unknown] = 0.0
    np.clip(gx, -max_rise, max_rise, out=gx)
    np.clip(gy, -max_rise, max_rise, out=gy)
    return gx, gy
