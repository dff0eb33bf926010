"""The MPC family: a local planner that turns the planner's reference into limit-respecting motion.

Each tick a behaviour calls :meth:`MpcPlugin.step` with the measured (better:
filtered, :mod:`earthcut.model.joint_filter`) configuration, actuator velocities
and cylinder pressures and the time-allocated reference (paper section VI-B); it
gets back an :class:`~earthcut.plugins.mpc.result.MpcResult` whose first part (the
``command``, valid for ``hold`` seconds) goes to the backend. :meth:`MpcPlugin.reset`
drops the warm start when a new reference begins. ``step`` never raises: a failure
is a safe-stop result with a reason code.
"""

from __future__ import annotations

import abc
from typing import Literal

from numpy.typing import ArrayLike
from pydantic import Field, model_validator

from earthcut.model.messages import MachineState
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.base import Plugin, PluginConfig

from .result import MpcResult


class MpcConfig(PluginConfig):
    """Settings every MPC plugin shares: horizon, cost and how limits are applied."""

    horizon: float = Field(6.0, gt=0.0, description="prediction horizon [s] (paper: 6 s)")
    dt: float = Field(0.04, gt=0.0, description="discretisation and integration step [s] (paper: 0.04 s)")
    tick: float = Field(0.1, gt=0.0, description="expected time between ticks [s]; the command's hold time")
    cost_space: Literal["tip", "configuration"] = Field(
        "tip", description="tracking error measured on the bucket tip and angle (linearised each solve) "
                           "or on swing and cylinder lengths")
    position_weight: float = Field(1.0e4, ge=0.0, description="tip position error weight [1/m^2] (tip space)")
    angle_weight: float = Field(4.0e4, ge=0.0, description="bucket angle error weight [1/rad^2] (tip space)")
    configuration_weight: tuple[float, float, float, float] = Field(
        (1.0e4, 1.0e4, 1.0e4, 1.0e4), description="swing [1/rad^2] and cylinder [1/m^2] error weights "
                                                  "(configuration space)")
    regularization: float = Field(1.0, ge=0.0, description="configuration error weight added in tip space "
                                                           "to keep the Hessian well conditioned")
    input_weight: float = Field(1000.0, gt=0.0, description="weight on (u - u_ref)^2 with u in units of each "
                                                          "actuator's reference velocity")
    terminal_weight: float = Field(10.0, ge=0.0, description="factor on the last state's tracking weight")
    actuator_dynamics: bool = Field(
        True, description="predict with the valves' first-order lag and the swing's acceleration limit "
                          "(false: the pure integrator q' = u)")
    limit_margin: float = Field(1.0, gt=0.0, le=1.0, description="fraction of the flow and power limits "
                                                                 "the plan may use")
    recovery_speed: float = Field(0.5, gt=0.0, le=1.0, description="fraction of the velocity limit at "
                                                                   "which a cylinder that starts outside its "
                                                                   "stroke is required to move back in")

    @model_validator(mode="after")
    def _horizon_holds_steps(self) -> "MpcConfig":
        if self.horizon < self.dt:
            raise ValueError("horizon must be at least one step dt")
        return self

    @property
    def steps(self) -> int:
        """Number of prediction steps N (horizon / dt, rounded)."""
        return max(1, int(round(self.horizon / self.dt)))


class MpcPlugin(Plugin, abc.ABC):
    """Base of the ``earthcut.mpc`` family."""

    family = "mpc"
    Config = MpcConfig

    @abc.abstractmethod
    def step(self, time: float, q_measured: ArrayLike, pressures: ArrayLike, reference: Trajectory,
             t_ref: float, q_rate: ArrayLike | None = None) -> MpcResult:
        """Plan from the measured state at machine ``time``.

        ``pressures`` are the measured (4, 2) extend/retract pressures [Pa], held over
        the horizon; ``t_ref`` is the time along ``reference`` that corresponds to
        ``time`` (the reference is sampled at ``t_ref + k dt``). ``q_rate`` are the
        actuators' current velocities, where the prediction starts from; without them
        the previous plan's velocity at ``time`` (standing still after a reset). Within one
        reference the constrained plugins start from the valves' openings their own
        commands imply instead (:mod:`.spool_state`).
        """

    def track(self, state: MachineState, reference: Trajectory, t_ref: float) -> MpcResult:
        """:meth:`step` from a backend's (preferably filtered) :class:`MachineState`, rates included."""
        return self.step(state.time, state.q, state.pressures, reference, t_ref, q_rate=state.q_rate)

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget the previous solution (warm start, linearisation) before a new reference."""
