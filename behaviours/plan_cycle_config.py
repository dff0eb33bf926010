"""PlanCycle's parameters, in a module of their own: every dig cycle of a tree gives its profile.

Checking a tree (``earthcut validate``) validates them without importing the behaviour
(:mod:`.plan_cycle`), py_trees and the planner's result types with it.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from .leaf_config import LeafConfig


class PlanCycleConfig(LeafConfig):
    """Parameters of :class:`~earthcut.behaviours.plan_cycle.PlanCycle`."""

    profile: Literal["normal_digging", "tip_grading"] = Field(
        description="the digging profile the tree chose for this cycle")
    planning_time: float = Field(1.0, gt=0, le=30,
                                 description="machine time after which a simulated run takes up the plan [s]")
    max_planning_time: float = Field(20.0, gt=0, description="give up waiting for the planner after this [s]")
    max_planes: int = Field(4, ge=1, description="planes tried per cycle before giving up")
    region_margin: float = Field(1.0, ge=0, description="how far beyond the share the cut may reach [m]: a face "
                                                        "cannot stand vertical at the ROI's edge, so the planner's "
                                                        "batter must start outside it")


__all__ = ["PlanCycleConfig"]
