"""The Huber loss on residual norms, as a cost and as iteratively-reweighted-least-squares weights.

Applied to the norm of each observation's 2-vector residual (whitened, so the
threshold is in units of the pixel sigma): quadratic inside ``k``, linear outside,
so a gross mismatch pulls with a bounded force instead of dragging the solution.
``k = None`` (or inf) is the plain squared loss.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def huber_rho(squared: FloatArray, k: float | None) -> FloatArray:
    """``rho(s) = s`` for ``s <= k^2`` else ``2 k sqrt(s) - k^2`` (the cost is half the sum of these)."""
    if k is None or not np.isfinite(k):
        return squared
    return np.where(squared <= k * k, squared, 2.0 * k * np.sqrt(squared) - k * k)


def huber_weights(squared: FloatArray, k: float | None) -> FloatArray:
    """IRLS weights ``rho'(s)``: 1 inside the threshold, ``k / |r|`` outside."""
    if k is None or not np.isfinite(k):
        return np.ones_like(squared)
    return np.where(squared <= k * k, 1.0, k / np.sqrt(np.maximum(squared, k * k)))


def robust_cost(squared: FloatArray, k: float | None) -> float:
    """Half the summed Huber loss of squared residual norms."""
    return 0.5 * float(np.sum(huber_rho(squared, k)))


__all__ = ["huber_rho", "huber_weights", "robust_cost"]
