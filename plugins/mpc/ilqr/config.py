"""Settings of the ``ilqr_al`` MPC: the family's (horizon, cost, margins) plus the solver's own."""

from __future__ import annotations

from pydantic import Field, model_validator

from ..base import MpcConfig


class IlqrAlConfig(MpcConfig):
    """MPC settings (same meaning as for ``osqp``) plus the iLQR and augmented-Lagrangian ones.

    Constraint rows are measured in units of their limit (flow, power, velocity),
    stroke rows in centimetres, so one tolerance and one penalty scale serve them all;
    the ramps are bounds on the controls (valve references), kept exactly.
    """

    max_outer: int = Field(6, ge=0, description="augmented-Lagrangian multiplier updates per tick")
    max_iterations: int = Field(4, ge=1, description="iLQR iterations per tick in all (real-time iteration): "
                                                     "an unfinished solve is used, its command scaled onto "
                                                     "the limits, and the next tick continues from it")
    damping_initial: float = Field(10.0, ge=0.0, description="Levenberg-Marquardt damping of the valve "
                                                             "references' curvature at the first tick (then "
                                                             "adapted each iteration and carried over)")
    penalty_initial: float = Field(1.0e5, gt=0.0, description="penalty mu on the constraint rows at the start "
                                                              "of each tick")
    penalty_growth: float = Field(10.0, gt=1.0, description="factor on mu of a row still violated after an "
                                                            "outer iteration")
    penalty_max: float = Field(1.0e9, gt=0.0, description="cap on mu (conditioning of the LQ step)")
    constraint_tolerance: float = Field(1e-3, gt=0.0, description="largest violation (and complementarity "
                                                                  "residual) accepted, in units of the limit")
    cost_tolerance: float = Field(1e-3, gt=0.0, description="inner convergence: a step that gains (or is "
                                                            "predicted to gain) less than this share of the "
                                                            "cost ends the inner solve")
    step_tolerance: float = Field(1e-4, gt=0.0, description="inner convergence: largest change of a valve "
                                                            "reference, in units of its range")

    @model_validator(mode="after")
    def _penalties_ordered(self) -> "IlqrAlConfig":
        if self.penalty_max < self.penalty_initial:
            raise ValueError("penalty_max must be at least penalty_initial")
        return self
