"""The excavation plane: current, target and threshold lines along one swing direction.

For a base pose and a swing angle the arm moves in a vertical plane; the planner
works on three lines in it (paper Fig. 5b), sampled in bins of ``dr`` along the
radius ``r`` from the swing axis, heights ``z`` above track bottom:

* the **current** landscape, from the elevation map: the mean across the bucket
  width (what the bucket removes) and the maximum (what the arm must clear);
* the **target** landscape: the maximum across the bucket width, so that a
  cutting edge held above the line is above the target everywhere along it;
* the **threshold** line, the target raised by the tip-grading threshold.

"Across the bucket width" is the middle 90 % of it (:data:`LANE_FRACTION`): the lane a
pass cuts, without the walls an earlier pass in the same plane left standing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.frames import BasePose
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import heights as terrain_heights

FloatArray = NDArray[np.float64]
HeightFunction = Callable[[FloatArray, FloatArray], FloatArray]
#: Where a cycle may remove soil: ``inside = region(x, y)`` on site arrays (as :data:`.base.Region`).
Region = Callable[[FloatArray, FloatArray], NDArray[np.bool_]]

#: Stand-in for "no bucket here" in envelopes (finite so that np.interp stays exact).
UNTOUCHED = 1.0e3
#: Share of the bucket width the lines are sampled across: inside the lane a pass cuts, so the
#: walls of an earlier lane (and their interpolation into it) do not count as soil to cut.
LANE_FRACTION = 0.9


def height_function(target: object) -> HeightFunction:
    """``z = f(x, y)`` for a terrain spec, a :class:`HeightMap` or a callable."""
    if isinstance(target, HeightMap):
        return lambda x, y: target.at(np.stack(np.broadcast_arrays(x, y), axis=-1))
    if callable(target):
        return target  # type: ignore[return-value]
    return lambda x, y: terrain_heights(target, x, y)  # type: ignore[arg-type]


def known_heights(current: HeightMap) -> NDArray[np.float64]:
    """Heights with unobserved cells (NaN height or non-finite variance) set to NaN."""
    h = np.array(current.heights, dtype=float)
    h[~current.known()] = np.nan
    return h


@dataclass(frozen=True)
class ExcavationPlane:
    """The three lines of one excavation plane, binned along the radius."""

    base: BasePose
    swing: float  #: [rad] cabin angle relative to the crawler
    r: FloatArray  #: (n,) bin centres [m]
    dr: float
    current: FloatArray  #: (n,) mean current height across the bucket width [m above track bottom]
    current_max: FloatArray  #: (n,) highest current height across the bucket width
    target: FloatArray  #: (n,) highest target height across the bucket width
    threshold: FloatArray  #: (n,) target + tip-grading threshold
    known: NDArray[np.bool_]  #: (n,) whether the current line was observed in that bin
    lateral: FloatArray  #: lateral offsets sampled [m], relative to the arm plane
    arm_offset: float = 0.0

    @property
    def heading(self) -> float:
        """Site heading of the plane's radial axis [rad]."""
        return self.base.yaw + self.swing

    @property
    def edges(self) -> FloatArray:
        return np.arange(len(self.r) + 1) * self.dr

    def at(self, line: FloatArray, r: ArrayLike) -> FloatArray:
        """A line evaluated at radii ``r`` (linear between bin centres)."""
        return np.interp(r, self.r, line)

    def bin_of(self, r: ArrayLike) -> NDArray[np.intp]:
        return np.clip(np.floor(np.asarray(r, dtype=float) / self.dr).astype(np.intp), 0, len(self.r) - 1)

    def to_site(self, r: ArrayLike, lateral: ArrayLike = 0.0) -> FloatArray:
        """Site (x, y) of plane points at radius ``r`` and lateral offset (left positive)."""
        r = np.asarray(r, dtype=float)
        y = np.asarray(lateral, dtype=float) + self.arm_offset
        c, s = np.cos(self.heading), np.sin(self.heading)
        return np.stack(np.broadcast_arrays(self.base.x + c * r - s * y, self.base.y + s * r + c * y), axis=-1)

    def area_between(self, upper: FloatArray, lower: FloatArray, mask: NDArray[np.bool_] | None = None) -> float:
        """Area [m^2] where ``upper`` exceeds ``lower`` (over ``mask`` bins)."""
        gap = np.clip(upper - lower, 0.0, None)
        if mask is not None:
            gap = np.where(mask, gap, 0.0)
        return float(gap.sum() * self.dr)


def plane_points(base: BasePose, swing: float, width: float, dr: float, length: float, lateral_samples: int,
                 arm_offset: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Bin centres ``r`` (n,), lateral offsets (m,) across the lane, and the site ``x``, ``y`` (n, m) of the samples."""
    n = int(np.ceil(length / dr))
    r = (np.arange(n) + 0.5) * dr
    half = LANE_FRACTION * width / 2.0
    lateral = np.linspace(-half, half, lateral_samples) if lateral_samples > 1 else np.zeros(1)
    heading = base.yaw + swing
    c, s = np.cos(heading), np.sin(heading)
    y = lateral[None, :] + arm_offset
    return r, lateral, base.x + c * r[:, None] - s * y, base.y + s * r[:, None] + c * y


def sample_plane(current: HeightMap, target: HeightFunction, base: BasePose, swing: float, width: float,
                 threshold: float, dr: float = 0.04, length: float = 13.0, lateral_samples: int = 5,
                 arm_offset: float = 0.0, known: FloatArray | None = None,
                 region: Region | None = None, batter: float = np.radians(45.0)) -> ExcavationPlane:
    """Sample the current, target and threshold lines of the plane at ``swing``.

    Unobserved bins of the current line are filled by linear interpolation along the
    radius from observed ones (and flagged in ``known``); where the target is undefined
    (NaN) it is taken as the highest current ground, i.e. nothing to dig there. ``known``:
    the map's heights with unobserved cells NaN (:func:`known_heights`), if already at hand.
    ``region``: where soil may be removed; outside it the target is the current ground at
    each sample (done: nothing to attack or grade there, while the current lines, which the
    arm must clear, stay as they are), and inside it the target rises toward that ground at
    ``batter`` (:func:`battered`).
    """
    r, lateral, x_site, y_site = plane_points(base, swing, width, dr, length, lateral_samples, arm_offset)
    heights = known if known is not None else known_heights(current)
    cur = current.grid.sample(heights, np.stack([x_site, y_site], axis=-1), fill=np.nan) - base.z
    finite = np.isfinite(cur)
    seen = finite.any(axis=1)
    with np.errstate(invalid="ignore"):
        mean = np.where(seen, np.nansum(np.where(finite, cur, 0.0), axis=1) / np.maximum(finite.sum(axis=1), 1),
                        np.nan)
        top = np.where(seen, np.max(np.where(finite, cur, -np.inf), axis=1), np.nan)
    if seen.any():
        mean = np.interp(r, r[seen], mean[seen])
        top = np.interp(r, r[seen], top[seen])
    tgt = np.asarray(target(x_site, y_site), dtype=float) - base.z
    tgt = np.broadcast_to(tgt, x_site.shape)
    if region is not None:
        inside = np.broadcast_to(np.asarray(region(x_site, y_site), dtype=bool), x_site.shape)
        tgt = np.where(inside, tgt, cur)  # NaN where unobserved: the highest ground across the width below
    tgt_top = np.max(np.where(np.isfinite(tgt), tgt, -np.inf), axis=1)
    undefined = ~np.isfinite(tgt_top)
    tgt_top = np.where(undefined, top, tgt_top)
    if region is not None and batter > 0.0:
        tgt_top = battered(r, tgt_top, top, ~inside.all(axis=1), batter)
    return ExcavationPlane(base=base, swing=float(swing), r=r, dr=dr, current=mean, current_max=top,
                           target=tgt_top, threshold=tgt_top + threshold, known=seen, lateral=lateral,
                           arm_offset=arm_offset)


def target_plane(target: HeightFunction, base: BasePose, swing: float, width: float, threshold: float,
                 dr: float = 0.04, length: float = 13.0, lateral_samples: int = 5,
                 arm_offset: float = 0.0) -> ExcavationPlane:
    """The plane at ``swing`` on the target alone, the ground as normal digging leaves it: ``threshold`` above.

    For questions asked before any ground is known (what can be finished from a base location).
    """
    r, lateral, x_site, y_site = plane_points(base, swing, width, dr, length, lateral_samples, arm_offset)
    tgt = np.broadcast_to(np.asarray(target(x_site, y_site), dtype=float), x_site.shape) - base.z
    top = np.max(tgt, axis=1)
    ground = top + threshold
    return ExcavationPlane(base=base, swing=float(swing), r=r, dr=dr, current=ground, current_max=ground,
                           target=top, threshold=ground, known=np.isfinite(top), lateral=lateral,
                           arm_offset=arm_offset)


def battered(r: FloatArray, target: FloatArray, top: FloatArray, outside: NDArray[np.bool_],
             batter: float) -> FloatArray:
    """The target line raised to a batter slope ``batter`` [rad] down from the bins ``outside`` the region.

    Outside the region the target is the current ground, so at the region's edge it steps up to it; a
    bucket cannot cut a vertical face (its back would be in the ground beyond) nor round one off without
    cutting outside. Inside, the target is therefore at least the cone ``target_j - tan(batter) |r - r_j|``
    of every outside bin ``j``, but no higher than the highest current ground ``top``.
    """
    if not outside.any() or outside.all():
        return target
    cone = target[outside][None, :] - np.tan(batter) * np.abs(r[:, None] - r[outside][None, :])
    raised = np.minimum(cone.max(axis=1), top)
    return np.where(outside, target, np.maximum(target, raised))
