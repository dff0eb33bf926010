"""Where in the dump area the next load lands: the lowest place that takes it.

A dump site that is an area (:class:`~earthcut.model.dump_area.DumpArea`) fills up; every load
dumped at one point would grow a cone past the release height and, behind the machine, into
the house's tail-swing envelope. So each cycle chooses the landing point from the map:

* candidates every ``dump_spacing`` inside the area;
* the load on each modelled the way the simulator lays one (``backends/sim/soil.deposit_pile``):
  loose soil at the angle of repose over a segment of the bucket width across the arm — the
  cutting edge it pours over — on top of the ground as the map sees it, its apex level solved
  (bisection, all candidates at once) so that the pile holds the load's volume;
* a place *takes* the load when that pile stays inside the area, outside the tail-swing
  envelope (+ :data:`~earthcut.model.dump_area.SWING_CLEARANCE`) and no higher than
  ``max_pile_height`` above the original ground;
* of those, the lowest resulting pile first (to ``TIE`` m), then the one nearest the area's
  centroid, so a level area fills from its middle outward and hollows fill first.

None takes it: the area is full (:attr:`~.results.Outcome.DUMP_AREA_FULL`), said with the
highest pile and the limit, rather than overfilling. The release (:func:`release_height`) is
the area's release height above the original ground, or the pile as the map sees it plus the
area's clearance where that is higher.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.dump_area import SWING_CLEARANCE, DumpArea
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.model.work_share import polygon_contains

from .collision import sample_clamped

FloatArray = NDArray[np.float64]

#: piles within this much of the lowest count as equally low (then nearest the centre wins) [m]: above the
#: model's own scatter between neighbouring places on level ground (1-2 cm), and a compact pile holds more
#: (a 28 m^2 crescent, load by load: 15.4 m^3 with 5 cm, 14.0 m^3 with 2 cm)
TIE = 0.05
#: a cell counts as part of a load's pile where it rises by more than this [m]
FOOTPRINT = 0.02
#: bisection steps of the apex level (0.1 mm over the few metres it is bracketed in)
BISECTIONS = 16


@dataclass(frozen=True)
class Landings:
    """The places in the dump area that take a load, best first, and what the area looks like now."""

    points: FloatArray  #: (K, 2) landing points [m]
    pile_height: FloatArray  #: (K,) top of the pile after the load, above the original ground [m]
    pile_top: FloatArray  #: (K,) the same as site z [m]
    highest: float  #: highest ground in the area now, above the original ground [m]
    tried: int  #: candidates looked at

    def __len__(self) -> int:
        return len(self.points)


def square_lattice(area: DumpArea, spacing: float, pad: float = 0.0) -> FloatArray:
    """Points every ``spacing`` over the area's bounding box grown by ``pad``, aligned on its centre (M, 2)."""
    x0, x1, y0, y1 = area.bounds
    cx, cy = area.centre
    nx0, nx1 = np.floor((x0 - pad - cx) / spacing), np.ceil((x1 + pad - cx) / spacing)
    ny0, ny1 = np.floor((y0 - pad - cy) / spacing), np.ceil((y1 + pad - cy) / spacing)
    gx, gy = np.meshgrid(cx + np.arange(nx0, nx1 + 1) * spacing, cy + np.arange(ny0, ny1 + 1) * spacing)
    return np.column_stack([gx.ravel(), gy.ravel()])


def candidates(area: DumpArea, spacing: float) -> FloatArray:
    """Landing points every ``spacing`` inside the area (its centroid among them when it lies inside)."""
    points = square_lattice(area, spacing)
    return points[area.contains(points[:, 0], points[:, 1])]


def lattice(area: DumpArea, cell: float) -> FloatArray:
    """Model-grid points over the area and two cells around it (N, 2): where a pile inside it can rise, and
    enough of the outside to see one that spreads out of it."""
    points = square_lattice(area, cell, pad=2.0 * cell)
    near = polygon_contains(np.asarray(area.outline, dtype=float), points[:, 0], points[:, 1], edge=2.0 * cell)
    return points[near]


def segment_distance(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """(C, N) horizontal distance of ``points`` (N, 2) from each segment ``a[c]``-``b[c]`` (C, 2)."""
    d = b - a  # (C, 2)
    length2 = np.maximum((d * d).sum(axis=1), 1e-18)[:, None]
    px = points[None, :, 0] - a[:, None, 0]
    py = points[None, :, 1] - a[:, None, 1]
    t = np.clip((px * d[:, None, 0] + py * d[:, None, 1]) / length2, 0.0, 1.0)
    return np.hypot(px - t * d[:, None, 0], py - t * d[:, None, 1])


def pile_on(ground: FloatArray, cone: FloatArray, volume: float, cell: float) -> tuple[FloatArray, FloatArray]:
    """Soil each candidate's load adds, ``max(apex - cone - ground, 0)`` (C, N), and the apex level (C,) that
    holds ``volume`` on cells of ``cell`` (bisection, every candidate at once)."""
    lo = np.full(len(cone), float(ground.min()))
    # a cone over level ground at the highest cell holds the volume lower than this
    hi = np.full(len(cone), float(ground.max()) + 2.0 * (3.0 * volume / np.pi) ** (1 / 3) + 4.0 * cell)
    for _ in range(BISECTIONS):
        z = 0.5 * (lo + hi)
        added = np.maximum(z[:, None] - cone - ground[None, :], 0.0).sum(axis=1) * cell**2
        over = added > volume
        hi = np.where(over, z, hi)
        lo = np.where(over, lo, z)
    return np.maximum(lo[:, None] - cone - ground[None, :], 0.0), lo


def landings(area: DumpArea, grid: GridSpec, heights: FloatArray, base: BasePose, volume: float,
             tan_repose: float, width: float, tail_swing_radius: float, spacing: float = 0.25,
             cell: float = 0.2) -> Landings:
    """The places of the dump area that take a load of ``volume`` (bank m^3) on the ground ``heights``
    (filled, on ``grid``: the map as the planner sees it), best first.

    The load pours over the cutting edge, a segment of ``width`` across the arm from ``base``.
    """
    points = candidates(area, spacing)
    model = lattice(area, cell)
    ground = sample_clamped(grid, heights, model[:, 0], model[:, 1])
    floor = area.floor_at(model[:, 0], model[:, 1])
    radial = points - np.array([base.x, base.y])
    across = np.column_stack([-radial[:, 1], radial[:, 0]]) / np.maximum(np.hypot(*radial.T), 1e-9)[:, None]
    cone = tan_repose * segment_distance(model, points - 0.5 * width * across, points + 0.5 * width * across)
    add, apex = pile_on(ground, cone, max(volume, 1e-6), cell)
    footprint = add > FOOTPRINT
    outside = ~area.contains(model[:, 0], model[:, 1])
    axis = np.hypot(model[:, 0] - base.x, model[:, 1] - base.y) < tail_swing_radius + SWING_CLEARANCE
    spills = (footprint & (outside | axis)[None, :]).any(axis=1)
    # the top: the apex on the edge's segment (between the model's points), or higher ground the pile leans on
    on = add > 0.0
    top = np.maximum(apex, np.where(on, ground[None, :] + add, -np.inf).max(axis=1))
    raised = np.maximum(apex - area.floor_at(points[:, 0], points[:, 1]),
                        np.where(on, ground[None, :] + add - floor[None, :], -np.inf).max(axis=1))
    takes = ~spills & (raised <= area.max_pile_height)
    inside = ~outside
    highest = float((ground - floor)[inside].max()) if inside.any() else float("nan")
    good = np.flatnonzero(takes)
    centre = np.hypot(points[good, 0] - area.centre[0], points[good, 1] - area.centre[1])
    lowest = raised[good].min() if good.size else 0.0
    order = good[np.lexsort((centre, np.floor((raised[good] - lowest) / TIE)))]
    return Landings(points[order], raised[order], top[order], highest, len(points))


def release_height(area: DumpArea, grid: GridSpec, heights: FloatArray, point: FloatArray, pile_top: float,
                   reach: float = 1.0) -> float:
    """Site z of the opened bucket's edge over ``point``: the area's release height above the original ground,
    or the area's clearance above the pile — the map's highest within ``reach`` of the point, or the top
    the load will make — where that is higher."""
    offsets = np.linspace(-reach, reach, 9)
    gx, gy = np.meshgrid(point[0] + offsets, point[1] + offsets)
    near = float(sample_clamped(grid, heights, gx, gy).max())
    floor = float(area.floor_at(point[0], point[1]))
    return max(floor + area.release_height, max(near, pile_top) + area.clearance)


def full_message(area: DumpArea, found: Landings, volume: float) -> str:
    """Why no place takes the load."""
    x, y = area.centre
    return (f"the dump area round ({x:.2f}, {y:.2f}) is full: none of its "
            f"{found.tried} landing points takes another {volume:.2f} m^3 with the pile inside it and at most "
            f"{area.max_pile_height:.2f} m high (its highest ground is {found.highest:.2f} m above the original)")


__all__ = ["Landings", "candidates", "full_message", "landings", "pile_on", "release_height"]
