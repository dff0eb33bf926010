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
        if not np.all(np.abs(later - later[:1]) <= 1e-8 + 1e-5 * np.abs(later[:1])):  # np.allclose, cheaper
            raise ValueError("ramp gains must be constant after the first step")
        self._g = later[0]  # (4,) the constant gain of steps 1..N-1
        # neighbouring actuators with the same gain (at most two groups: swing and cylinders), as slices
        self._groups: list[tuple[slice, float]] = []
        start = 0
        for i in range(1, 5):
            if i == 4 or self._g[i] != self._g[start]:
                self._groups.append((slice(start, i), float(self._g[start])))
                start = i

    def velocities(self, w: FloatArray) -> FloatArray:
        """Velocities ``u (..., N, 4)`` of controls ``w`` from the measured ``v0``.

        With the first step's own gain applied to ``v0`` (``drive_0 = g_0 v0 + s_0 w_0 = u_0``) the
        recurrence ``u_k = g u_{k-1} + s_k w_k`` from ``u_{-1} = 0`` is one constant-gain filter over
        all steps: a cumulative sum (``g = 1``) or one ``lfilter`` call per group of actuators.
        """
        drive = self.scale * w
        drive[..., 0, :] += self.gain[0] * self.v0
        if drive.shape[-2] == 1:
            return drive
        u = np.empty_like(drive)
        for cols, g in self._groups:
            if g == 0.0:
                u[..., cols] = drive[..., cols]
            elif g == 1.0:
                np.cumsum(drive[..., cols], axis=-2, out=u[..., cols])
            else:
                u[..., cols] = lfilter([1.0], [1.0, -g], drive[..., cols], axis=-2)
        return u

    def controls(self, u: FloatArray) -> FloatArray:
        """The controls that give velocities ``u`` (not clipped to the box)."""
        previous = np.concatenate([np.broadcast_to(self.v0, u.shape[:-2] + (1, 4)), u[..., :-1, :]], axis=-2)
        return (u - self.gain * previous) / self.scale

    def control_step(self, du: FloatArray) -> FloatArray:
        """The change of the controls that changes the velocities by ``du`` (``v0`` fixed)."""
        previous = np.concatenate([np.zeros_like(du[..., :1, :]), du[..., :-1, :]], axis=-2)
        return (du - self.gain * previous) / self.scale
