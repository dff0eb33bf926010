"""A* on the 4D lattice of swing angle and boom, stick and bucket cylinder lengths (phases 1, 3, 4, 5).

Cost of a move is the oil volume it moves through the actuators — head area when a
cylinder extends, rod area when it retracts, motor displacement for the swing (the
paper's "aggregate flow in and out of each cylinder") — plus a small time term: each
actuator's travel time at its reference velocity, priced at ``time_weight`` x pump
flow. Both are sums over actuators of a sign-dependent price times the displacement
(a weighted L1 norm), so the same norm of the remaining displacement is a lower bound
of every path (admissible and consistent) and exact in free space. Ties between the
many equal-cost orders of moves go to the node nearest the goal (f is compared after
rounding, then h).

That norm cannot see an obstacle: around a mound in the way of the swing the search
expands every node whose detour is cheaper than the real one (about a thousand). A
search that is still running after :data:`HEURISTIC_AFTER` expansions, or whose f has
risen to :data:`HEURISTIC_RISE` x the start's, switches to a tighter bound (re-keying
its open list; exact, both bounds being consistent): a path enters every swing index
between its node and the goal's, each time at a free cylinder node, so a backward pass
over the swing indices with one two-price L1 distance transform per index
(:func:`l1_transform`) gives the cheapest chain of such entries — against a cheap
superset of the free set (bucket and house clearance, the bucket holding its soil) in
a box of the cylinder lattice around the endpoints, with a bound on leaving the box
(:meth:`_SearchSpace._init_heuristic`). It is admissible and consistent, often exact at
the start (the search then expands little more than the path), and infinite where no
path can reach the goal (such nodes count as blocked).

A node is free when the machine clears the ground by ``clearance`` (a *funnel*
relaxes this near an endpoint that itself sits lower, e.g. the bucket at the point of
attack: ``clearance_at_endpoint + funnel_rate x lattice distance``) and, with
``spill=True`` (phase 4, and phase 3 here too), when the bucket holds its soil —
every orientation that would spill is an obstacle. Validity is checked per tile of the
lattice (:data:`TILE`), all of its nodes in one batch the first time the search touches
it: the spill test first (per cylinder node, for the whole lattice at once), then
nodes the bound's superset already excludes, then a per-part bound that decides most
of the rest before the per-point gather (exactly: the same answers as checking each
node alone); the open list is a binary heap, the per-node arrays are reused from
search to search.

Because the cost is a per-axis norm of the displacement, a straight segment between
the endpoints is an optimal path whenever it is free; it is checked first (sampled at
lattice resolution) and the search runs only when it is blocked. The lattice is
anchored at the endpoint that touches the ground (phase 1: its goal, otherwise the
start), so that endpoint is a node; the other endpoint is joined by a sub-step move.
Runs of moves are afterwards replaced by straight segments wherever the straight
segment is free (``shortcut``, the candidate segments of a knot checked in one batch),
which never adds flow.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .arm import PARTS, ArmModel, AxisLattice
from .collision import CollisionField

FloatArray = NDArray[np.float64]

MOVES = np.array([m for m in itertools.product((-1, 0, 1), repeat=4) if any(m)], dtype=np.intp)


@dataclass(frozen=True)
class AStarResult:
    q: FloatArray | None  #: (K, 4) path from the exact start to the exact goal
    expansions: int
    flow: float  #: oil volume moved along the path [m^3]
    reason: str


def path_flow(arm: ArmModel, q: FloatArray) -> float:
    """Oil volume moved through the actuators along a path [m^3]."""
    return float(arm.machine.hydraulics.actuator_flows(np.diff(q, axis=0)).sum())


class LatticeAStar:
    """A* over swing and cylinder lengths with numpy-batched neighbour checks.

    ``heuristic_pad``, ``heuristic_cells``, ``heuristic_after`` and ``heuristic_rise`` set the swing-layer
    bound (defaults :data:`HEURISTIC_PAD`, :data:`HEURISTIC_CELLS`, :data:`HEURISTIC_AFTER`,
    :data:`HEURISTIC_RISE`); a negative ``heuristic_pad`` turns it off (the plain norm throughout).
    """

    def __init__(self, arm: ArmModel, step: ArrayLike, *, time_weight: float, funnel_rate: float,
                 spill_margin: float, shortcut: bool = True, heuristic_pad: int | None = None,
                 heuristic_cells: int | None = None, heuristic_after: int | None = None,
                 heuristic_rise: float | None = None):
        self.arm = arm
        self.step = np.asarray(step, dtype=float)
        hyd = arm.machine.hydraulics
        self.extend, self.retract = hyd.extend_area, hyd.retract_area
        self.v_ref = hyd.reference_velocity
        self.time_price = time_weight * hyd.pump_flow_max
        self.up_price = self.extend + self.time_price / self.v_ref
        self.down_price = self.retract + self.time_price / self.v_ref
        self.step_up, self.step_down = self.up_price * self.step, self.down_price * self.step  #: per lattice step
        delta = MOVES * self.step
        self.move_cost = self._cost(delta)
        self.funnel_rate = funnel_rate
        self.spill_margin = spill_margin
        self.shortcut = shortcut
        self.heuristic_pad = HEURISTIC_PAD if heuristic_pad is None else heuristic_pad
        self.heuristic_cells = HEURISTIC_CELLS if heuristic_cells is None else heuristic_cells
        self.heuristic_after = HEURISTIC_AFTER if heuristic_after is None else heuristic_after
        self.heuristic_rise = HEURISTIC_RISE if heuristic_rise is None else heuristic_rise
        #: per-node arrays of finished searches, reused by the next (list pop/append are atomic: a search on
        #: another thread takes its own)
        self._buffers: list[_Buffers] = []

    def _cost(self, delta: FloatArray) -> FloatArray:
        """Oil volume moved plus priced actuator-seconds: a per-axis weighted L1 norm."""
        return np.where(delta > 0, self.up_price * delta, -self.down_price * delta).sum(axis=-1)

    # ------------------------------------------------------------------ validity

    def clearance_of(self, field: CollisionField, q: FloatArray) -> FloatArray:
        """Clearance of continuous configurations ``(M, 4)``."""
        q = np.atleast_2d(q)
        return field.clearance(field.swing_index(q[:, 0]), self.arm.pose_of(q))

    # ------------------------------------------------------------------ search

    def plan(self, start: ArrayLike, goal: ArrayLike, field: CollisionField, *, clearance: float, spill: bool,
             anchor: str = "start", budget: int = 20000, swing_pad: int = 8) -> AStarResult:
        """Path from ``start`` to ``goal``; ``field`` must be anchored at the anchor endpoint's swing."""
        arm = self.arm
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        # endpoint clearances for the funnels
        c_start, c_goal = (float(c) for c in self.clearance_of(field, np.stack([start, goal])))
        f_start, f_goal = min(c_start, clearance) - 0.01, min(c_goal, clearance) - 0.01
        if spill and not (arm.holds(arm.pose_of(start).bucket_angle[0], 0.0)
                          and arm.holds(arm.pose_of(goal).bucket_angle[0], 0.0)):
            return AStarResult(None, 0, 0.0, "an endpoint of a no-spill phase does not hold the soil")
        # The cost is a per-axis norm of the displacement, so a free straight segment is an optimal path.
        if self._segment_free(field, start, goal, clearance, spill, f_start, f_goal, start, goal):
            q = np.stack([start, goal])
            return AStarResult(q, 0, path_flow(arm, q), "ok (straight segment free)")

        # the lattice search: only now is the lattice needed
        fixed = goal if anchor == "goal" else start
        space = _SearchSpace(self, field, fixed, start, goal, clearance=clearance, spill=spill, swing_pad=swing_pad,
                             f_start=f_start, f_goal=f_goal)
        try:
            chain, expansions = space.search(budget)
        finally:
            space.release()
        if chain is None:
            why = "search budget exhausted" if expansions > budget else "no free path on the lattice"
            return AStarResult(None, expansions, 0.0, f"{why} after {expansions} expansions "
                                                     f"(start clearance {c_start:.2f} m, goal {c_goal:.2f} m)")
        q = self._join(space.config_of(space.index_of_codes(chain)), start, goal)
        if self.shortcut and len(q) > 2:
            q = self._shortcut(q, field, clearance, spill, f_start, f_goal)
        return AStarResult(q, expansions, path_flow(arm, q), "ok")

    # ------------------------------------------------------------------ path post-processing

    @staticmethod
    def _join(q: FloatArray, start: FloatArray, goal: FloatArray) -> FloatArray:
        """The lattice path with the exact endpoints joined on (sub-step moves), duplicates dropped."""
        out = np.concatenate([start[None], q, goal[None]])
        keep = np.concatenate([[True], np.any(np.abs(np.diff(out, axis=0)) > 1e-9, axis=1)])
        out = out[keep]
        out[-1] = goal
        return out

    def _segment_free(self, field: CollisionField, a: FloatArray, b: FloatArray, clearance: float, spill: bool,
                      f_start: float, f_goal: float, q_start: FloatArray, q_goal: FloatArray) -> bool:
        """Whether the straight segment ``a`` -> ``b`` is free at lattice resolution (interior samples; the
        funnels measured from ``q_start`` and ``q_goal``)."""
        return bool(self._segments_free(field, a, b[None], clearance, spill, f_start, f_goal, q_start, q_goal)[0])

    def _segments_free(self, field: CollisionField, a: FloatArray, ends: FloatArray, clearance: float, spill: bool,
                       f_start: float, f_goal: float, q_start: FloatArray, q_goal: FloatArray) -> NDArray[np.bool_]:
        """:meth:`_segment_free` of the segments from ``a`` to each of ``ends`` ``(M, 4)``, in one batch (the
        same samples and per-sample answers as one segment at a time)."""
        counts = np.maximum(np.ceil(np.max(np.abs(ends - a) / self.step, axis=1)).astype(np.intp), 1)
        inner = counts - 1  # interior samples of each segment
        if inner.sum() == 0:
            return np.ones(len(ends), dtype=bool)
        seg = np.repeat(np.arange(len(ends)), inner)
        first = np.cumsum(inner) - inner
        i = np.arange(len(seg)) - first[seg] + 1
        t = (i / counts[seg])[:, None]
        q = a + t * (ends[seg] - a)
        d_s = np.max(np.abs(q - q_start) / self.step, axis=1)
        d_g = np.max(np.abs(q - q_goal) / self.step, axis=1)
        margin = np.minimum(clearance, np.minimum(f_start + self.funnel_rate * d_s, f_goal + self.funnel_rate * d_g))
        pose = self.arm.pose_of(q)
        ok = field.clearance(field.swing_index(q[:, 0]), pose) >= margin
        if spill:
            ok &= self.arm.holds(pose.bucket_angle, self.spill_margin)
        return np.bincount(seg, weights=~ok, minlength=len(ends)) == 0

    def _shortcut(self, q: FloatArray, field: CollisionField, clearance: float, spill: bool, f_start: float,
                  f_goal: float) -> FloatArray:
        """Greedy: from each kept knot jump to the first free one of a fixed sequence of later knots (the last,
        then halving toward it while more than 8 knots away, then one knot nearer at a time; the next knot
        always), all of a knot's candidates checked in one batch."""
        out = [q[0]]
        i = 0
        while i < len(q) - 1:
            candidates = []
            j = len(q) - 1
            while j > i + 1:
                candidates.append(j)
                j = max(i + 1, i + (j - i) // 2) if j - i > 8 else j - 1
            if candidates:
                free = self._segments_free(field, q[i], q[candidates], clearance, spill, f_start, f_goal, q[0], q[-1])
                j = candidates[int(np.argmax(free))] if free.any() else i + 1
            out.append(q[j])
            i = j
        return np.array(out)


#: lattice nodes evaluated together (swing, boom, stick, bucket): validity is a pure function of the node, so
#: checking whole tiles at once gives the per-node answers of one-by-one checks at a fraction of the numpy calls
TILE = np.array([6, 3, 3, 3], dtype=np.intp)
#: node status codes
UNKNOWN, FREE, BLOCKED, CLOSED = 0, 1, 2, 3
#: cylinder lattice steps the heuristic's box extends beyond the endpoints on each cylinder axis
HEURISTIC_PAD = 8
#: most (swing layer, cylinder node) cells of the heuristic's box; a larger box is shrunk (smaller pad), and
#: past pad 0 the search runs on the plain norm
HEURISTIC_CELLS = 250_000
#: the swing-layer bound is computed once the search has expanded this many nodes on the plain norm, or earlier
#: when the f it expands reaches ``HEURISTIC_RISE`` x the start's (a detour the plain norm cannot see); a
#: search that ends before never pays for it; 0: from the start
HEURISTIC_AFTER = 150
HEURISTIC_RISE = 1.25


def l1_ramps(shape: tuple[int, ...], up: FloatArray, down: FloatArray) -> list[tuple[FloatArray, FloatArray, tuple]]:
    """Per axis of a grid: the prices of ``x`` steps up and down the axis and the view reversing it, for
    :func:`l1_transform`."""
    out = []
    for axis, n in enumerate(shape):
        ramp = np.arange(n, dtype=float).reshape([-1 if a == axis else 1 for a in range(len(shape))])
        back = tuple(slice(None, None, -1) if a == axis else slice(None) for a in range(len(shape)))
        out.append((up[axis] * ramp, down[axis] * ramp, back))
    return out


def l1_transform(f: FloatArray, up: FloatArray, down: FloatArray,
                 ramps: list[tuple[FloatArray, FloatArray, tuple]] | None = None) -> FloatArray:
    """``min_x d(c, x) + f(x)`` for every node ``c`` of a grid, ``d`` the two-price L1 cost of going from ``c``
    to ``x`` (``up[i]`` per step up axis ``i``, ``down[i]`` per step down; ``ramps`` from :func:`l1_ramps`).

    Separable, one axis after the other; along an axis ``min_{x >= c} up (x - c) + f(x)`` is a reversed running
    minimum of ``f + up x`` and ``min_{x <= c} down (c - x) + f(x)`` a running minimum of ``f - down x``.
    """
    for axis, (rising, falling, back) in enumerate(ramps if ramps is not None else l1_ramps(f.shape, up, down)):
        ahead = f + rising
        ahead = np.minimum.accumulate(ahead[back], axis=axis)[back]
        ahead -= rising
        behind = f - falling
        np.minimum.accumulate(behind, axis=axis, out=behind)
        behind += falling
        f = np.minimum(ahead, behind, out=behind)
    return f


def _range_max(rows: FloatArray, lo: NDArray[np.intp], hi: NDArray[np.intp]) -> FloatArray:
    """``max(rows[s, lo[c]:hi[c] + 1])`` for every row ``s`` and range ``c``: ``(S, C)``, from a sparse table
    (running maxima over power-of-two windows; the two windows of a range's length cover it)."""
    n_rows, n = rows.shape
    table = [rows]
    while 2 ** len(table) <= n:
        w = 2 ** (len(table) - 1)
        last = table[-1]
        table.append(np.maximum(last[:, :n - 2 * w + 1], last[:, w:n - w + 1]))
    level = np.frexp((hi - lo + 1).astype(float))[1] - 1  # floor(log2(length)), exact for integers
    out = np.empty((n_rows, len(lo)))
    for lv in np.unique(level):
        cols = np.flatnonzero(level == lv)
        t = table[lv]
        out[:, cols] = np.maximum(t[:, lo[cols]], t[:, hi[cols] - 2 ** lv + 1])
    return out


class _Buffers:
    """Per-node arrays of one search, kept for the next: a fresh 10-MB array costs a page fault on every page
    the search first writes (most of a search's time once it expands only a few dozen nodes)."""

    def __init__(self, size: int):
        self.status = np.zeros(size, dtype=np.int8)
        self.h = np.zeros(size)
        self.g = np.zeros(size)
        self.parent = np.zeros(size, dtype=np.int32)


class _SearchSpace:
    """One A* search: the padded 4D lattice, its lazily checked node validity, the heuristic and the search.

    Node codes are flat indices into the lattice padded by one blocked layer on every side, so a
    neighbour is ``code + offset`` with no bounds test. Validity (clearance above the margin, the
    bucket holding its soil) and the heuristic are computed per :data:`TILE` block the first time a
    search touches it, in one batch.
    """

    def __init__(self, astar: LatticeAStar, field: CollisionField, fixed: FloatArray, start: FloatArray,
                 goal: FloatArray, *, clearance: float, spill: bool, swing_pad: int, f_start: float, f_goal: float):
        self.astar, self.field, self.spill = astar, field, spill
        self.step = astar.step
        lattice = AxisLattice.build(astar.arm, fixed[1:], self.step[1:])
        ks, kg = field.swing_index(start[0]), field.swing_index(goal[0])
        s_lo = int(np.floor(min(ks, kg))) - swing_pad
        s_hi = int(np.ceil(max(ks, kg))) + swing_pad
        self.lo = np.concatenate([[s_lo], lattice.lo]).astype(np.intp)
        self.hi = np.concatenate([[s_hi], lattice.hi]).astype(np.intp)
        self.span = self.hi - self.lo + 1
        self.span_p = self.span + 2
        self.strides = np.array([int(np.prod(self.span_p[i + 1:])) for i in range(4)], dtype=np.intp)
        self.anchor_q = np.concatenate([[field.swing0], fixed[1:]])
        self.k_start, self.k_goal = self._index_of(start), self._index_of(goal)
        self.clearance, self.f_start, self.f_goal = clearance, f_start, f_goal
        self.goal = goal
        self.theta_table = lattice.table()
        self._init_points()
        self._init_arrays()
        self.box = None
        self.evaluated: list[NDArray[np.intp]] = []  # flat codes of the checked nodes, tile batch by tile batch

    # -------------------------------------------------------------- indices

    def _index_of(self, q: FloatArray) -> NDArray[np.intp]:
        """Nearest lattice index of a configuration (clipped to the searched box)."""
        k = np.rint((q - self.anchor_q) / self.step).astype(np.intp)
        k[0] = int(np.rint(self.field.swing_index(q[0])))
        return np.clip(k, self.lo, self.hi)

    def config_of(self, k: NDArray[np.intp]) -> FloatArray:
        return self.anchor_q + k * self.step

    def code_of(self, k: NDArray[np.intp]) -> NDArray[np.intp]:
        """Padded flat codes of lattice indices ``(..., 4)``."""
        return (k - self.lo + 1) @ self.strides

    def index_of_codes(self, codes: ArrayLike) -> NDArray[np.intp]:
        """Lattice indices ``(N, 4)`` of padded flat codes."""
        return np.stack(np.unravel_index(np.asarray(codes, dtype=np.intp), self.span_p), axis=-1) - 1 + self.lo

    # -------------------------------------------------------------- node validity

    def _init_points(self) -> None:
        """The point cache per cylinder node (filled lazily) and, for the whole cylinder lattice at once, whether
        the bucket holds its soil (a sum of three joint-angle tables, the same sums as :meth:`ArmModel.pose`)."""
        span3 = self.span[1:]
        self.span3 = span3
        self.strides3 = np.array([span3[1] * span3[2], span3[2], 1], dtype=np.intp)
        self.slot_of = np.full(int(np.prod(span3)), -1, dtype=np.intp)
        self.cached: tuple[NDArray[np.intp], FloatArray, FloatArray] | None = None
        self.n_cached = 0
        th, (n1, n2, n3) = self.theta_table, span3
        if self.spill:
            phi = (th[0, :n1, None, None] + th[1, None, :n2, None]) + th[2, None, None, :n3]
            self.holds3 = self.astar.arm.holds(phi, self.astar.spill_margin).ravel()
        else:
            self.holds3 = np.ones(int(np.prod(span3)), dtype=bool)

    def _points(self, codes3: NDArray[np.intp]) -> NDArray[np.intp]:
        """Rows in :attr:`cached` of cylinder nodes (codes of indices relative to ``lo``), computing the missing
        ones.

        :attr:`cached` holds per cylinder node the column bins (:meth:`CollisionField.point_bins`) and
        heights of the sample points and each part's lowest point.
        """
        missing = np.unique(codes3[self.slot_of[codes3] < 0])
        if missing.size:
            m3 = np.stack(np.unravel_index(missing, self.span3), axis=-1)
            pose = self.astar.arm.pose(self.theta_table[np.arange(3)[None, :], m3])
            r, z = self.field.points_of(pose)
            part = self.field.point_part
            z_low = np.stack([z[:, part == i].min(axis=1) for i in range(int(part.max()) + 1)], axis=-1)
            n, m = self.n_cached, len(missing)
            new = (self.field.point_bins(r), z, z_low)
            if self.cached is None or n + m > len(self.cached[0]):  # grow by doubling: amortised copies
                size = max(2 * (n + m), 256)
                grown = tuple(np.empty((size,) + a.shape[1:], dtype=a.dtype) for a in new)
                if self.cached is not None:
                    for a, b in zip(grown, self.cached):
                        a[:n] = b[:n]
                self.cached = grown  # type: ignore[assignment]
            for a, b in zip(self.cached, new):
                a[n:n + m] = b
            self.slot_of[missing] = n + np.arange(m)
            self.n_cached = n + m
        return self.slot_of[codes3]

    def _margin_of(self, k: NDArray[np.intp]) -> FloatArray:
        """Required clearance of lattice nodes: ``clearance``, relaxed by the funnels near the endpoints."""
        rate = self.astar.funnel_rate
        d_s = np.abs(k - self.k_start).max(axis=1)
        d_g = np.abs(k - self.k_goal).max(axis=1)
        return np.minimum(self.clearance, np.minimum(self.f_start + rate * d_s, self.f_goal + rate * d_g))

    def _free(self, k: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Whether lattice nodes ``(N, 4)`` clear the ground by their margin (and, with spill, hold the soil).

        The spill test (per cylinder node, :attr:`holds3`) and the heuristic's bucket-only test (a node it
        found blocked is blocked) come first; only the nodes they pass get the full clearance check.
        """
        codes3 = (k[:, 1:] - self.lo[1:]) @ self.strides3
        ok = self.holds3[codes3]
        if self.box is not None:
            at = self.box_of3[codes3]
            inside = np.flatnonzero(at >= 0)
            ok[inside] &= ~self.box_blocked[(k[inside, 0] - self.lo[0]) * self.box_size + at[inside]]
        todo = np.flatnonzero(ok)
        if todo.size:
            node = self._points(codes3[todo])
            assert self.cached is not None
            bins, z, z_low = self.cached
            ok[todo] = self.field.clears_bins(k[todo, 0], node, bins, z, z_low, self._margin_of(k[todo]))
        return ok

    # -------------------------------------------------------------- the heuristic

    def _init_heuristic(self) -> None:
        """The swing-layer bound in a box of the cylinder lattice around the endpoints (:meth:`heuristic`).

        A path from swing index ``s`` to the goal's ``s_g`` enters every swing index in between for a first
        time, each at a free cylinder node. Its cylinder cost is at least the sum of the two-price L1 norms
        between those first entries (the cost is a per-axis price times displacement), so
        ``D_s(c) = min over x free at s + 1 of d(c, x) + D_{s+1}(x)`` (toward the goal; ``D_{s_g}(c) =
        d(c, c_g)``) bounds it from below: one :func:`l1_transform` per swing index, none where the free set
        is the one of the index before (the transform is idempotent). The free set is a superset of the
        search's: the bucket's points and the house clear the margin and, with ``spill``, the bucket holds
        its soil (boom and stick are left out, which keeps it a bound and makes it cheap). Swing indices
        beyond the endpoints take the bound of the endpoint's index (every node counted free there). A first
        entry outside the box costs at least ``E(c) = min over holding x outside the box of d(c, x) +
        d(x, c_g)``. The bound is admissible and consistent: each ``D_s`` is 1-Lipschitz in ``d``, and a move
        to a free node lands in the free set.
        """
        self.box = None
        astar = self.astar
        span3, n_swing = self.span3, int(self.span[0])
        j_s, j_g = int(self.k_start[0] - self.lo[0]), int(self.k_goal[0] - self.lo[0])
        if j_s == j_g:
            return  # no swing index to enter: the bound is the plain norm
        c_s, c_g = self.k_start[1:] - self.lo[1:], self.k_goal[1:] - self.lo[1:]
        layers = abs(j_g - j_s)  # swing indices whose free set the bound needs: from the start's (excl.) to the goal's
        for pad in range(astar.heuristic_pad, -1, -1):
            b_lo = np.maximum(np.minimum(c_s, c_g) - pad, 0)
            b_hi = np.minimum(np.maximum(c_s, c_g) + pad, span3 - 1)
            if layers * int(np.prod(b_hi - b_lo + 1)) <= astar.heuristic_cells:
                break
        else:
            return
        up, down = astar.step_up, astar.step_down
        shape = b_hi - b_lo + 1
        box = tuple(slice(int(a), int(b) + 1) for a, b in zip(b_lo, b_hi))

        def to_goal(lo: NDArray[np.intp], n: NDArray[np.intp]) -> FloatArray:
            """Two-price L1 cost from the cylinder nodes of a block to the goal's, ``(n1, n2, n3)``."""
            parts = []
            for i in range(3):
                d = c_g[i] - np.arange(lo[i], lo[i] + n[i])
                parts.append(np.where(d > 0, d * up[i + 1], -d * down[i + 1]))
            return (parts[0][:, None, None] + parts[1][None, :, None]) + parts[2][None, None, :]

        holds = self.holds3.reshape(span3)
        if np.array_equal(shape, span3):
            exit_cost: FloatArray | float = np.inf
        else:
            # a path that leaves the box first steps onto a holding node of the shell one step around it
            s_lo, s_hi = np.maximum(b_lo - 1, 0), np.minimum(b_hi + 1, span3 - 1)
            shell = holds[tuple(slice(int(a), int(b) + 1) for a, b in zip(s_lo, s_hi))].copy()
            inner = tuple(slice(int(a), int(a) + int(n)) for a, n in zip(b_lo - s_lo, shape))
            shell[inner] = False
            f = np.where(shell, to_goal(s_lo, s_hi - s_lo + 1), np.inf)
            exit_cost = l1_transform(f, up[1:], down[1:])[inner].ravel()
        # the relaxed free set of the swing indices entered, start's (excl.) to goal's (incl.)
        toward = 1 if j_g > j_s else -1
        entered = np.arange(j_s + toward, j_g + toward, toward)
        swings = entered + self.lo[0]
        hold_idx = np.flatnonzero(holds[box].ravel())
        rel = np.stack(np.unravel_index(hold_idx, shape), axis=-1) + b_lo
        free = np.zeros((len(entered), int(np.prod(shape))), dtype=bool)
        if hold_idx.size:
            arm, field = astar.arm, self.field
            r, z = arm.bucket_points(arm.pose(self.theta_table[np.arange(3)[None, :], rel]))
            bins = field._bin(r)
            table, house = field._tables(swings)
            column = np.ascontiguousarray(table[:, PARTS.index("bucket"), :])
            rate = astar.funnel_rate
            d_s = np.maximum(np.abs(swings - self.k_start[0])[:, None], np.abs(rel - c_s).max(axis=1)[None, :])
            d_g = np.maximum(np.abs(swings - self.k_goal[0])[:, None], np.abs(rel - c_g).max(axis=1)[None, :])
            margin = np.minimum(self.clearance, np.minimum(self.f_start + rate * d_s, self.f_goal + rate * d_g))
            # exactly, cheaply first: the lowest bucket point over the highest ground of the radius bins the
            # bucket spans (a sparse table of running maxima) is a lower bound of its clearance, the lowest
            # point's own clearance an upper one; the pairs between the two get all the bucket's points
            z_low, n_bins = z.min(axis=1), field.n_bins
            lower = np.minimum(house[:, None], z_low[None, :] - _range_max(column, bins.min(axis=1), bins.max(axis=1)))
            upper = np.minimum(house[:, None], z_low[None, :] - column[:, bins[np.arange(len(z)), z.argmin(axis=1)]])
            ok = lower >= margin
            i_s, i_c = np.nonzero(~ok & (upper >= margin))
            if i_s.size:
                ground = np.take(column, bins[i_c] + (i_s * n_bins)[:, None])
                ok[i_s, i_c] = np.minimum(house[i_s], (z[i_c] - ground).min(axis=1)) >= margin[i_s, i_c]
            free[:, hold_idx] = ok
        # the bound, from the goal's swing index back to the start's; beyond both, the nearest one's
        bound = np.empty((n_swing, free.shape[1]))
        bound[j_g] = to_goal(b_lo, shape).ravel()
        ramps = l1_ramps(tuple(int(n) for n in shape), up[1:], down[1:])
        before = None
        for n in range(len(entered) - 1, -1, -1):
            j = int(entered[n]) - toward  # bound[j] from the free set entered next, at entered[n]
            mask = free[n]
            if before is not None and np.array_equal(mask, before):
                bound[j] = bound[j + toward]
            else:
                f = np.where(mask, bound[j + toward], np.inf).reshape(shape)
                np.minimum(l1_transform(f, up[1:], down[1:], ramps).ravel(), exit_cost, out=bound[j])
            before = mask
        lo_j, hi_j = min(j_s, j_g), max(j_s, j_g)
        bound[:lo_j] = bound[lo_j]
        bound[hi_j + 1:] = bound[hi_j]
        ds = np.arange(n_swing) - j_g
        swing_cost = np.where(ds < 0, -ds * up[0], ds * down[0])
        self.box = (b_lo + self.lo[1:], b_hi + self.lo[1:])
        self.box_size = int(np.prod(shape))
        self.box_of3 = np.full(int(np.prod(span3)), -1, dtype=np.intp)  # box node of each cylinder node, or -1
        self.box_of3.reshape(span3)[box] = np.arange(self.box_size).reshape(shape)
        self.box_h = (swing_cost[:, None] + bound).ravel()
        # known blocked (so blocked for the search too): the nodes of the entered indices the relaxed set excludes
        blocked = np.zeros((n_swing, self.box_size), dtype=bool)
        blocked[entered] = ~free
        self.box_blocked = blocked.ravel()

    def heuristic(self, k: NDArray[np.intp]) -> FloatArray:
        """Lower bound of the cost from lattice nodes to the goal's lattice node (admissible, consistent).

        Everywhere: the cost of the straight move (the two-price L1 norm of the remaining steps); inside the
        heuristic's box the swing-layer bound of :meth:`_init_heuristic`, which is never below it (infinite
        where no path can reach the goal).
        """
        d = self.k_goal - k
        h = np.where(d > 0, d * self.astar.step_up, -d * self.astar.step_down).sum(axis=1)
        if self.box is not None:
            at = self.box_of3[(k[:, 1:] - self.lo[1:]) @ self.strides3]
            inside = np.flatnonzero(at >= 0)
            h[inside] = self.box_h[(k[inside, 0] - self.lo[0]) * self.box_size + at[inside]]
        return h

    def _init_arrays(self) -> None:
        """Per-node arrays (from the pool of :class:`LatticeAStar`, else new); cost, parent and heuristic are
        written when a node's tile is checked (or pushed), the status is cleared here."""
        size = int(np.prod(self.span_p))
        try:
            buffers = self.astar._buffers.pop()
        except IndexError:
            buffers = _Buffers(size)
        if len(buffers.status) < size:
            buffers = _Buffers(size)
        self.buffers = buffers
        self.status = buffers.status[:size]  # UNKNOWN, FREE, BLOCKED (the padding) or CLOSED
        self.status[:] = UNKNOWN
        status = self.status.reshape(tuple(self.span_p))
        for axis in range(4):
            index = [slice(None)] * 4
            index[axis] = [0, -1]  # type: ignore[call-overload]
            status[tuple(index)] = BLOCKED
        self.h = buffers.h[:size]
        self.g = buffers.g[:size]  # read only where the status is FREE, i.e. the tile was checked
        self.parent = buffers.parent[:size]
        # the swing tiling starts at the start's index on the side of the goal (no tile reaches far behind it)
        p_start = int(self.k_start[0] - self.lo[0]) + 1
        first = p_start if self.k_goal[0] >= self.k_start[0] else p_start + 1
        self.tile_shift = np.array([(-first) % TILE[0], 0, 0, 0], dtype=np.intp)
        self.tiles = -(-(self.span_p + self.tile_shift) // TILE)
        self.tile_done = np.zeros(int(np.prod(self.tiles)), dtype=bool)
        self.tile_local = np.stack(np.unravel_index(np.arange(int(np.prod(TILE))), TILE), axis=-1)

    def evaluate(self, codes: NDArray[np.intp]) -> None:
        """Check every node of the tiles holding the unknown nodes ``codes``: status, heuristic, cost inf.

        A node the heuristic finds cut off from the goal (infinite bound) is not checked and counts as blocked.
        """
        rel_p = np.stack(np.unravel_index(codes, self.span_p), axis=-1)
        tiles = np.unique(np.ravel_multi_index(tuple(((rel_p + self.tile_shift) // TILE).T), self.tiles))
        tiles = tiles[~self.tile_done[tiles]]
        self.tile_done[tiles] = True
        origin = np.stack(np.unravel_index(tiles, self.tiles), axis=-1) * TILE - self.tile_shift
        nodes = (origin[:, None, :] + self.tile_local[None, :, :]).reshape(-1, 4)
        inside = (nodes >= 1) & (nodes <= self.span)  # (N, 4) bools: four bytes a row, all true = 0x01010101
        nodes = nodes[inside.view(np.uint32)[:, 0] == 0x01010101]
        k = nodes - 1 + self.lo
        flat = nodes @ self.strides
        h = self.heuristic(k)
        free = np.isfinite(h)
        alive = np.flatnonzero(free)
        free[alive] = self._free(k[alive])
        self.status[flat] = np.where(free, FREE, BLOCKED)
        self.evaluated.append(flat)
        self.h[flat] = h
        self.g[flat] = np.inf

    # -------------------------------------------------------------- the search

    def search(self, budget: int) -> tuple[list[int] | None, int]:
        """A*: the chain of node codes from the start's node to the goal's, or None; and the expansions.

        Exact A* (f = g + h, h consistent), the start node taken as given. The open list is a binary heap
        keyed on f rounded to ``quantum`` (equal-cost paths compare equal), then h, then push order. The
        heuristic is the plain norm until the search proves hard (``heuristic_after`` expansions, or f at
        ``heuristic_rise`` x the start's), then the swing-layer bound (:meth:`_tighten`).
        """
        offsets = MOVES @ self.strides
        move_cost = self.astar.move_cost
        status, h_of, g_cost, parent = self.status, self.h, self.g, self.parent
        code_start, code_goal = int(self.code_of(self.k_start)), int(self.code_of(self.k_goal))
        switch = self.astar.heuristic_after
        if switch <= 0:
            self._init_heuristic()
            switch = -1
        self.evaluate(np.array([code_start]))
        g_cost[code_start] = 0.0
        parent[code_start] = -1
        h0 = float(self.heuristic(self.k_start[None])[0])
        if not np.isfinite(h0):
            return None, 0  # the bound proves that no free path reaches the goal
        quantum = max(h0, 1e-9) * 1e-9
        rise = float(np.rint(self.astar.heuristic_rise * h0 / quantum)) if switch > 0 else np.inf  # switches early
        heap: list[tuple[float, float, int, int]] = [(float(round(h0 / quantum)), h0, 0, code_start)]
        pushed = 1
        expansions = 0
        push, pop = heapq.heappush, heapq.heappop
        while heap:
            item = pop(heap)
            code = item[3]
            if status[code] == CLOSED:
                continue
            if expansions == switch or item[0] >= rise:  # a hard search: compute the bound, re-key the open list
                switch, rise = -1, np.inf
                push(heap, item)  # the node popped is open still
                heap = self._tighten(heap, quantum)
                pushed = len(heap)
                if not heap:
                    break
                code = pop(heap)[3]
            status[code] = CLOSED
            if code == code_goal:
                return self._chain(code_goal), expansions
            expansions += 1
            if expansions > budget:
                break
            codes = offsets + code
            st = status[codes]
            if not st.all():  # some neighbour unknown
                self.evaluate(codes[st == UNKNOWN])
                st = status[codes]
            g_new = move_cost + g_cost[code]
            sel = np.flatnonzero((st == FREE) & (g_new < g_cost[codes]))
            if sel.size == 0:
                continue
            c, g = codes[sel], g_new[sel]
            g_cost[c] = g
            parent[c] = code
            h = h_of[c]
            keys = np.rint((g + h) / quantum)
            for item in zip(keys.tolist(), h.tolist(), range(pushed, pushed + len(c)), c.tolist()):
                push(heap, item)
            pushed += len(c)
        return None, expansions

    def _tighten(self, heap: list[tuple[float, float, int, int]], quantum: float) -> list[tuple[float, float, int, int]]:
        """Switch to the swing-layer bound mid-search: the heuristic of every checked node is recomputed
        (nodes it finds cut off from the goal become blocked) and the open list is rebuilt on the new keys.

        Exact: the closed nodes' costs are optimal under any consistent heuristic, and A* goes on from the
        open list with another consistent one (never below the first).
        """
        self._init_heuristic()
        if self.box is None:
            return heap
        codes = np.concatenate(self.evaluated)
        h = self.heuristic(self.index_of_codes(codes))
        self.h[codes] = h
        dead = codes[~np.isfinite(h)]
        self.status[dead[self.status[dead] == FREE]] = BLOCKED
        open_codes = np.unique(np.array([item[3] for item in heap], dtype=np.intp))
        open_codes = open_codes[self.status[open_codes] == FREE]
        g, h = self.g[open_codes], self.h[open_codes]
        keys = np.rint((g + h) / quantum)
        heap = list(zip(keys.tolist(), h.tolist(), range(len(open_codes)), open_codes.tolist()))
        heapq.heapify(heap)
        return heap

    def release(self) -> None:
        """Hand the per-node arrays back to the pool (one set kept)."""
        if not self.astar._buffers:
            self.astar._buffers.append(self.buffers)

    def _chain(self, code: int) -> list[int]:
        chain = []
        while code >= 0:
            chain.append(code)
            code = int(self.parent[code])
        chain.reverse()
        return chain
