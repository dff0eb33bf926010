"""Which way to swing between the cut and the dump so that the arm passes over no exclusion zone, nor near a line.

A swing from the cut's end to the carry pose over the dump can go either way round: the
direct one (the planner's swing coordinate between the two) or the other (the carry pose a
whole turn on, ``+-2 pi``), which the A* and the tracker follow like any other swing angle.
:func:`swing_blocker` checks the swept arc: the house and arm boxes (not the crawler: it
stands still) at every ``SWING_STEP`` of swing, in the arm shapes of both ends, each kept its
stopping distance (:mod:`earthcut.model.stopping`) from every zone; :func:`choose_swing` takes
the direct way if it is clear, else the other, else None.

Once a cycle's phases are planned, :func:`path_blocker` checks every configuration the A* and
the cut pass through (densified to ``SWING_STEP`` of swing between knots), in its own arm shape
and with its own stopping distance: an A* leg that lifts the arm past what either end's shape
reaches over a zone is refused with the zone's name. ``WithinWorkspace?`` still checks every tick.

The zones are the dump area's ``keep_out``: the mission's exclusion zones and overhead lines (an arm
lifted into a line's clearance is refused like one over a zone). Buried services are not checked
here: only the cut goes down, and the mission checks refuse a region of interest whose target lies
below a service's allowed depth; the MPC and the tick check keep the bucket above it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.frames import BasePose
from earthcut.model.machine import Machine
from earthcut.model.stopping import STOPPING_TIME, stopping_margins
from earthcut.model.zones import ExclusionZone, OverheadLine, SiteZones, intrusions

FloatArray = NDArray[np.float64]

#: swing step of the checked arc [rad]
SWING_STEP = math.radians(2.0)
#: lattice spacing the boxes are sampled with here [m] (the tick check samples finer)
PLAN_STEP = 0.5
#: the links that swing (the crawler's boxes stay where they are)
SWUNG_LINKS = ("cabin", "boom", "stick", "bucket")

Zone = ExclusionZone | OverheadLine


def _site(zones: Sequence[Zone]) -> SiteZones:
    """The zones (exclusion zones and overhead lines, in any order) as a :class:`SiteZones`."""
    return SiteZones(exclusions=tuple(z for z in zones if isinstance(z, ExclusionZone)),
                     lines=tuple(z for z in zones if isinstance(z, OverheadLine)))


def swing_blocker(machine: Machine, zones: Sequence[Zone], base: BasePose, start: ArrayLike,
                  goal: ArrayLike, time: float = STOPPING_TIME) -> str | None:
    """The first zone the swing from configuration ``start`` to ``goal`` passes the arm over, or near (in either end's
    arm shape), or None."""
    if not zones:
        return None
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    count = max(int(math.ceil(abs(goal[0] - start[0]) / SWING_STEP)), 1) + 1
    swings = np.linspace(start[0], goal[0], count)
    q = np.concatenate([np.column_stack([swings, np.broadcast_to(end[1:], (count, 3))]) for end in (start, goal)])
    boxes = machine.body_boxes(q, base, links=SWUNG_LINKS)
    margins = stopping_margins(machine, q, base, time, boxes)
    found = intrusions(_site(zones), boxes, margins, step=PLAN_STEP)
    return found[0].zone if found else None


def path_blocker(machine: Machine, zones: Sequence[Zone], base: BasePose, q: ArrayLike,
                 time: float = STOPPING_TIME) -> tuple[str, int] | None:
    """The first zone the path ``q`` (K, 4) passes the house or the arm over (a line: near), and the knot of ``q`` where
    it comes nearest (or the last before), each configuration in its own arm shape and kept its stopping distance;
    None when clear.
    Knots more than ``SWING_STEP`` of swing apart are joined by configurations linearly in between."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if not zones or not len(q):
        return None
    counts = np.maximum(np.ceil(np.abs(np.diff(q[:, 0])) / SWING_STEP).astype(int), 1)  # pieces per gap
    knot = np.repeat(np.arange(len(q) - 1), counts)  # the knot each configuration starts from
    within = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / np.repeat(counts, counts)
    dense = np.vstack([q[knot] + within[:, None] * (q[knot + 1] - q[knot]), q[-1:]])
    knot_of = np.append(knot, len(q) - 1)
    boxes = machine.body_boxes(dense, base, links=SWUNG_LINKS)
    margins = stopping_margins(machine, dense, base, time, boxes)
    found = intrusions(_site(zones), boxes, margins, step=PLAN_STEP)
    return (found[0].zone, int(knot_of[found[0].index])) if found else None


def choose_swing(machine: Machine, zones: Sequence[Zone], base: BasePose, start: ArrayLike,
                 goal: ArrayLike) -> tuple[float | None, str | None]:
    """The goal's swing angle to plan to (the direct one, else a turn on the other way) and None; or None and the
    zone that blocks both ways."""
    goal = np.asarray(goal, dtype=float)
    start = np.asarray(start, dtype=float)
    blocker = swing_blocker(machine, zones, base, start, goal)
    if blocker is None:
        return float(goal[0]), None
    other = goal.copy()
    other[0] -= math.copysign(2.0 * math.pi, goal[0] - start[0]) if goal[0] != start[0] else 2.0 * math.pi
    if swing_blocker(machine, zones, base, start, other) is None:
        return float(other[0]), None
    return None, blocker


__all__ = ["choose_swing", "path_blocker", "swing_blocker"]
