"""The LQ step of one iLQR iteration as one banded KKT solve: the backward pass's independent check.

Around an iterate the dynamics are exactly linear — velocities ``u_k = g_k u_{k-1} +
s_k w_k`` from the controls (:mod:`.inputs`), states ``q_{k+1} = q_k + c_k u_k +
e_k u_{k-1}`` (``e = h - c``, :mod:`..problem`) — and the merit is modelled by a
:class:`~.terms.Quadratic` in ``u`` and ``q``. With a given set of controls moved by
given amounts (``dw_k,i = t_k,i``: the clamped ones, onto their bounds) the step that
minimises the model subject to the dynamics solves a KKT system that is banded when
its unknowns are ordered by time: ``(lambda_k, kappa_k, du_k, dq_{k+1})`` per step —
dynamics multipliers, clamp multipliers (a clamp row ``du_k - g_k du_{k-1} = s_k
t_k``; an unclamped control's row reads ``kappa = 0``) — 16 unknowns per step,
half-bandwidth 12, assembled through precomputed index maps and factorised by one
LAPACK ``dgbsv`` (1.3-2 ms for 150 steps on the 2-core VM, no Python loop).

It is not the solver's step: which controls end up at their bounds is what the
backward pass of :mod:`.backward` finds, step by step from the horizon's end, and a
banded solve cannot (re-solving with the controls the step pushes past a bound
clamped found a swing's 30-step acceleration chain 5-7 steps per solve). Given the
backward pass's clamped set it must give the same step; the tests hold it to that.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from .terms import Quadratic

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: lower and upper half-bandwidth of the KKT system (dynamics and clamp rows reach 12 entries)
BAND = 12
#: unknowns per step: lambda_k, kappa_k, du_k, dq_{k+1}
BLOCK = 16


class BandedKkt:
    """The LQ step for a given clamped set as one banded solve of its KKT system (LAPACK ``dgbsv``)."""

    def __init__(self, steps: int):
        n = self.steps = int(steps)
        self.size = BLOCK * n
        k = np.arange(n)[:, None]
        i = np.arange(4)[None, :]
        lam, clamp, inp, state = (BLOCK * k + off + i for off in (0, 4, 8, 12))  # (N, 4) each
        self.inputs, self.states, self.clamps = inp.ravel(), state.ravel(), clamp.ravel()
        blocks: dict[str, tuple[IntArray, IntArray]] = {
            "uu": (np.repeat(inp[:, :, None], 4, 2), np.repeat(inp[:, None, :], 4, 1)),
            "qq": (np.repeat(state[:, :, None], 4, 2), np.repeat(state[:, None, :], 4, 1)),
            "kk": (clamp, clamp),
            "lq": (lam, state),
            "lq_prev": (lam[1:], state[:-1]),
            "lu": (lam, inp),
            "lu_prev": (lam[1:], inp[:-1]),
            "ku": (clamp, inp),
            "ku_prev": (clamp[1:], inp[:-1]),
        }
        rows = 2 * BAND + BAND + 1  # dgbsv's storage: BAND extra rows for the fill-in of pivoting
        self._ab = np.zeros((rows, self.size), order="F")
        self._slots: dict[str, tuple[IntArray, IntArray | None]] = {}
        for name, (r, c) in blocks.items():
            upper = None if name in ("uu", "qq", "kk") else self._flat(c, r)  # off-diagonal: both triangles
            self._slots[name] = (self._flat(r, c), upper)

    def _flat(self, r: IntArray, c: IntArray) -> IntArray:
        """Positions in the band storage (Fortran order) of entries ``(r, c)``."""
        return 2 * BAND + r - c + self._ab.shape[0] * c

    def _put(self, flat: FloatArray, name: str, values) -> None:
        lower, upper = self._slots[name]
        flat[lower] = values
        if upper is not None:
            flat[upper] = values

    def solve(self, quad: Quadratic, lead: FloatArray, trail: FloatArray, gain: FloatArray, scale: FloatArray,
              clamped: NDArray[np.bool_], target: FloatArray) -> FloatArray:
        """The velocity step ``du (N, 4)``: ``lead`` = ``c_k``, ``trail`` = ``e_k`` (N,); ``gain`` = ``g_k`` and
        ``scale`` = ``s_k`` (N, 4); ``clamped`` (N, 4) the controls whose change is given, ``target`` that change."""
        ab = self._ab
        ab[:] = 0.0
        flat = ab.reshape(-1, order="F")  # a view: ab is Fortran-ordered
        on = clamped.astype(float)
        self._put(flat, "uu", quad.uu)
        self._put(flat, "qq", quad.qq)
        self._put(flat, "kk", 1.0 - on)
        self._put(flat, "lq", 1.0)
        self._put(flat, "lq_prev", -1.0)
        self._put(flat, "lu", np.repeat(-lead[:, None], 4, 1))
        self._put(flat, "lu_prev", np.repeat(-trail[1:, None], 4, 1))
        self._put(flat, "ku", on)
        self._put(flat, "ku_prev", -(on * gain)[1:])
        rhs = np.zeros(self.size)
        rhs[self.inputs] = -quad.u.ravel()
        rhs[self.states] = -quad.q.ravel()
        rhs[self.clamps] = (on * scale * target).ravel()
        _, _, x, info = lapack.dgbsv(BAND, BAND, ab, rhs, overwrite_ab=True, overwrite_b=True)
        if info != 0:
            raise np.linalg.LinAlgError(f"banded KKT solve failed (dgbsv info {info})")
        return x[self.inputs].reshape(self.steps, 4)
