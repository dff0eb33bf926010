"""Where every variable, row and matrix entry of the tracking QP lives.

The QP is built once with a fixed sparsity pattern and then only its values change
(OSQP refactorises numerically, never symbolically). This module owns the index
arithmetic: variable and row offsets, and for each named *block* of matrix entries
the CSC slots its values go to, so that filling the matrices each tick is a handful
of vectorised assignments ``data[slots] = values``.

Variables, for horizon ``N`` (states at steps 0..N, inputs at steps 0..N-1, step
lengths ``h_k``; ``u = up - um``, ``u[-1]`` is the measured velocity ``v0``)::

    dx[k, i]   state minus the measured configuration q0      (N+1, 4)
    up[k, i]   extending part of the velocity  (>= 0)         (N, 4)
    um[k, i]   retracting part of the velocity (>= 0)         (N, 4)

Rows, in this order (``c_k``, ``g_k``: see :mod:`.problem`)::

    init[i]       dx[0] = 0                                    4
    dyn[k, i]     dx[k+1] - dx[k] - c_k u[k]
                    - (h_k - c_k) u[k-1] = 0                   (N, 4)
    flow[k]       pump flow at step k  [L/s]                   (N,)
    power[k]      hydraulic power at step k  [kW]              (N,)
    stroke[k, j]  cylinder j's state at step k+1               (N, 3)
    bound_up[k,i] up[k, i] (velocity limit and sign)           (N, 4)
    bound_um[k,i] um[k, i]                                     (N, 4)
    ramp[k, i]    u[k] - g_k,i u[k-1]: how fast a velocity
                    can change (valve lag, swing inertia)      (N, 4)
    zone[j, z]    zone z's linearised clearance at knot j,
                    plus its slack (:mod:`.zone_rows`)         (K, Z)
    slack[j, z]   the slack itself (>= 0)                      (K, Z)

With zones the variables end with ``slack[j, z]`` (K, Z); without (``Z = 0``) the layout is
the one above with no zone rows or slacks at all.

(Written with velocity-change variables of their own, box-bounded and tied to the
velocities by equality rows, the ramp limits took OSQP about twice the iterations
in closed loop; in units of a step's limit rather than the velocity limit, too.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

IntArray = NDArray[np.int64]

#: upper triangle of a 4x4 block, row-major: (i, j) with i <= j
TRIU_I, TRIU_J = np.triu_indices(4)


class SparsePattern:
    """A fixed CSC pattern assembled from named blocks; ``slots[name]`` has the block's shape.

    Each block is given as arrays of row and column indices of one shape; the
    pattern must have no duplicate entries (every entry belongs to exactly one block).
    """

    def __init__(self, shape: tuple[int, int], blocks: dict[str, tuple[IntArray, IntArray]]):
        rows = np.concatenate([np.ravel(r) for r, _ in blocks.values()])
        cols = np.concatenate([np.ravel(c) for _, c in blocks.values()])
        nnz = rows.size
        order = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=shape).tocsc()
        order.sort_indices()
        if order.nnz != nnz:
            raise ValueError("duplicate entries in a QP sparsity pattern")
        entry_of_slot = order.data.astype(np.int64) - 1
        slot_of_entry = np.empty(nnz, dtype=np.int64)
        slot_of_entry[entry_of_slot] = np.arange(nnz)
        self.shape = shape
        self.nnz = nnz
        self.indices = order.indices.astype(np.int64)
        self.indptr = order.indptr.astype(np.int64)
        self.slots: dict[str, IntArray] = {}
        offset = 0
        for name, (r, _) in blocks.items():
            size = np.size(r)
            self.slots[name] = slot_of_entry[offset:offset + size].reshape(np.shape(r))
            offset += size

    def matrix(self, data: NDArray[np.float64]) -> sp.csc_matrix:
        """The pattern with values ``data`` (in CSC slot order) as a scipy CSC matrix."""
        return sp.csc_matrix((data, self.indices.copy(), self.indptr.copy()), shape=self.shape)


@dataclass(frozen=True)
class RowBlocks:
    """Row index arrays of each constraint group."""

    init: IntArray  # (4,)
    dyn: IntArray  # (N, 4)
    flow: IntArray  # (N,)
    power: IntArray  # (N,)
    stroke: IntArray  # (N, 3)
    bound_up: IntArray  # (N, 4)
    bound_um: IntArray  # (N, 4)
    ramp: IntArray  # (N, 4)
    zone: IntArray  # (K, Z)
    slack: IntArray  # (K, Z)


class QpLayout:
    """Variable and row indices and the P and A patterns of the tracking QP with ``steps`` steps, and ``zones`` zone
    rows at each of the state indices ``knots`` (:func:`~.zone_rows.zone_knots`)."""

    def __init__(self, steps: int, knots: NDArray[np.intp] | None = None, zones: int = 0):
        n = self.steps = int(steps)
        if n < 1:
            raise ValueError("the MPC horizon needs at least one step")
        self.knots = np.zeros(0, dtype=np.intp) if knots is None or zones == 0 else np.asarray(knots, dtype=np.intp)
        self.zones = int(zones) if self.knots.size else 0
        # ------------------------------------------------------------ variables
        self.dx = np.arange(4 * (n + 1)).reshape(n + 1, 4)
        self.up = self.dx.size + np.arange(4 * n).reshape(n, 4)
        self.um = self.up.max() + 1 + np.arange(4 * n).reshape(n, 4)
        self.slack = self.um.max() + 1 + np.arange(self.knots.size * self.zones).reshape(self.knots.size, self.zones)
        self.n_var = int(self.um.max() + 1 + self.slack.size)
        # ------------------------------------------------------------ rows
        offset = 0

        def take(*shape: int) -> IntArray:
            nonlocal offset
            size = int(np.prod(shape))
            block = offset + np.arange(size, dtype=np.int64).reshape(shape)
            offset += size
            return block

        self.rows = RowBlocks(init=take(4), dyn=take(n, 4), flow=take(n), power=take(n), stroke=take(n, 3),
                              bound_up=take(n, 4), bound_um=take(n, 4), ramp=take(n, 4),
                              zone=take(self.knots.size, self.zones), slack=take(self.knots.size, self.zones))
        self.n_con = offset
        # ------------------------------------------------------------ P (upper triangle)
        state_rows = self.dx[:, TRIU_I]  # (N+1, 10)
        state_cols = self.dx[:, TRIU_J]
        self.P = SparsePattern((self.n_var, self.n_var), {
            "state": (state_rows, state_cols),
            "up": (self.up, self.up),
            "um": (self.um, self.um),
        })
        # ------------------------------------------------------------ A
        r = self.rows
        flow_rows = np.repeat(r.flow[:, None], 4, axis=1)
        power_rows = np.repeat(r.power[:, None], 4, axis=1)
        self.A = SparsePattern((self.n_con, self.n_var), {
            "init": (r.init, self.dx[0]),
            "dyn_next": (r.dyn, self.dx[1:]),
            "dyn_curr": (r.dyn, self.dx[:-1]),
            "dyn_up": (r.dyn, self.up),
            "dyn_um": (r.dyn, self.um),
            "dyn_prev_up": (r.dyn[1:], self.up[:-1]),
            "dyn_prev_um": (r.dyn[1:], self.um[:-1]),
            "flow_up": (flow_rows, self.up),
            "flow_um": (flow_rows, self.um),
            "power_up": (power_rows, self.up),
            "power_um": (power_rows, self.um),
            "stroke": (r.stroke, self.dx[1:, 1:]),
            "bound_up": (r.bound_up, self.up),
            "bound_um": (r.bound_um, self.um),
            "ramp_up": (r.ramp, self.up),
            "ramp_um": (r.ramp, self.um),
            "ramp_prev_up": (r.ramp[1:], self.up[:-1]),
            "ramp_prev_um": (r.ramp[1:], self.um[:-1]),
            "zone_state": (np.repeat(r.zone[:, :, None], 4, axis=2),
                           np.broadcast_to(self.dx[self.knots][:, None, :], r.zone.shape + (4,))),
            "zone_slack": (r.zone, self.slack),
            "slack": (r.slack, self.slack),
        })

    def split(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Primal vector -> ``(dx (N+1, 4), up (N, 4), um (N, 4))`` (copies)."""
        return z[self.dx], z[self.up], z[self.um]

    def join(self, dx: NDArray[np.float64], up: NDArray[np.float64], um: NDArray[np.float64]) -> NDArray[np.float64]:
        """The inverse of :meth:`split`."""
        z = np.zeros(self.n_var)  # the slacks (if any) at 0
        z[self.dx] = dx
        z[self.up] = up
        z[self.um] = um
        return z
