"""What every constrained MPC checks before it solves a tick: a usable measured state and reference.

A tick never raises (the executive must be able to stop the machine whatever the MPC got):
unusable input is answered with the reason code and a sentence, which the plugin turns into a
safe stop. Written once for the ``osqp``, ``ilqr_al`` and ``cvxpy`` plugins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from earthcut.model.trajectory import Trajectory

from .result import LocalTrajectory, MpcError


@dataclass(frozen=True)
class TickInputs:
    """A tick's measured state, checked: configuration (4,), pressures (4, 2), start velocities (4,)."""

    q0: np.ndarray
    pressures: np.ndarray
    v0: np.ndarray


@dataclass(frozen=True)
class Unusable:
    """Why a tick's input cannot be solved on."""

    code: MpcError
    reason: str


def start_velocity(time: float, q_rate: ArrayLike | None, plan: LocalTrajectory | None) -> np.ndarray | None:
    """The actuators' velocities at ``time``: as measured, else the last plan's (zeros without one); None when
    measured but unusable (wrong shape, not finite)."""
    if q_rate is not None:
        v0 = np.asarray(q_rate, dtype=float)
        return v0 if v0.shape == (4,) and np.all(np.isfinite(v0)) else None
    if plan is not None and plan.times[0] <= time <= plan.times[-1]:
        return plan.velocity_at(time)
    return np.zeros(4)


def check_tick(time: float, q_measured: ArrayLike, pressures: ArrayLike, reference: Trajectory, t_ref: float,
               q_rate: ArrayLike | None, plan: LocalTrajectory | None) -> TickInputs | Unusable:
    """The tick's inputs as arrays, or why they are unusable (``INVALID_STATE``, ``INVALID_REFERENCE``)."""
    q0 = np.asarray(q_measured, dtype=float)
    p = np.asarray(pressures, dtype=float)
    if q0.shape != (4,) or p.shape != (4, 2) or not (np.all(np.isfinite(q0)) and np.all(np.isfinite(p))
                                                     and np.isfinite(time)):
        return Unusable(MpcError.INVALID_STATE, f"measured state unusable: q {np.shape(q0)}, pressures "
                                                f"{np.shape(p)}, time {time} (need (4,) and (4, 2), all finite)")
    v0 = start_velocity(float(time), q_rate, plan)
    if v0 is None:
        return Unusable(MpcError.INVALID_STATE,
                        f"measured actuator velocities unusable: {np.shape(q_rate)} (need (4,), finite)")
    if not (np.isfinite(t_ref) and np.all(np.isfinite(reference.q)) and np.all(np.isfinite(reference.t))):
        return Unusable(MpcError.INVALID_REFERENCE, "reference trajectory or its time is not finite")
    return TickInputs(q0, p, v0)
