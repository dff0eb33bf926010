"""Ground the bucket cannot cut (bedrock, a boulder), as found while digging, and the target raised over it.

Nothing tells a machine where bedrock is before the bucket meets it. When a cut stalls
at relief pressure, the executive records a :class:`HardSpot` — where the cutting edge
stopped — and from then on the target is read through :class:`FlooredTarget`: no lower
than the spot's height within its radius. The planner then plans no cut below it, the
tolerance checks judge those cells against what can be reached, and the report says how
much of the ROI was left above the target and why.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class HardSpot:
    """Where a cut stalled: the cutting edge's site position, and the disc around it taken as that hard."""

    x: float
    y: float
    z: float  # height of the edge when it stalled [m]: nothing below it can be cut here
    radius: float  # [m], about half the bucket's width: the edge touched the ground this far to each side
    time: float  # machine time it was found [s]
    base_index: int = -1  # the base location the machine was working from (-1: not told)


def floor_at(spots: Sequence[HardSpot], x: ArrayLike, y: ArrayLike) -> FloatArray:
    """The highest floor over each site point (``-inf`` where no spot reaches)."""
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    floor = np.full(x.shape, -np.inf)
    if not spots:
        return floor
    sx, sy, sz, sr = (np.array([getattr(s, name) for s in spots]) for name in ("x", "y", "z", "radius"))
    inside = (x[..., None] - sx) ** 2 + (y[..., None] - sy) ** 2 <= sr**2  # (..., spots)
    return np.max(np.where(inside, sz, -np.inf), axis=-1, initial=-np.inf)


@dataclass(frozen=True)
class FlooredTarget:
    """A target read as ``max(target, floor)``: the landscape that can still be made (a callable ``z(x, y)``)."""

    target: object  # the mission's target: a terrain spec, a height map or z(x, y)
    spots: tuple[HardSpot, ...] = ()

    def __call__(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        from .target import target_heights_at  # noqa: PLC0415 - target imports terrain, which calls this

        z = target_heights_at(self.target, x, y)  # type: ignore[arg-type]
        return np.maximum(z, floor_at(self.spots, x, y))

    def with_spot(self, spot: HardSpot) -> FlooredTarget:
        return FlooredTarget(self.target, (*self.spots, spot))

    @staticmethod
    def over(target: object) -> FlooredTarget:
        """``target`` as a floored one (itself if it is one already)."""
        return target if isinstance(target, FlooredTarget) else FlooredTarget(target)


