"""The boom's axis frame {b0} and the joint about it, from the machine model: what sensors-to-vehicle refers to.

{b0} (the paper's frame on the boom's rotation axis) is the boom link frame at zero boom angle:
origin on the boom foot pin's axis in the arm plane (the machine file's boom foot ``(r, z)``, at
``y = arm_offset``), axes those of the cabin. The boom link frame at boom angle ``theta`` is
``{b0} @ joint(theta)`` with ``joint(theta) = rot_y(-theta)``, as
:meth:`earthcut.model.kinematics.ArmKinematics.link_transforms` builds it. Two more lines are drawing
dimensions and serve as the calibration's references: the swing axis, in {b0} the vertical line through
``(-r_foot, -arm_offset)``, and the stick's pin axis, in the boom link frame the line along y through
``(boom_length, 0, 0)`` (the link's x axis points at it by definition).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from earthcut.model.frames import Transform, rot_y
from earthcut.model.machine import Machine

from .revolute import AxisLine


@dataclass(frozen=True)
class BoomFrames:
    """The boom foot pin in the cabin's arm plane ``(r, z)`` [m], the arm plane's offset ``y`` and the boom's
    pin-to-pin length [m]."""

    foot_r: float
    foot_z: float
    arm_offset: float
    boom_length: float

    @classmethod
    def from_machine(cls, machine: Machine) -> "BoomFrames":
        foot = machine.geometry.boom_foot
        return cls(float(foot[0]), float(foot[1]), float(machine.kinematics.arm_offset),
                   float(machine.geometry.boom_length))

    def b0_in_cabin(self) -> Transform:
        """{b0} -> cabin."""
        return Transform(np.eye(3), np.array([self.foot_r, self.arm_offset, self.foot_z]))

    @staticmethod
    def joint(theta: ArrayLike) -> Transform:
        """The boom link frame at boom angle ``theta`` [rad] -> {b0} (batched like ``theta``)."""
        theta = np.asarray(theta, dtype=float)
        return Transform(rot_y(-theta), np.zeros(theta.shape + (3,)))

    def swing_axis_in_b0(self) -> AxisLine:
        return AxisLine(np.array([0.0, 0.0, 1.0]), np.array([-self.foot_r, -self.arm_offset, 0.0]))

    def stick_axis_in_boom(self) -> AxisLine:
        return AxisLine(np.array([0.0, 1.0, 0.0]), np.array([self.boom_length, 0.0, 0.0]))


__all__ = ["BoomFrames"]
