"""The predicted trajectory and warm start of the next solve, from the previous solution.

The step grid is aligned to machine time (:func:`~.problem.time_grid`), so every
step of a new tick but the first (shortened) one coincides with a step of the
previous plan: the previous inputs and per-step duals carry over by index, the
first step taking those of the old step it falls in and steps beyond the old
horizon the old last one. The carried-over inputs rolled out from the *measured*
state (configuration and actuator velocities) give the
predicted trajectory along which the cost is linearised; the same states and
inputs, and the duals, warm-start OSQP (this cuts the iterations several-fold, see
shared/reference/numerics-notes.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.hydraulics import split_velocity

from .problem import lag_coefficients
from .qp_layout import QpLayout

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Solution:
    """A solved tick, kept for the next one."""

    times: FloatArray  # (N+1,) its step times
    z: FloatArray  # primal (layout order)
    y: FloatArray  # dual


@dataclass(frozen=True)
class Prediction:
    """Linearisation states and warm start for a new tick."""

    q_lin: FloatArray  # (N+1, 4) predicted trajectory from the measured state
    z: FloatArray
    y: FloatArray


def rollout(q0: FloatArray, u: FloatArray, step_lengths: FloatArray, v0: FloatArray | None = None,
            time_constant: float = 0.0) -> FloatArray:
    """States ``(N+1, 4)`` of the prediction model from ``q0`` and velocity ``v0`` (default 0).

    ``q_{k+1} = q_k + c_k u_k + (h_k - c_k) u_{k-1}`` (:mod:`.problem`); with
    ``time_constant = 0`` the integrator ``q_{k+1} = q_k + h_k u_k``.
    """
    _, lead = lag_coefficients(step_lengths, time_constant)
    previous = np.vstack([np.zeros((1, 4)) if v0 is None else np.asarray(v0, dtype=float)[None, :], u[:-1]])
    q = np.empty((len(u) + 1, 4))
    q[0] = q0
    np.cumsum(lead[:, None] * u + (step_lengths - lead)[:, None] * previous, axis=0, out=q[1:])
    q[1:] += q0
    return q


class WarmStarter:
    """Shifts a previous solution to a new tick."""

    def __init__(self, layout: QpLayout, time_constant: float = 0.0):
        self.layout = layout
        self.time_constant = time_constant
        rows = layout.rows
        #: variables and rows that belong to step k, one row of this matrix per step (shifted together)
        self._input_vars = np.hstack([layout.up, layout.um])  # (N, 8)
        self._dyn_rows = rows.dyn  # duals: costates, carried as they are
        #: rows whose duals balance per-step cost terms (weights scale with the step length)
        self._rate_rows = np.hstack([rows.flow[:, None], rows.power[:, None], rows.stroke, rows.bound_up,
                                     rows.bound_um, rows.ramp])  # (N, 17)

    def predict(self, previous: Solution | None, times: FloatArray, q0: FloatArray,
                v0: FloatArray | None = None) -> Prediction | None:
        """The previous plan carried over to step ``times``, or None when there is none usable.

        None on the first tick, after a failure or :meth:`reset`, and when time went
        back or past the old horizon.
        """
        if previous is None or not (previous.times[0] <= times[0] < previous.times[-1]):
            return None
        lay = self.layout
        middle = 0.5 * (times[:-1] + times[1:])
        old = np.clip(np.searchsorted(previous.times, middle, side="right") - 1, 0, lay.steps - 1)
        inputs = previous.z[self._input_vars][old]
        q_lin = rollout(q0, inputs[:, :4] - inputs[:, 4:], np.diff(times), v0, self.time_constant)
        z = np.zeros(lay.n_var)  # zone slacks (if any) at 0
        z[lay.dx] = q_lin - q0
        z[self._input_vars] = inputs
        y = previous.y.copy()
        y[self._dyn_rows] = previous.y[self._dyn_rows][old]
        scale = (np.diff(times) / np.diff(previous.times)[old])[:, None]
        y[self._rate_rows] = scale * previous.y[self._rate_rows][old]
        return Prediction(q_lin, z, y)

    def cold(self, times: FloatArray, q0: FloatArray, u_ref: FloatArray, v0: FloatArray | None = None) -> Prediction:
        """A first guess without a previous plan: the reference rates rolled out from the measured state."""
        up, um = split_velocity(u_ref)
        q_lin = rollout(q0, u_ref, np.diff(times), v0, self.time_constant)
        return Prediction(q_lin, self.layout.join(q_lin - q0, up, um), np.zeros(self.layout.n_con))
