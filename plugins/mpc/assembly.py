"""Values of the OSQP matrices and vectors for one :class:`TrackingProblem`.

OSQP solves ``min 1/2 z'Pz + q'z  s.t.  l <= Az <= u``. States are expressed as
deviations from the measured configuration (``dx = q - q0``) so that every row is
of order one and OSQP's relative tolerances are not inflated by absolute cylinder
lengths of several metres. Flow and power rows are written as fractions of their
full limits (the right-hand side is the usable fraction, ``limit_margin``), so they
are of order one as well and a row residual of ``eps`` is ``eps`` of the limit;
input rows are in units of each velocity limit for the same reason. All values
are written into the fixed CSC patterns of :class:`QpLayout` through its slot maps,
with array operations only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .problem import TrackingProblem
from .qp_layout import TRIU_I, TRIU_J, QpLayout

FloatArray = NDArray[np.float64]

#: factors on the zone rows and on their slacks' bound rows: a zone row's dual is the cost of a metre of clearance,
#: ~1e5 where it holds the arm up against the reference, and a slack's bound row carries up to the 1e6 penalty;
#: scaled, both come near the other rows' duals, where OSQP's one step size suits them (closed loop, a reference
#: 1.2 m into a zone's margin, with ``OsqpMpc``'s slack warm start: ~50 iterations a tick against 200-550 unscaled;
#: clear of it: 2-10)
ZONE_ROW_SCALE = 30.0
SLACK_ROW_SCALE = 30.0


@dataclass
class QpValues:
    """Data of one QP in OSQP's form (matrix values in CSC slot order)."""

    Px: FloatArray
    q: FloatArray
    Ax: FloatArray
    l: FloatArray  # noqa: E741 - OSQP's name
    u: FloatArray


class QpAssembler:
    """Fills P, q, A, l, u of a layout from tracking problems."""

    def __init__(self, layout: QpLayout):
        self.layout = layout
        self._Ax = np.zeros(layout.A.nnz)
        self._Px = np.zeros(layout.P.nnz)

    def values(self, problem: TrackingProblem) -> QpValues:
        lay = self.layout
        rows = lay.rows
        n = lay.steps
        h = problem.step_lengths[:, None]
        c = problem.lead[:, None]
        vmax = problem.velocity_max
        if problem.steps != n:
            raise ValueError(f"problem has {problem.steps} steps, the layout {n}")
        # ------------------------------------------------------------ cost
        hess, grad = problem.state_cost()
        Px = self._Px
        Pslots = lay.P.slots
        Px[Pslots["state"]] = 2.0 * hess[:, TRIU_I, TRIU_J]
        r2 = 2.0 * problem.input_weight
        Px[Pslots["up"]] = r2
        Px[Pslots["um"]] = r2
        q = np.empty(lay.n_var)
        q[lay.dx] = 2.0 * (hess @ problem.q0 + grad)  # deviation coordinates
        q[lay.up] = -r2 * problem.u_ref
        q[lay.um] = r2 * problem.u_ref
        # ------------------------------------------------------------ constraint matrix
        Ax = self._Ax
        S = lay.A.slots
        Ax[S["init"]] = 1.0
        Ax[S["dyn_next"]] = 1.0
        Ax[S["dyn_curr"]] = -1.0
        Ax[S["dyn_up"]] = -c
        Ax[S["dyn_um"]] = c
        Ax[S["dyn_prev_up"]] = -(h - c)[1:]
        Ax[S["dyn_prev_um"]] = (h - c)[1:]
        Ax[S["flow_up"]] = problem.area_extend / problem.flow_limit
        Ax[S["flow_um"]] = problem.area_retract / problem.flow_limit
        Ax[S["power_up"]] = problem.power_plus / problem.power_limit
        Ax[S["power_um"]] = problem.power_minus / problem.power_limit
        Ax[S["stroke"]] = 1.0
        # input rows in units of the velocity limit: a residual of eps there is eps of the limit,
        # which keeps the sign of the split tight enough for the flow and power rows
        Ax[S["bound_up"]] = 1.0 / problem.velocity_max
        Ax[S["bound_um"]] = 1.0 / problem.velocity_max
        # ramp rows in units of the velocity limit like the input rows (in units of a step's ramp limit,
        # the swing's 2 % of its velocity limit, they are kept tighter but took OSQP several times the
        # iterations); OSQP keeps the swing's 30 deg/s^2 to about 2 %
        gain = problem.ramp_gain / vmax
        Ax[S["ramp_up"]] = 1.0 / vmax
        Ax[S["ramp_um"]] = -1.0 / vmax
        Ax[S["ramp_prev_up"]] = -gain[1:]
        Ax[S["ramp_prev_um"]] = gain[1:]
        if lay.zones:  # the zone rows: g . dx_k + slack >= lower - g . q0, and the slack >= 0
            gradient, lower = self._zone_rows(problem)
            Ax[S["zone_state"]] = ZONE_ROW_SCALE * gradient
            Ax[S["zone_slack"]] = ZONE_ROW_SCALE
            Ax[S["slack"]] = SLACK_ROW_SCALE
            # an active row's slack costs the exact penalty; a row left out leaves its slack free (no cost), so no
            # dual has to build up on a bound that does not matter
            q[lay.slack] = np.where(np.isfinite(lower), problem.zone_penalty, 0.0)
        # ------------------------------------------------------------ bounds
        lo = np.zeros(lay.n_con)
        hi = np.zeros(lay.n_con)
        first = (h - c)[0] * problem.v0  # the measured velocity's part of the first step
        lo[rows.dyn[0]] = hi[rows.dyn[0]] = first
        ramp = problem.ramp_max / vmax
        lo[rows.ramp], hi[rows.ramp] = -ramp, ramp
        lo[rows.ramp[0]] += gain[0] * problem.v0  # the measured velocity's part of the first change
        hi[rows.ramp[0]] += gain[0] * problem.v0
        lo[rows.flow] = -np.inf
        lo[rows.power] = -np.inf
        if problem.constrained:
            hi[rows.flow] = problem.flow_max / problem.flow_limit
            hi[rows.power] = problem.power_max / problem.power_limit
            lo[rows.stroke] = problem.stroke_lo - problem.q0[1:]
            hi[rows.stroke] = problem.stroke_hi - problem.q0[1:]
            hi[rows.bound_up] = 1.0
            hi[rows.bound_um] = 1.0
            if lay.zones:
                lo[rows.zone] = ZONE_ROW_SCALE * lower
                hi[rows.zone] = np.inf
                hi[rows.slack] = np.inf
        else:
            hi[rows.flow] = np.inf
            hi[rows.power] = np.inf
            lo[rows.stroke] = -np.inf
            hi[rows.stroke] = np.inf
            hi[rows.bound_up] = np.inf
            hi[rows.bound_um] = np.inf
            lo[rows.zone] = -np.inf
            hi[rows.zone] = hi[rows.slack] = np.inf
        return QpValues(Px.copy(), q, Ax.copy(), lo, hi)

    def _zone_rows(self, problem: TrackingProblem) -> tuple[FloatArray, FloatArray]:
        """The zone rows' gradients (K, Z, 4) and lower bounds (K, Z) in deviation coordinates; a problem without zone
        data (the nominal one, an unconstrained build) leaves every row out."""
        lay = self.layout
        shape = (lay.knots.size, lay.zones)
        data = problem.zones
        if data is None:
            return np.zeros(shape + (4,)), np.full(shape, -np.inf)
        if data.lower.shape != shape or not np.array_equal(data.knots, lay.knots):
            raise ValueError(f"zone rows {data.lower.shape} at other knots than the layout's {shape}")
        return data.gradient, data.lower - np.einsum("kzj,j->kz", data.gradient, problem.q0)
