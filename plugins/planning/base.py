"""The planning family: excavation path generation for one dig cycle (paper section VI-A).

A planning plugin turns the current landscape (a :class:`HeightMap` from the mapping
plugin), the target landscape and the machine model into the five phase
trajectories of a dig cycle — approach, cut, lift, convey, dump — that the MPC
tracks. It never raises for a landscape it cannot work: the answer carries an
:class:`Outcome` code and a sentence instead.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from typing import ClassVar, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.dump_area import DumpArea
from earthcut.model.frames import BasePose
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import TerrainSpec
from earthcut.plugins.base import Plugin

from .results import CyclePlan, ProfileKind

#: A target landscape: a terrain spec, a height map, or any ``z = f(x, y)`` on site arrays.
TargetLike = Union[TerrainSpec, HeightMap, Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]]
#: Where a cycle may remove soil: ``inside = region(x, y)`` on site arrays.
Region = Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.bool_]]


class PlanningPlugin(Plugin, abc.ABC):
    """Base of the ``earthcut.planning`` family."""

    family: ClassVar[str] = "planning"

    @abc.abstractmethod
    def plan_cycle(self, current: HeightMap, target: TargetLike, base: BasePose, swing: float,
                   start_q: ArrayLike, dump_site: DumpArea | Sequence[float],
                   previous: ProfileKind | None = None, *, kind: ProfileKind | None = None,
                   region: Region | None = None) -> CyclePlan:
        """Plan one dig cycle in the excavation plane at ``swing`` from configuration ``start_q``.

        ``dump_site`` is the dump area (the plugin chooses where in it the load lands, says where in
        ``plan.landing``, and answers ``DUMP_AREA_FULL`` when no place takes it), or a site point
        ``(x, y)`` or ``(x, y, z)`` every load is dumped at; ``previous`` is the profile
        of the last cycle in this plane (for the tip-grading hysteresis). ``kind`` is the profile
        the caller decided on (None: the plugin selects it); if it cannot be planned the outcome
        says so, and ``plan.kind`` is always what was actually planned. ``region(x, y) -> bool``
        (site arrays) is where the cycle may remove soil (None: everywhere); outside it the
        ground counts as done, while the map there still counts for collisions.
        """

    def finishable(self, target: TargetLike, base: BasePose, points: ArrayLike) -> NDArray[np.bool_] | None:
        """Per site point ``(N, 2)``: whether this plugin can finish the target there from ``base``.

        "Finish" is what the last cycles do — for a planner that grades, a tip-grading pose on
        the target at the point. The mission checks use it to say, before a run, what part of the
        ROI no base location can finish. None: the plugin cannot tell (no check is made).
        """
        return None

