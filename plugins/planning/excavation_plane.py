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

A *stack* of planes (several swing angles of one base pose, :func:`target_plane` with an
array of swings) holds the same fields with a leading axis of planes: ``swing`` (k,), the
lines (k, n); the bins ``r`` are shared. It answers a question about many planes in one
pass of numpy instead of a call per plane; :func:`interp_rows` evaluates its lines exactly
as :func:`numpy.interp` does each plane's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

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


def interp_rows(x: ArrayLike, xp: FloatArray, fp: FloatArray) -> FloatArray:
    """``np.interp(x[k], xp, fp[k])`` for every row ``k`` of the lines ``fp`` (k, n), to the bit, in one pass.

    ``x`` has the rows as its leading axis (or one row for all: the bins are then found once). The arithmetic
    is numpy's own (its C loop, without fused multiply-adds): the bin ``j`` with ``xp[j] <= x < xp[j + 1]``,
    ``slope * (x - xp[j]) + fp[j]``, from the other end of the bin where that is NaN (and ``fp[j]`` where both
    ends are the same infinity); ``fp[j]`` on a knot, the end values at and beyond the ends, NaN at NaN.
    Worked in place where it can: a stack's arrays are large enough for each new one to cost page faults.
    """
    x = np.asarray(x, dtype=float)
    flat = np.ascontiguousarray(fp, dtype=float).reshape(-1)
    last = len(xp) - 1
    j = np.searchsorted(xp, x, side="right") - 1
    lo = np.clip(j, 0, last - 1)
    x0, x1 = xp[lo], xp[lo + 1]
    start = np.arange(0, flat.size, len(xp)).reshape((-1,) + (1,) * (x.ndim - 1))
    at = lo + start
    f0 = flat.take(at)
    at += 1
    f1 = flat.take(at)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        slope = np.subtract(f1, f0)
        slope /= x1 - x0
        value = slope * (x - x0)
        value += f0
        bad = np.isnan(value)
        if bad.any():
            np.copyto(value, slope * (x - x1) + f1, where=bad)
            np.copyto(value, f0, where=np.isnan(value) & (f0 == f1))
    for where, fill in ((x == x0, f0), (j >= last, flat[start + last]), (j < 0, flat[start]), (np.isnan(x), x)):
        if where.any():
            np.copyto(value, fill, where=where)
    return value


@dataclass(frozen=True)
class ExcavationPlane:
    """The three lines of one excavation plane, binned along the radius (or of a stack of planes, see the module)."""

    base: BasePose
    swing: float | FloatArray  #: [rad] cabin angle relative to the crawler ((k,) for a stack)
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
    def stacked(self) -> bool:
        """Whether this is a stack of planes (see the module)."""
        return np.ndim(self.target) > 1

    @property
    def edges(self) -> FloatArray:
        return np.arange(len(self.r) + 1) * self.dr

    def at(self, line: FloatArray, r: ArrayLike) -> FloatArray:
        """A line evaluated at radii ``r`` (linear between bin centres); for a stack, ``r`` has the planes as its
        leading axis (:func:`interp_rows`)."""
        if np.ndim(line) > 1:
            return interp_rows(r, self.r, line)
        return np.interp(r, self.r, line)

    def take(self, rows: ArrayLike) -> ExcavationPlane:
        """The planes ``rows`` of a stack (as often as listed), a stack again."""
        return replace(self, swing=self.swing[rows], current=self.current[rows], current_max=self.current_max[rows],
                       target=self.target[rows], threshold=self.threshold[rows], known=self.known[rows])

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


def plane_points(base: BasePose, swing: ArrayLike, width: float, dr: float, length: float, lateral_samples: int,
                 arm_offset: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Bin centres ``r`` (n,), lateral offsets (m,) across the lane, and the site ``x``, ``y`` (n, m) of the samples
    (``swing.shape + (n, m)`` for an array of swings, a stack of planes)."""
    n = int(np.ceil(length / dr))
    r = (np.arange(n) + 0.5) * dr
    half = LANE_FRACTION * width / 2.0
    lateral = np.linspace(-half, half, lateral_samples) if lateral_samples > 1 else np.zeros(1)
    heading = base.yaw + np.asarray(swing, dtype=float)[..., None, None]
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


def target_plane(target: HeightFunction, base: BasePose, swing: ArrayLike, width: float, threshold: float,
                 dr: float = 0.04, length: float = 13.0, lateral_samples: int = 5,
                 arm_offset: float = 0.0) -> ExcavationPlane:
    """The plane at ``swing`` on the target alone, the ground as normal digging leaves it: ``threshold`` above.

    For questions asked before any ground is known (what can be finished from a base location). An array of
    swings (k,) gives a stack of planes, the target evaluated once for all.
    """
    r, lateral, x_site, y_site = plane_points(base, swing, width, dr, length, lateral_samples, arm_offset)
    tgt = np.broadcast_to(np.asarray(target(x_site, y_site), dtype=float), x_site.shape) - base.z
    top = np.max(tgt, axis=-1)
    ground = top + threshold
    swing = float(swing) if np.ndim(swing) == 0 else np.asarray(swing, dtype=float)
    return ExcavationPlane(base=base, swing=swing, r=r, dr=dr, current=ground, current_max=ground,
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
