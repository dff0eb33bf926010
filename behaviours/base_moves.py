"""``MoveBase``: the crawler to the base location on the blackboard.

Lifecycle: ``initialise`` notes the target; ``update`` answers SUCCESS at once when the
crawler already stands within ``position_tolerance`` (and ``heading_tolerance``) of it —
the first base location, where a mission starts — and otherwise sends ``drive_base``
once, holds the arm (valves neutral) and stays RUNNING while the backend reports
``moving_base``, then SUCCESS if the reported pose is within tolerance, FAILURE
otherwise or after ``max_drive_time``. Relocalising the map after a move (scan
registration against the map, degenerate-geometry check) comes with the base-moves
issue; until then the pose is the backend's own, which the report notes.
"""

from __future__ import annotations

import math

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.frames import wrap_angle
from earthcut.model.units import degrees

from . import keys
from .errors import TaskError
from .leaf import Leaf, LeafConfig, Port
from .reference_tracking import neutral


class MoveBase(Leaf):
    """Drive the crawler to the base location on the blackboard (no relocalisation yet: see the docstring)."""

    summary = "crawler to the next base location"
    inputs = {"target": Port(keys.BASE_LOCATION, "the base location to drive to"),
              "base_locations": Port(keys.BASE_LOCATIONS, "all base locations, in visiting order")}

    class Config(LeafConfig):
        position_tolerance: float = Field(0.2, gt=0, description="arrival tolerance [m]")
        heading_tolerance: degrees(gt=0, le=45) = Field(3.0, description="arrival heading tolerance [deg]")
        max_drive_time: float = Field(600.0, gt=0, description="give up a drive after this [s]")

    def initialise(self) -> None:
        self._target = self.read("target")
        self._sent = False
        self._start = self.context.now()
        log = self.context.log
        bases = list(self.read("base_locations"))
        log.base_count = len(bases)
        log.base_index = next((i for i, b in enumerate(bases) if b == self._target), log.base_index)

    def _offset(self) -> tuple[float, float]:
        base = self.context.require_backend().state().base
        distance = math.hypot(base.x - self._target.x, base.y - self._target.y)
        return distance, abs(float(wrap_angle(base.yaw - self._target.yaw)))

    def update(self) -> Status:
        backend = self.context.require_backend()
        distance, heading = self._offset()
        arrived = distance <= self.config.position_tolerance and heading <= self.config.heading_tolerance
        if not self._sent:
            if arrived:
                self.feedback_message = f"at base location {self.context.log.base_index + 1} ({distance:.2f} m)"
                return Status.SUCCESS
            backend.drive_base(self._target)
            self._sent = True
        neutral(self)
        if backend.state().moving_base:
            if self.context.now() - self._start > self.config.max_drive_time:
                self.feedback_message = f"{TaskError.DRIVE_TIMEOUT.tag()} still driving, {distance:.1f} m to go"
                return Status.FAILURE
            self.feedback_message = f"driving to base location {self.context.log.base_index + 1}: {distance:.1f} m"
            return Status.RUNNING
        self.context.log.span(f"base {self.context.log.base_index + 1}", "move", self._start, self.context.now(),
                              arrived)
        if not arrived:
            self.feedback_message = (f"{TaskError.DRIVE_TIMEOUT.tag()} stopped {distance:.2f} m, "
                                     f"{np.degrees(heading):.1f} deg from the base location")
            return Status.FAILURE
        self.feedback_message = f"arrived at base location {self.context.log.base_index + 1} ({distance:.2f} m)"
        return Status.SUCCESS
