"""What a landscape is compared with: a target given as a height map, a terrain spec or a function.

The map queries, the inspection's evaluation and the report all ask the same question
— the target's height at some site points — of whatever form the target came in.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Union

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel

from . import terrain
from .grid import HeightMap

FloatArray = NDArray[np.float64]

#: a height map, a terrain spec (:mod:`earthcut.model.terrain`) or ``f(x, y) -> z`` on site coordinates
Target = Union[HeightMap, BaseModel, Callable[[FloatArray, FloatArray], FloatArray]]


def target_heights_at(target: Target, x: ArrayLike, y: ArrayLike) -> FloatArray:
    """The target's heights at site points ``(x, y)`` (arrays of one shape; NaN where a map does not reach)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if isinstance(target, HeightMap):
        return target.at(np.stack([x, y], axis=-1))
    if isinstance(target, BaseModel):
        return terrain.heights(target, x, y)  # type: ignore[arg-type]
    if callable(target):
        return np.broadcast_to(np.asarray(target(x, y), dtype=float), np.broadcast(x, y).shape)
    raise TypeError(f"a target is a HeightMap, a terrain spec or f(x, y) -> z, not {type(target).__name__}")


__all__ = ["Target", "target_heights_at"]
