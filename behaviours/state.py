"""Helpers the task leaves share to read the machine's state and their base location's work.

The phases and checks read the *estimated* state (the joint-state filter's, on the
blackboard) rather than the raw measurement; a tree without the estimator leaf falls
back to the backend's measured state, so a hand-written tree still runs. Either way the
crawler pose is the backend's odometry with the context's relocalisation correction
applied (:func:`measured_state`): no leaf reads the raw odometry pose.
"""

from __future__ import annotations

import dataclasses

from earthcut.model.frames import BasePose
from earthcut.model.messages import MachineState
from earthcut.model.work_share import WorkShare

from .leaf import Leaf


def measured_state(leaf: Leaf) -> MachineState:
    """The backend's measured state, its crawler pose corrected by the last relocalisation and its boom angle by
    the calibration's zero error (``context.extrinsics``, once CalibrationLoaded? has read it)."""
    state = leaf.context.base_correction.state(leaf.context.require_backend().state())
    extrinsics = leaf.context.extrinsics
    if extrinsics is not None and extrinsics.boom_angle_offset != 0.0:
        state = dataclasses.replace(state, q=extrinsics.corrected_q(leaf.context.require_machine(), state.q))
    return state


def estimated_state(leaf: Leaf) -> MachineState:
    """The filtered machine state if the estimator has written one this tick, else the measured one."""
    backend = leaf.context.require_backend()
    if "estimate" in leaf.input_ports():
        try:
            estimate = leaf.read("estimate")
        except KeyError:
            estimate = None
        if estimate is not None and abs(estimate.time - backend.now()) < 1e-6:
            return estimate
    return measured_state(leaf)


def base_number(base: BasePose, bases: list[BasePose], default: int) -> int:
    """Index of ``base`` among the mission's base locations (``default`` if it is not one of them)."""
    return next((i for i, b in enumerate(bases) if b == base), default)


def current_share(leaf: Leaf) -> WorkShare | None:
    """The work share of the base location being worked (ports ``shares`` and ``base``), if any."""
    try:
        shares = leaf.read("shares")
        base = leaf.read("base")
    except KeyError:
        return None
    for share in shares:
        if share.base == base:
            return share
    return None
