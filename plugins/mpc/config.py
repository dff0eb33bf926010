"""The MPC plugins' settings: the family's (:class:`MpcConfig`) and those of ``osqp``, ``unconstrained`` and ``cvxpy``.

Apart from the plugins so that checking a mission (``earthcut validate``) loads the settings
alone: this module imports pydantic and nothing of a solver (no OSQP, cvxpy or scipy). The
entry points in ``earthcut.mpc.config`` name these classes; ``ilqr_al``'s are in
:mod:`.ilqr.config`. The plugins' modules re-export them.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from earthcut.plugins.base import PluginConfig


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

    zone_stride: int = Field(5, ge=1, description="the site's zones are kept at every this many steps of the "
                                                  "horizon (and its last)")
    zone_buffer: float = Field(0.1, ge=0.0, description="distance [m] kept beyond each part's stopping margin from a "
                                                        "zone, which WithinWorkspace? keeps")
    zone_activation: float = Field(0.5, gt=0.0, description="a zone's row enters the problem where the parts' "
                                                            "clearance to it along the prediction is below this [m]")
    zone_penalty: float = Field(1.0e6, gt=0.0, description="cost per metre of a zone row's slack (an exact "
                                                           "penalty: the row holds whenever it can)")

    @model_validator(mode="after")
    def _horizon_holds_steps(self) -> "MpcConfig":
        if self.horizon < self.dt:
            raise ValueError("horizon must be at least one step dt")
        return self

    @property
    def steps(self) -> int:
        """Number of prediction steps N (horizon / dt, rounded)."""
        return max(1, int(round(self.horizon / self.dt)))


class OsqpMpcConfig(MpcConfig):
    """MPC settings plus OSQP's (osqp 1.x names)."""

    eps_abs: float = Field(1e-4, gt=0.0)
    eps_rel: float = Field(1e-4, gt=0.0)
    max_iter: int = Field(1000, ge=1, description="caps a cold start far from the reference at ~0.1 s; an "
                                                  "unfinished iterate is used when its command keeps the limits")
    realtime_budget_s: float = Field(
        0.04, gt=0.0, le=1.0, description="on a real-time backend (a real machine over CAN), a solve stops after this "
                                          "wall time [s] and its iterate is used when its command keeps the limits, so a "
                                          "tick never outlasts the 0.1 s the valve commands stay fresh; in simulation "
                                          "only max_iter bounds a solve, so results do not depend on the host's speed")
    check_termination: int = Field(2, ge=1, description="iterations between termination checks")
    rho: float = Field(0.1, gt=0.0)
    adaptive_rho_interval: int = Field(25, ge=0)
    polishing: bool = False
    scaling: int = Field(0, ge=0, description="OSQP Ruiz passes; the rows are already of order one and "
                                              "each pass costs about as much as the refactorisation")


class CvxpyMpcConfig(MpcConfig):
    """MPC settings plus the cvxpy solver to use."""

    solver: str = Field("CLARABEL", description="any solver in cvxpy.installed_solvers() "
                                                "(CLARABEL, OSQP, SCS, ...)")
    solver_options: dict[str, Any] = Field(default_factory=dict,
                                           description="keyword arguments passed on to the solver "
                                                       "(e.g. tolerances, max_iter)")


__all__ = ["CvxpyMpcConfig", "MpcConfig", "OsqpMpcConfig"]
