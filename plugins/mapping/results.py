"""Result types of the mapping family: update statistics, profiles, error statistics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class UpdateStats:
    """What one update did with the points it was given (for logs, reports and tests)."""

    time: float  # s
    points: int  # points received
    rejected_range: int  # outside [min_range, max_range] of their sensor, non-finite or beyond z limits
    rejected_body: int  # inside a body box of the machine
    off_grid: int  # outside the map
    rejected_air: int  # far above the lowest return of their cell (dust, falling dirt, the arm)
    gated: int  # outside the gate and not part of an accepted change
    fused: int  # points that went into the estimate
    cells_observed: int  # cells that received at least one point past the air band (fused or gated)
    cells_swept: int  # cells reset to the bucket's edge height (eq. 1, case A)
    cells_changed: int  # cells that restarted from a confirmed candidate level (a real change)


@dataclass(frozen=True)
class Profile:
    """The landscape along the excavation plane at one swing angle: the planners' current ground line.

    ``z`` is the height above track bottom (the excavation plane's z), NaN where the map
    does not know the ground; ``variance`` is the largest of the cells sampled at the station
    (across the width; inf if one was never seen).
    """

    r: FloatArray  # (n,) radial distance from the swing axis [m]
    z: FloatArray  # (n,) [m] above track bottom
    variance: FloatArray  # (n,) [m^2]
    xy: FloatArray  # (n, 2) site coordinates sampled

    @property
    def known(self) -> NDArray[np.bool_]:
        return np.isfinite(self.z)


@dataclass(frozen=True)
class ErrorStats:
    """Estimated landscape minus target over the observed cells of an ROI.

    Positive errors are soil above the target (still to dig), negative ones are
    over-excavation. ``fraction_within`` counts observed cells only; check
    ``coverage`` too before declaring the tolerance met (:meth:`met`).
    """

    mean: float  # m, signed
    median: float  # m, signed
    rms: float  # m
    max_abs: float  # m, largest |error|
    max_above: float  # m, largest excess of soil (>= 0 when any cell is above target)
    max_below: float  # m, deepest over-excavation as a positive depth
    fraction_within: float  # share of observed ROI cells within tolerance
    coverage: float  # share of ROI cells observed
    cells: int  # observed ROI cells the figures are over
    tolerance: tuple[float, float]  # (below, above) [m] allowed
    mean_abs: float = float("nan")  # m, mean |error|
    p95_abs: float = float("nan")  # m, 95th percentile of |error|

    def met(self, min_coverage: float = 0.95, min_fraction: float = 1.0) -> bool:
        """Whether the map says the ROI is within tolerance (seen enough, enough cells within)."""
        return self.cells > 0 and self.coverage >= min_coverage and self.fraction_within >= min_fraction
