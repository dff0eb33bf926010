"""A* on the 4D lattice of swing angle and boom, stick and bucket cylinder lengths (phases 1, 3, 4, 5).

Cost of a move is the oil volume it moves through the actuators — head area when a
cylinder extends, rod area when it retracts, motor displacement for the swing (the
paper's "aggregate flow in and out of each cylinder") — plus a small time term: each
actuator's travel time at its reference velocity, priced at ``time_weight`` x pump
flow. Both are sums over actuators of a sign-dependent price times the displacement
(a weighted L1 norm), so the heuristic — the same norm of the remaining displacement —
is a lower bound of every path (admissible and consistent) and exact in free space.
Ties between the many equal-cost orders of moves go to the node nearest the goal
(f is compared after rounding, then h).

A node is free when the machine clears the ground by ``clearance`` (a *funnel*
relaxes this near an endpoint that itself sits lower, e.g. the bucket at the point of
attack: ``clearance_at_endpoint + funnel_rate x lattice distance``) and, with
``spill=True`` (phase 4, and phase 3 here too), when the bucket holds its soil —
every orientation that would spill is an obstacle. Validity is checked per tile of the
lattice (:data:`TILE`), all of its nodes in one batch the first time the search touches
it, with a per-part bound that decides most nodes before the per-point gather (exactly:
the same answers as checking each node alone); the open list is a binary heap.

Because the cost is a per-axis norm of the displacement, a straight segment between
the endpoints is an optimal path whenever it is free; it is checked first (sampled at
lattice resolution) and the search runs only when it is blocked. The lattice is
anchored at the endpoint that touches the ground (phase 1: its goal, otherwise the
start), so that endpoint is a node; the other endpoint is joined by a sub-step move.
Runs of moves are afterwards replaced by straight segments wherever the straight
segment is free (``shortcut``), which never adds flow.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .arm import ArmModel, AxisLattice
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
    """A* over swing and cylinder lengths with numpy-batched neighbour checks."""

    def __init__(self, arm: ArmModel, step: ArrayLike, *, time_weight: float, funnel_rate: float,
                 spill_margin: float, shortcut: bool = True):
        self.arm = arm
        self.step = np.asarray(step, dtype=float)
        hyd = arm.machine.hydraulics
        self.extend, self.retract = hyd.extend_area, hyd.retract_area
        self.v_ref = hyd.reference_velocity
        self.time_price = time_weight * hyd.pump_flow_max
        self.up_price = self.extend + self.time_price / self.v_ref
        self.down_price = self.retract + self.time_price / self.v_ref
        delta = MOVES * self.step
        self.move_cost = self._cost(delta)
        self.funnel_rate = funnel_rate
        self.spill_margin = spill_margin
        self.shortcut = shortcut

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
        c_start = float(self.clearance_of(field, start)[0])
        c_goal = float(self.clearance_of(field, goal)[0])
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
        chain, expansions = space.search(budget)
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
        n = max(int(np.ceil(np.max(np.abs(b - a) / self.step))), 1)
        t = (np.arange(1, n) / n)[:, None]
        if len(t) == 0:
            return True
        q = a + t * (b - a)
        d_s = np.max(np.abs(q - q_start) / self.step, axis=1)
        d_g = np.max(np.abs(q - q_goal) / self.step, axis=1)
        margin = np.minimum(clearance, np.minimum(f_start + self.funnel_rate * d_s, f_goal + self.funnel_rate * d_g))
        pose = self.arm.pose_of(q)
        ok = field.clearance(field.swing_index(q[:, 0]), pose) >= margin
        if spill:
            ok &= self.arm.holds(pose.bucket_angle, self.spill_margin)
        return bool(ok.all())

    def _shortcut(self, q: FloatArray, field: CollisionField, clearance: float, spill: bool, f_start: float,
                  f_goal: float) -> FloatArray:
        """Greedy: from each kept knot jump to the farthest later knot reachable in a straight free line."""
        out = [q[0]]
        i = 0
        while i < len(q) - 1:
            j = len(q) - 1
            while j > i + 1 and not self._segment_free(field, q[i], q[j], clearance, spill, f_start, f_goal,
                                                       q[0], q[-1]):
                j = max(i + 1, i + (j - i) // 2) if j - i > 8 else j - 1
            out.append(q[j])
            i = j
        return np.array(out)


#: lattice nodes evaluated together (swing, boom, stick, bucket): validity is a pure function of the node, so
#: checking whole tiles at once gives the per-node answers of one-by-one checks at a fraction of the numpy calls
TILE = np.array([6, 3, 3, 3], dtype=np.intp)
#: node status codes
UNKNOWN, FREE, BLOCKED, CLOSED = 0, 1, 2, 3


class _SearchSpace:
    """One A* search: the padded 4D lattice, its lazily checked node validity and the search itself.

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
        """Arm-plane sample points per cylinder node, shared by every swing angle the search visits."""
        span3 = self.span[1:]
        self.span3 = span3
        self.strides3 = np.array([span3[1] * span3[2], span3[2], 1], dtype=np.intp)
        self.slot_of = np.full(int(np.prod(span3)), -1, dtype=np.intp)
        self.cached: tuple[NDArray[np.intp], FloatArray, FloatArray, FloatArray] | None = None

    def _points(self, rel3: NDArray[np.intp]) -> NDArray[np.intp]:
        """Rows in :attr:`cached` of cylinder nodes (indices relative to ``lo``), computing the missing ones.

        :attr:`cached` holds per cylinder node the column bins (:meth:`CollisionField.point_bins`) and
        heights of the sample points, each part's lowest point and the bucket angle.
        """
        codes3 = rel3 @ self.strides3
        missing = np.unique(codes3[self.slot_of[codes3] < 0])
        if missing.size:
            m3 = np.stack(np.unravel_index(missing, self.span3), axis=-1)
            pose = self.astar.arm.pose(self.theta_table[np.arange(3)[None, :], m3])
            r, z = self.field.points_of(pose)
            part = self.field.point_part
            z_low = np.stack([z[:, part == i].min(axis=1) for i in range(int(part.max()) + 1)], axis=-1)
            n_cached = 0 if self.cached is None else len(self.cached[0])
            self.slot_of[missing] = n_cached + np.arange(len(missing))
            new = (self.field.point_bins(r), z, z_low, pose.bucket_angle)
            self.cached = new if self.cached is None else tuple(  # type: ignore[assignment]
                np.concatenate([a, b]) for a, b in zip(self.cached, new))
        return self.slot_of[codes3]

    def _margin_of(self, k: NDArray[np.intp]) -> FloatArray:
        """Required clearance of lattice nodes: ``clearance``, relaxed by the funnels near the endpoints."""
        rate = self.astar.funnel_rate
        d_s = np.abs(k - self.k_start).max(axis=1)
        d_g = np.abs(k - self.k_goal).max(axis=1)
        return np.minimum(self.clearance, np.minimum(self.f_start + rate * d_s, self.f_goal + rate * d_g))

    def heuristic(self, k: NDArray[np.intp]) -> FloatArray:
        """Cost of the straight move to the goal's lattice node (admissible, consistent)."""
        rest = self.goal - self.config_of(k) - (self.goal - self.config_of(self.k_goal))
        return self.astar._cost(rest)

    def _free(self, k: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Whether lattice nodes ``(N, 4)`` clear the ground by their margin (and, with spill, hold the soil)."""
        node = self._points(k[:, 1:] - self.lo[1:])
        assert self.cached is not None
        bins, z, z_low, phi = self.cached
        ok = self.field.clears_bins(k[:, 0], node, bins, z, z_low, self._margin_of(k))
        if self.spill:
            ok &= self.astar.arm.holds(phi[node], self.astar.spill_margin)
        return ok

    def _init_arrays(self) -> None:
        """Per-node arrays; cost, parent and heuristic are written when a node's tile is checked (or pushed)."""
        size = int(np.prod(self.span_p))
        status = np.zeros(tuple(self.span_p), dtype=np.int8)  # UNKNOWN, FREE, BLOCKED (the padding) or CLOSED
        for axis in range(4):
            index = [slice(None)] * 4
            index[axis] = [0, -1]  # type: ignore[call-overload]
            status[tuple(index)] = BLOCKED
        self.status = status.ravel()
        self.h = np.empty(size)
        self.g = np.empty(size)  # read only where the status is FREE, i.e. the tile was checked
        self.parent = np.empty(size, dtype=np.intp)
        self.tiles = -(-self.span_p // TILE)
        self.tile_done = np.zeros(int(np.prod(self.tiles)), dtype=bool)
        self.tile_local = np.stack(np.unravel_index(np.arange(int(np.prod(TILE))), TILE), axis=-1)

    def evaluate(self, codes: NDArray[np.intp]) -> None:
        """Check every node of the tiles holding the unknown nodes ``codes``: status, heuristic, cost inf."""
        rel_p = np.stack(np.unravel_index(codes, self.span_p), axis=-1)
        tiles = np.unique(np.ravel_multi_index(tuple((rel_p // TILE).T), self.tiles))
        tiles = tiles[~self.tile_done[tiles]]
        self.tile_done[tiles] = True
        origin = np.stack(np.unravel_index(tiles, self.tiles), axis=-1) * TILE
        nodes = (origin[:, None, :] + self.tile_local[None, :, :]).reshape(-1, 4)
        nodes = nodes[np.all((nodes >= 1) & (nodes <= self.span), axis=1)]
        k = nodes - 1 + self.lo
        flat = nodes @ self.strides
        self.status[flat] = np.where(self._free(k), FREE, BLOCKED)
        self.h[flat] = self.heuristic(k)
        self.g[flat] = np.inf

    # -------------------------------------------------------------- the search

    def search(self, budget: int) -> tuple[list[int] | None, int]:
        """A*: the chain of node codes from the start's node to the goal's, or None; and the expansions.

        Exact A* (f = g + h, h consistent), the start node taken as given. The open list is a binary heap
        keyed on f rounded to ``quantum`` (equal-cost paths compare equal), then h, then push order.
        """
        offsets = MOVES @ self.strides
        move_cost = self.astar.move_cost
        status, h_of, g_cost, parent = self.status, self.h, self.g, self.parent
        code_start, code_goal = int(self.code_of(self.k_start)), int(self.code_of(self.k_goal))
        self.evaluate(np.array([code_start]))
        g_cost[code_start] = 0.0
        parent[code_start] = -1
        h0 = float(self.heuristic(self.k_start[None])[0])
        quantum = max(h0, 1e-9) * 1e-9
        heap: list[tuple[float, float, int, int]] = [(float(round(h0 / quantum)), h0, 0, code_start)]
        pushed = 1
        expansions = 0
        push, pop = heapq.heappush, heapq.heappop
        while heap:
            code = pop(heap)[3]
            if status[code] == CLOSED:
                continue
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

    def _chain(self, code: int) -> list[int]:
        chain = []
        while code >= 0:
            chain.append(code)
            code = int(self.parent[code])
        chain.reverse()
        return chain
