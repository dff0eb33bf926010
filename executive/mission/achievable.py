"""Whether the mission's base locations can finish the target over the whole ROI, asked of its planner.

Reach is not enough: a face rising away from the machine, seen from too close, has parts no
tip-grading pose stands on, and the mission would dig there for ever. The planning plugin
says which points it can finish from a base location (:meth:`PlanningPlugin.finishable`);
this module asks it for a grid over the ROI, per base location, and

* reports per base location the share of the ROI it can finish (``earthcut validate``);
* turns the points no base location can finish into one located message that says where
  they are, how high the target is there, and how far the nearest base location would have
  to move back (or forward) along its heading to finish them.

A planner that cannot tell (``finishable`` answers None) is not checked.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from earthcut.model.frames import BasePose
from earthcut.model.terrain import heights
from earthcut.model.yamlfile import Located, LocatedData

from . import polygon

#: spacing of the ROI points checked [m]
SPACING = 0.25
#: base-location shifts along the heading tried for the advice [m]
SHIFTS = np.concatenate([np.arange(0.25, 3.01, 0.25), -np.arange(0.25, 2.01, 0.25)])
#: share of the ROI points that may stay unfinished before the mission is refused (none: a part the planner cannot
#: finish would keep the tree digging there until its cycle limit)
ALLOWED = 0.0


@dataclass(frozen=True)
class Finishable:
    """What the planner can finish: the ROI points, and per base location which of them."""

    points: np.ndarray  # (N, 2)
    by_base: np.ndarray  # (B, N) bool

    @property
    def any(self) -> np.ndarray:
        return self.by_base.any(axis=0)

    def shares(self) -> list[float]:
        """Per base location, the share of the ROI it can finish."""
        return [float(row.mean()) for row in self.by_base]


def finishable(planner, target, roi: np.ndarray, bases: list[BasePose]) -> Finishable | None:
    """Ask the planner, per base location, which ROI points it can finish; None if it cannot tell."""
    ask = getattr(planner, "finishable", None)
    points = polygon.grid_inside(roi, SPACING)
    if ask is None or not len(points):
        return None
    rows = []
    for base in bases:
        answer = ask(target, base, points)
        if answer is None:
            return None
        rows.append(np.asarray(answer, dtype=bool))
    return Finishable(points, np.array(rows))


def unfinished_message(planner, target, bases: list[BasePose], result: Finishable) -> str | None:
    """The sentence for the ROI points no base location can finish (None when all can be)."""
    missing = ~result.any
    if missing.mean() <= ALLOWED:
        return None
    pts = result.points[missing]
    z = heights(target, pts[:, 0], pts[:, 1])
    base_xy = np.array([[b.x, b.y] for b in bases])
    nearest = int(np.argmin(np.linalg.norm(pts.mean(axis=0) - base_xy, axis=1)))
    b = bases[nearest]
    where = (f"{100 * missing.mean():.0f} % of the ROI (x {pts[:, 0].min():.1f} to {pts[:, 0].max():.1f} m, "
             f"y {pts[:, 1].min():.1f} to {pts[:, 1].max():.1f} m, where the target is {z.min():.2f} to "
             f"{z.max():.2f} m high) cannot be finished from any base location: no tip-grading pose stands on "
             f"the target there")
    distance = np.linalg.norm(pts - np.array([b.x, b.y]), axis=1)
    advice = _shift_advice(planner, target, b, pts)
    if advice is None:
        return (f"{where}; from base_locations[{nearest}] it lies {distance.min():.1f} to {distance.max():.1f} m "
                f"from the swing axis, and no position up to 3 m back or 2 m forward along its heading finishes it")
    shift, moved = advice
    direction = "farther back" if shift > 0 else "closer"
    return (f"{where}; base_locations[{nearest}] would finish it standing {abs(shift):.2f} m {direction} along its "
            f"heading, at ({moved.x:.2f}, {moved.y:.2f}) (the points then about {distance.min() + shift:.1f} to "
            f"{distance.max() + shift:.1f} m from the swing axis)")


def _shift_advice(planner, target, base: BasePose, points: np.ndarray) -> tuple[float, BasePose] | None:
    """The smallest shift along the base's heading (back positive) from which it finishes all ``points``."""
    back = -np.array([np.cos(base.yaw), np.sin(base.yaw)])
    for shift in sorted(SHIFTS, key=abs):
        moved = replace(base, x=base.x + shift * back[0], y=base.y + shift * back[1])
        answer = planner.finishable(target, moved, points)
        if answer is not None and np.all(answer):
            return float(shift), moved
    return None


def check_finishable(planner, target, roi: np.ndarray, bases: list[BasePose],
                     located: LocatedData) -> tuple[list[Located], Finishable | None]:
    """Located error for an ROI part no base location can finish, and the per-base answer."""
    result = finishable(planner, target, roi, bases)
    if result is None:
        return [], None
    message = unfinished_message(planner, target, bases, result)
    if message is None:
        return [], result
    return [located.locate(("base_locations",), message=message)], result
