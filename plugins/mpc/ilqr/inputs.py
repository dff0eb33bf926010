"""The iLQR's controls: valve references as fractions of their range, bounded by a box.

The prediction model (:mod:`..problem`) moves each actuator's velocity by
``u_k = g_k u_{k-1} + s_k w_k`` with ``w_k`` in ``[-1, 1]``: a cylinder's valve
reference ``w v_max`` through the lag (``g = 1 - a_k``, ``s = a_k v_max``), the swing's
acceleration ``w a_max`` (``g = 1``, ``s = a_max h_k``). These are exactly the
``osqp`` plugin's ramp rows, written as bounds on a control of their own: the iLQR
keeps them by clamping controls at their bounds in its backward pass, as
control-limited DDP does. As augmented-Lagrangian rows on the velocities instead, the
rows of a swing that accelerates at its limit for 30 steps were found one step per
iteration (each Gauss-Newton model knows only the rows active at its iterate), and
even a reference within every limit took the full 14 iterations a tick.
Without ramp limits (``actuator_dynamics: false``) ``u = v_max w``.

All steps after the first have the same length, so the recurrence has constant
coefficients from step 1 on and runs as a cumulative sum (swing) or one IIR filter
call (the cylinders, ``scipy.signal.lfilter``) for any number of trajectories at once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from ..problem import TrackingProblem

FloatArray = NDArray[np.float64]


class ValveInputs:
    """Maps controls ``w (..., N, 4)`` to velocities ``u`` and back."""

    def __init__(self, problem: TrackingProblem):
        ramps = np.isfinite(problem.ramp_max) & problem.constrained
        self.gain = np.where(ramps, problem.ramp_gain, 0.0)  # (N, 4) g_k
        self.scale = np.where(ramps, problem.ramp_max, problem.velocity_max)  # (N, 4) s_k
        self.v0 = problem.v0
        later = self.gain[1:] if len(self.gain) > 1 else self.gain
        if not np.allclose(later, later[:1]):
            raise ValueError("ramp gains must be constant after the first step")
        self._g = later[0]  # (4,) the constant gain of steps 1..N-1

    def _filter(self, x: FloatArray, start: FloatArray) -> FloatArray:
        """``y_k = g y_{k-1} + x_k`` along axis -2 from ``y_{-1} = start`` (constant ``g`` per actuator)."""
        y = np.empty_like(x)
        for group in np.unique(self._g):  # at most two values: swing and cylinders
            cols = np.flatnonzero(self._g == group)
            xs = x[..., cols]
            if group == 0.0:
                y[..., cols] = xs
            elif group == 1.0:
                y[..., cols] = start[..., None, cols] + np.cumsum(xs, axis=-2)
            else:
                y[..., cols], _ = lfilter([1.0], [1.0, -group], xs, axis=-2, zi=group * start[..., None, cols])
        return y

    def velocities(self, w: FloatArray) -> FloatArray:
        """Velocities ``u (..., N, 4)`` of controls ``w`` from the measured ``v0``."""
        drive = self.scale * w
        u = np.empty_like(drive)
        u[..., 0, :] = self.gain[0] * self.v0 + drive[..., 0, :]
        if u.shape[-2] > 1:
            u[..., 1:, :] = self._filter(drive[..., 1:, :], u[..., 0, :])
        return u

    def controls(self, u: FloatArray) -> FloatArray:
        """The controls that give velocities ``u`` (not clipped to the box)."""
        previous = np.concatenate([np.broadcast_to(self.v0, u.shape[:-2] + (1, 4)), u[..., :-1, :]], axis=-2)
        return (u - self.gain * previous) / self.scale

    def control_step(self, du: FloatArray) -> FloatArray:
        """The change of the controls that changes the velocities by ``du`` (``v0`` fixed)."""
        previous = np.concatenate([np.zeros_like(du[..., :1, :]), du[..., :-1, :]], axis=-2)
        return (du - self.gain * previous) / self.scale
