"""How good an inspection is: reconstruction minus a target (or the truth) over the ROI.

The statistics are the paper's (Table II, Sec. VIII-B): of the *absolute* elevation
error over the reconstructed ROI cells — mean, median, standard deviation, max —
with the share within a tolerance, the coverage (reconstructed share of the ROI's
cells) and the reconstructed area. :meth:`InspectionStats.passed` applies the
mission's pass criteria (any object with ``max_mean_abs_error``, ``max_error_std``
and ``min_coverage``, such as the mission's ``InspectionCriteria``).

A cell belongs to the ROI when its centre is inside the polygon
(:func:`earthcut.model.work_share.polygon_contains`, boundary included).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.target import Target, target_heights_at
from earthcut.model.work_share import polygon_contains

from .base import Reconstruction

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

Estimate = Union[Reconstruction, HeightMap]


class PassCriteria(Protocol):
    """The mission's inspection pass criteria (``InspectionCriteria`` has these fields)."""

    max_mean_abs_error: float  # m
    max_error_std: float  # m
    min_coverage: float  # share of ROI cells


@dataclass(frozen=True)
class InspectionStats:
    """Statistics of ``|reconstruction - target|`` over the reconstructed cells of the ROI [m]."""

    mean_abs: float
    median_abs: float
    std_abs: float  # population std of |error|
    max_abs: float
    mean: float  # signed: positive where the reconstruction is above the target
    fraction_within: float  # share of the reconstructed ROI cells with |error| <= tolerance
    coverage: float  # share of the ROI's cells reconstructed (and with a target height)
    area_m2: float  # reconstructed ROI area: cells * cell^2
    cells: int  # reconstructed ROI cells the figures are over
    tolerance: float  # m

    def judge(self, max_mean_abs_error: float, max_error_std: float, min_coverage: float) -> tuple[bool, list[str]]:
        """Whether the inspection meets the limits, and why not (nothing reconstructed never passes)."""
        if self.cells == 0:
            return False, ["nothing of the ROI was reconstructed"]
        reasons = []
        if not self.mean_abs <= max_mean_abs_error:
            reasons.append(f"mean |error| {100 * self.mean_abs:.2f} cm > {100 * max_mean_abs_error:.2f} cm")
        if not self.std_abs <= max_error_std:
            reasons.append(f"std of |error| {100 * self.std_abs:.2f} cm > {100 * max_error_std:.2f} cm")
        if not self.coverage >= min_coverage:
            reasons.append(f"coverage {self.coverage:.1%} < {min_coverage:.1%}")
        return not reasons, reasons

    def passed(self, criteria: PassCriteria) -> bool:
        """Whether the inspection meets ``criteria`` (see :meth:`judge`)."""
        return self.judge(criteria.max_mean_abs_error, criteria.max_error_std, criteria.min_coverage)[0]

    def as_dict(self) -> dict[str, float]:
        """The figures by name, for reports."""
        return {name: float(getattr(self, name)) for name in self.__dataclass_fields__}


def _height_map(estimate: Estimate) -> HeightMap:
    return estimate.height_map() if isinstance(estimate, Reconstruction) else estimate


def roi_cells(grid: GridSpec, roi: ArrayLike) -> BoolArray:
    """Cells of ``grid`` whose centre is inside the ROI polygon ``(m, 2)``."""
    polygon = np.asarray(roi, dtype=float)
    if polygon.ndim != 2 or polygon.shape[1] != 2 or len(polygon) < 3:
        raise ValueError("an ROI is a polygon of at least 3 (x, y) vertices")
    xs, ys = grid.centres()
    return polygon_contains(polygon, xs, ys)


def target_grid(target: Target, grid: GridSpec) -> FloatArray:
    """The target's heights at ``grid``'s cell centres (NaN where a target map does not reach)."""
    xs, ys = grid.centres()
    return target_heights_at(target, xs, ys)


def error_map(estimate: Estimate, target: Target | FloatArray, roi: ArrayLike) -> FloatArray:
    """``estimate - target`` per cell, NaN outside the ROI and where either is unknown.

    ``target`` may also be an array of the estimate grid's shape (heights at its centres).
    """
    heights = _height_map(estimate)
    grid = heights.grid
    reference = target if isinstance(target, np.ndarray) else target_grid(target, grid)
    if reference.shape != grid.shape:
        raise ValueError(f"target heights of shape {reference.shape} do not match the grid {grid.shape}")
    error = np.where(heights.known(), heights.heights - reference, np.nan)
    return np.where(roi_cells(grid, roi), error, np.nan)


def inspection_stats(estimate: Estimate, target: Target | FloatArray, roi: ArrayLike,
                     tolerance: float = 0.01) -> InspectionStats:
    """Statistics of ``estimate - target`` over the ROI (see :class:`InspectionStats`)."""
    grid = _height_map(estimate).grid
    total = int(roi_cells(grid, roi).sum())
    error = error_map(estimate, target, roi)
    error = error[np.isfinite(error)]
    cells = int(error.size)
    coverage = cells / total if total else 0.0
    area = cells * grid.cell**2
    if cells == 0:
        nan = float("nan")
        return InspectionStats(nan, nan, nan, nan, nan, nan, coverage, area, 0, tolerance)
    magnitude = np.abs(error)
    return InspectionStats(
        mean_abs=float(magnitude.mean()), median_abs=float(np.median(magnitude)), std_abs=float(magnitude.std()),
        max_abs=float(magnitude.max()), mean=float(error.mean()),
        fraction_within=float(np.mean(magnitude <= tolerance)), coverage=coverage, area_m2=area, cells=cells,
        tolerance=tolerance)


def truth_stats(estimate: Estimate, truth: Callable[[FloatArray], FloatArray] | FloatArray, roi: ArrayLike,
                tolerance: float = 0.01) -> InspectionStats:
    """The same statistics against true heights: ``truth(xy)`` on points ``(..., 2)`` or a grid array."""
    if isinstance(truth, np.ndarray):
        return inspection_stats(estimate, truth, roi, tolerance)
    return inspection_stats(estimate, lambda x, y: truth(np.stack([x, y], axis=-1)), roi, tolerance)


__all__ = ["InspectionStats", "PassCriteria", "Target", "error_map", "inspection_stats", "roi_cells",
           "target_grid", "truth_stats"]
