"""The A* lattice search where the straight segment is blocked, against an independent reference search.

The reference (:func:`reference_search`) is the search the planner's A* is meant to be, written plainly:
the plain norm as heuristic, every lattice node checked on its own through the collision field's
per-point gather (:meth:`CollisionField.clearance_of_points`), none of the tiles, caches, bounds or the
swing-layer heuristic of :mod:`earthcut.plugins.planning.astar`. It shares with the planner only the
lattice definition (steps, strokes, joint-angle tables), the cost prices and the margins, which define
the problem. The planner's search must find the same optimal lattice cost; its paths are checked against
the collision field at lattice resolution, against the machine's body boxes and bucket shell on the true
heights, for the soil held and within the strokes; and its heuristic must never overestimate the
cost to go (checked on the reference's optimal path and, as consistency, on every edge the reference
checked), which the checks are shown to catch on an inflated heuristic.
"""

from __future__ import annotations

import heapq

import numpy as np
import pytest

from earthcut.bench.planning import MOUND_GRID, _mound_cases
from earthcut.model import BasePose
from earthcut.model.grid import HeightMap
from earthcut.plugins.planning.arm import AxisLattice
from earthcut.plugins.planning.astar import MOVES, LatticeAStar, _range_max, _SearchSpace, l1_transform, path_flow
from earthcut.plugins.planning.planner import ExcavationPlanner
from earthcut.plugins.planning.time_allocation import allocate
from test_planning_checker import box_points, dense, shell_points

#: relative tolerance of cost comparisons (sums of the same prices in another order)
REL = 1e-9
#: the stated bound on the final (shortcut) path's cost against the reference's after the same shortcut
COST_BOUND = 1.05


@pytest.fixture(scope="module")
def planner(machine):
    return ExcavationPlanner(machine)


def _approach_case(machine):
    """A phase-1 approach anchored at its goal: from a carry pose over a mound to a point of attack 5 cm
    above the ground (below ``clearance``: the funnel relaxes the margin there); empty bucket."""
    xs, ys = MOUND_GRID.centres()
    mound = 2.0 * np.exp(-(((xs - 6.8) ** 2) + ys**2) / 1.2)
    kin = machine.kinematics
    start = kin.ik_one(6.0, 2.5, np.radians(-160.0), np.radians(-30.0))
    goal = kin.ik_one(7.5, 0.05, np.radians(-110.0), np.radians(40.0))
    return mound, start, goal


def blocked_cases(machine):
    """(name, heights on MOUND_GRID, start, goal, spill, anchor): the bench's mound cases, one without the spill
    constraint, and an approach anchored at its goal."""
    out = [(f"mound{i}", mound, q0, q1, True, "start") for i, (mound, q0, q1) in enumerate(_mound_cases(machine))]
    mound, q0, q1 = _mound_cases(machine)[0]
    out.append(("mound0-nospill", mound, q0, q1, False, "start"))
    out.append(("approach", *_approach_case(machine), False, "goal"))
    return out


CASE_NAMES = ["mound0", "mound1", "mound2", "mound0-nospill", "approach"]


# ---------------------------------------------------------------------- the reference search


class Reference:
    """The lattice problem of one phase, set up from the planner's definitions, and the plain A* on it."""

    def __init__(self, planner, field, start, goal, *, spill: bool, anchor: str):
        c = planner.config
        self.astar, self.field, self.spill = planner.astar, field, spill
        arm = self.arm = planner.arm
        self.step = np.asarray(planner.astar.step)
        self.clearance, self.rate, self.spill_margin = c.clearance, c.funnel_rate, c.spill_margin
        self.start, self.goal = np.asarray(start, float), np.asarray(goal, float)
        c_start, c_goal = (float(v) for v in planner.astar.clearance_of(field, np.stack([start, goal])))
        self.f_start, self.f_goal = min(c_start, c.clearance) - 0.01, min(c_goal, c.clearance) - 0.01
        fixed = self.goal if anchor == "goal" else self.start
        self.lattice = AxisLattice.build(arm, fixed[1:], self.step[1:])
        ks, kg = field.swing_index(self.start[0]), field.swing_index(self.goal[0])
        self.lo = np.array([int(np.floor(min(ks, kg))) - c.swing_pad, *self.lattice.lo])
        self.hi = np.array([int(np.ceil(max(ks, kg))) + c.swing_pad, *self.lattice.hi])
        self.anchor_q = np.concatenate([[field.swing0], fixed[1:]])
        self.k_start, self.k_goal = self.index_of(self.start), self.index_of(self.goal)
        self.up, self.down = planner.astar.up_price * self.step, planner.astar.down_price * self.step
        self.valid: dict[tuple[int, ...], bool] = {}

    def index_of(self, q):
        k = np.rint((q - self.anchor_q) / self.step).astype(int)
        k[0] = int(np.rint(self.field.swing_index(q[0])))
        return np.clip(k, self.lo, self.hi)

    def move_cost(self, d):
        """Cost of lattice displacements ``(..., 4)`` (steps): per axis, the step's price times its count."""
        return np.where(d > 0, d * self.up, -d * self.down).sum(axis=-1)

    def norm_to_goal(self, k):
        return self.move_cost(self.k_goal - k)

    def free(self, k: np.ndarray) -> np.ndarray:
        """Validity of lattice nodes ``(N, 4)``, each on its own: strokes, clearance (funnels), spill."""
        inside = np.all((k >= self.lo) & (k <= self.hi), axis=1)
        out = np.zeros(len(k), dtype=bool)
        idx = np.flatnonzero(inside)
        if idx.size:
            kk = k[idx]
            theta = np.stack([self.lattice.theta[i][kk[:, i + 1] - self.lattice.lo[i]] for i in range(3)], axis=-1)
            pose = self.arm.pose(theta)
            r, z = self.field.points_of(pose)
            clear = self.field.clearance_of_points(kk[:, 0], r, z)
            cheb_s = np.abs(kk - self.k_start).max(axis=1)
            cheb_g = np.abs(kk - self.k_goal).max(axis=1)
            margin = np.minimum(self.clearance, np.minimum(self.f_start + self.rate * cheb_s,
                                                           self.f_goal + self.rate * cheb_g))
            ok = clear >= margin
            if self.spill:
                ok &= self.arm.holds(pose.bucket_angle, self.spill_margin)
            out[idx] = ok
        return out

    def free_cached(self, k: np.ndarray) -> np.ndarray:
        keys = [tuple(map(int, row)) for row in k]
        todo = [i for i, key in enumerate(keys) if key not in self.valid]
        if todo:
            for i, ok in zip(todo, self.free(k[todo])):
                self.valid[keys[i]] = bool(ok)
        return np.array([self.valid[key] for key in keys])

    def search(self, budget: int = 20000):
        """Plain A* (the start node taken as given): the chain of lattice indices and their costs from the start,
        or None; the same keys as the planner (f rounded to a quantum, then h, then push order)."""
        moves = MOVES
        cost = self.move_cost(moves)
        start, goal = tuple(map(int, self.k_start)), tuple(map(int, self.k_goal))
        h0 = float(self.norm_to_goal(self.k_start))
        quantum = max(h0, 1e-9) * 1e-9
        g = {start: 0.0}
        parent = {start: None}
        closed = set()
        heap = [(round(h0 / quantum), h0, 0, start)]
        pushed = 1
        while heap:
            node = heapq.heappop(heap)[3]
            if node in closed:
                continue
            closed.add(node)
            if node == goal:
                chain = []
                while node is not None:
                    chain.append(node)
                    node = parent[node]
                chain.reverse()
                return np.array(chain), np.array([g[n] for n in chain])
            if len(closed) > budget:
                return None, None
            k = np.array(node) + moves
            ok = self.free_cached(k)
            for kk, c, good in zip(k, cost, ok):
                key = tuple(map(int, kk))
                if not good or key in closed:
                    continue
                g_new = g[node] + float(c)
                if g_new < g.get(key, np.inf):
                    g[key], parent[key] = g_new, node
                    h = float(self.norm_to_goal(kk))
                    heapq.heappush(heap, (round((g_new + h) / quantum), h, pushed, key))
                    pushed += 1
        return None, None

    def joined(self, chain: np.ndarray) -> np.ndarray:
        """The lattice path with the exact endpoints joined on, repeated knots dropped."""
        q = np.concatenate([self.start[None], self.anchor_q + chain * self.step, self.goal[None]])
        keep = np.concatenate([[True], np.any(np.abs(np.diff(q, axis=0)) > 1e-9, axis=1)])
        q = q[keep]
        q[-1] = self.goal
        return q


def path_cost(astar: LatticeAStar, q: np.ndarray) -> float:
    """The search's objective of a path: oil volume plus priced actuator-seconds."""
    return float(astar._cost(np.diff(q, axis=0)).sum())


@pytest.fixture(scope="module")
def solved(machine, planner):
    """Per case: the field, the reference (problem and optimal chain) and the planner's result."""
    out = {}
    for name, heights, q0, q1, spill, anchor in blocked_cases(machine):
        swing0 = float((q1 if anchor == "goal" else q0)[0])
        field = planner.collision_field(heights, MOUND_GRID, BasePose(), swing0)
        ref = Reference(planner, planner.collision_field(heights, MOUND_GRID, BasePose(), swing0), q0, q1,
                        spill=spill, anchor=anchor)
        chain, g = ref.search()
        result = planner.plan_phase(q0, q1, field, spill=spill, anchor=anchor)
        out[name] = dict(heights=heights, q0=q0, q1=q1, spill=spill, anchor=anchor, swing0=swing0, field=field,
                         ref=ref, chain=chain, g=g, result=result)
    return out


# ---------------------------------------------------------------------- paths


@pytest.mark.parametrize("name", CASE_NAMES)
def test_search_runs_and_finds_the_reference_optimum(planner, solved, name):
    s = solved[name]
    assert s["chain"] is not None, "the reference finds no path"
    assert s["result"].q is not None and s["result"].expansions > 0, s["result"].reason  # the lattice search ran
    ref = s["ref"]
    unshortened = LatticeAStar(planner.arm, planner.config.astar_step, time_weight=planner.config.time_weight,
                               funnel_rate=planner.config.funnel_rate, spill_margin=planner.config.spill_margin,
                               shortcut=False)
    field = planner.collision_field(s["heights"], MOUND_GRID, BasePose(), s["swing0"])
    lattice_path = unshortened.plan(s["q0"], s["q1"], field, clearance=planner.config.clearance, spill=s["spill"],
                                    anchor=s["anchor"], budget=planner.config.astar_budget,
                                    swing_pad=planner.config.swing_pad).q
    optimum = path_cost(planner.astar, ref.joined(s["chain"]))
    assert path_cost(planner.astar, lattice_path) == pytest.approx(optimum, rel=REL)
    # the shortcut never adds cost, and the final path is within the stated bound of the reference's
    final = path_cost(planner.astar, s["result"].q)
    assert final <= optimum * (1 + REL)
    c = planner.config
    ref_final = planner.astar._shortcut(ref.joined(s["chain"]), ref.field, c.clearance, s["spill"], ref.f_start,
                                        ref.f_goal)
    assert final <= COST_BOUND * path_cost(planner.astar, ref_final)
    assert s["result"].flow == pytest.approx(path_flow(planner.arm, s["result"].q))


@pytest.mark.parametrize("name", CASE_NAMES)
def test_paths_are_free_within_strokes_and_hold_the_soil(machine, planner, solved, name):
    s = solved[name]
    q, ref, c = s["result"].q, s["ref"], planner.config
    assert np.allclose(q[0], s["q0"]) and np.allclose(q[-1], s["q1"])
    # within the strokes, every knot
    assert np.all(q[:, 1:] >= machine.length_min - 1e-9) and np.all(q[:, 1:] <= machine.length_max + 1e-9)
    # against the field, at lattice resolution along every segment (what the planner guarantees: its lattice
    # nodes and the samples of its straight segments; not the inside of a single lattice move, which A* does
    # not sample), with the funnel margin computed here from the endpoints' own clearances
    samples = []
    for a, b in zip(q[:-1], q[1:]):
        n = max(int(np.ceil(np.max(np.abs(b - a) / ref.step) - 1e-9)), 1)
        samples.append(a + (np.arange(n + 1) / n)[:, None] * (b - a))
    samples = np.concatenate(samples)
    field = planner.collision_field(s["heights"], MOUND_GRID, BasePose(), s["swing0"])
    clear = field.clearance(field.swing_index(samples[:, 0]), planner.arm.pose_of(samples))
    d_s = np.max(np.abs(samples - s["q0"]) / ref.step, axis=1)
    d_g = np.max(np.abs(samples - s["q1"]) / ref.step, axis=1)
    margin = np.minimum(c.clearance, np.minimum(ref.f_start + c.funnel_rate * d_s, ref.f_goal + c.funnel_rate * d_g))
    assert np.all(clear >= margin - 1e-12), float((clear - margin).min())
    # against the machine's body boxes and bucket shell on the true heights, sampled densely in time
    qd = dense(allocate(q, machine.hydraulics.reference_velocity), 0.02)
    pts = np.concatenate([box_points(machine, qd, BasePose(), ("cabin", "boom", "stick")),
                          shell_points(machine, qd, BasePose(), np.array([-0.65, 0.0, 0.65])).reshape(len(qd), -1, 3)],
                         axis=1)
    ground = HeightMap(MOUND_GRID, s["heights"]).at(pts[..., :2])
    assert (pts[..., 2] - ground).min() >= -0.03
    if s["spill"]:
        assert np.all(machine.holds_soil(qd))


def test_the_same_search_again_gives_the_same_path(planner, solved):
    """The per-node arrays are reused from search to search: nothing of one search may leak into the next."""
    a, b = solved["mound0"], solved["approach"]
    for s in (a, b, a):
        field = planner.collision_field(s["heights"], MOUND_GRID, BasePose(), s["swing0"])
        again = planner.plan_phase(s["q0"], s["q1"], field, spill=s["spill"], anchor=s["anchor"])
        assert np.array_equal(again.q, s["result"].q) and again.expansions == s["result"].expansions


@pytest.mark.parametrize("when", ["from the start", "mid-search", "never"])
def test_the_bound_early_late_or_never_gives_the_same_optimum(planner, solved, when):
    """The swing-layer bound from the start, switched to mid-search (the default) or never (the plain norm)."""
    c = planner.config
    options = {"from the start": dict(heuristic_after=0), "mid-search": {}, "never": dict(heuristic_pad=-1)}[when]
    astar = LatticeAStar(planner.arm, c.astar_step, time_weight=c.time_weight, funnel_rate=c.funnel_rate,
                         spill_margin=c.spill_margin, shortcut=False, **options)
    for name in ("mound1", "mound2"):
        s = solved[name]
        field = planner.collision_field(s["heights"], MOUND_GRID, BasePose(), s["swing0"])
        res = astar.plan(s["q0"], s["q1"], field, clearance=c.clearance, spill=s["spill"], anchor=s["anchor"],
                         budget=c.astar_budget, swing_pad=c.swing_pad)
        assert path_cost(astar, res.q) == pytest.approx(path_cost(astar, s["ref"].joined(s["chain"])), rel=REL)


def test_the_bound_cuts_the_expansions(planner, solved):
    """What the bound is for: the mound cases need a fraction of the plain search's expansions."""
    for name in ("mound0", "mound1", "mound2"):
        s = solved[name]
        assert s["result"].expansions < 0.5 * _plain_expansions(planner, s)


def _plain_expansions(planner, s) -> int:
    c = planner.config
    plain = LatticeAStar(planner.arm, c.astar_step, time_weight=c.time_weight, funnel_rate=c.funnel_rate,
                         spill_margin=c.spill_margin, heuristic_pad=-1)
    field = planner.collision_field(s["heights"], MOUND_GRID, BasePose(), s["swing0"])
    return plain.plan(s["q0"], s["q1"], field, clearance=c.clearance, spill=s["spill"], anchor=s["anchor"],
                      budget=c.astar_budget, swing_pad=c.swing_pad).expansions


# ---------------------------------------------------------------------- the heuristic


def _space_with_bound(planner, s) -> _SearchSpace:
    """The planner's search space of a case with the swing-layer bound computed (as after the switch)."""
    ref, c = s["ref"], planner.config
    field = planner.collision_field(s["heights"], MOUND_GRID, BasePose(), s["swing0"])
    fixed = ref.goal if s["anchor"] == "goal" else ref.start
    space = _SearchSpace(planner.astar, field, fixed, ref.start, ref.goal, clearance=c.clearance, spill=s["spill"],
                         swing_pad=c.swing_pad, f_start=ref.f_start, f_goal=ref.f_goal)
    space._init_heuristic()
    space.release()
    assert space.box is not None
    return space


def overestimate_on_optimal_path(h: np.ndarray, g: np.ndarray) -> float:
    """Largest excess of ``h`` over the exact cost to go along an optimal chain (``g`` its costs from the start;
    sub-paths of an optimal path are optimal, so the cost to go of its node ``i`` is ``g[-1] - g[i]``)."""
    to_go = g[-1] - g
    return float(np.max(h - to_go * (1 + REL) - 1e-15))


def inconsistency(ref: Reference, heuristic, budget_nodes: int = 4000) -> float:
    """Largest ``h(n) - c(n, n') - h(n')`` over the edges between free nodes the reference checked, and
    ``|h(goal)|``: with consistency and ``h(goal) = 0`` the heuristic is a lower bound on every path."""
    nodes = np.array([k for k, ok in ref.valid.items() if ok][:budget_nodes])
    nxt = (nodes[:, None, :] + MOVES[None, :, :]).reshape(-1, 4)
    known = np.array([ref.valid.get(tuple(map(int, k)), False) for k in nxt])
    n_from = np.repeat(nodes, len(MOVES), axis=0)[known]
    n_to = nxt[known]
    cost = ref.move_cost(n_to - n_from)
    h_from, h_to = heuristic(n_from), heuristic(n_to)
    finite = np.isfinite(h_from)
    # a node the bound cuts off from the goal (infinite) must not reach one it does not cut off
    if np.any(~finite & np.isfinite(h_to)):
        return np.inf
    slack = h_from[finite] - cost[finite] - h_to[finite] - 1e-12 * np.abs(h_from[finite])
    return max(float(slack.max()), float(abs(heuristic(ref.k_goal[None])[0])) - 1e-15)


@pytest.mark.parametrize("name", CASE_NAMES)
def test_the_heuristic_never_overestimates(planner, solved, name):
    s = solved[name]
    space = _space_with_bound(planner, s)
    h = space.heuristic(s["chain"])
    assert np.all(np.isfinite(h))
    assert overestimate_on_optimal_path(h, s["g"]) <= 0.0
    assert inconsistency(s["ref"], space.heuristic) <= 0.0
    # and it is not the plain norm: tighter at the start (exact there in the bench's first two cases)
    plain = float(s["ref"].norm_to_goal(s["ref"].k_start))
    assert h[0] >= plain - 1e-15
    if name in ("mound0", "mound1"):
        assert h[0] == pytest.approx(s["g"][-1], rel=REL)


def test_the_checks_catch_an_overestimating_heuristic(planner, solved):
    """The two checks above fail on a heuristic 20 % too high (and on one off by a constant near the goal)."""
    s = solved["mound1"]
    space = _space_with_bound(planner, s)
    h = space.heuristic(s["chain"])
    assert overestimate_on_optimal_path(1.2 * h, s["g"]) > 0.0
    assert inconsistency(s["ref"], lambda k: 1.2 * space.heuristic(k)) > 0.0
    assert inconsistency(s["ref"], lambda k: space.heuristic(k) + 1e-4) > 0.0


# ---------------------------------------------------------------------- building blocks, exactly


def test_l1_transform_is_the_brute_force_minimum():
    rng = np.random.default_rng(2)
    up, down = np.array([1.7e-3, 1.4e-3, 1.1e-3]), np.array([1.1e-3, 0.9e-3, 0.7e-3])
    shape = (6, 5, 4)
    f = rng.uniform(0.0, 1e-2, shape)
    f[rng.random(shape) < 0.5] = np.inf
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    d = idx[None, :, :] - idx[:, None, :]  # x - c: from c to x
    brute = (np.where(d > 0, d * up, -d * down).sum(axis=-1) + f.ravel()[None, :]).min(axis=1)
    assert np.allclose(l1_transform(f, up, down).ravel(), brute, rtol=1e-12, atol=0.0)


def test_range_max_is_exact():
    rng = np.random.default_rng(4)
    rows = rng.normal(size=(5, 135))
    lo = rng.integers(0, 135, 300)
    hi = np.minimum(lo + rng.integers(0, 135, 300), 134)
    brute = np.array([[row[a:b + 1].max() for a, b in zip(lo, hi)] for row in rows])
    assert np.array_equal(_range_max(rows, lo, hi), brute)


def test_in_place_column_sampling_is_bit_for_bit_the_plain_one(planner):
    from earthcut.plugins.planning.collision import _sample_clamped_into, sample_clamped

    rng = np.random.default_rng(6)
    heights = rng.normal(size=MOUND_GRID.shape)
    x, y = rng.uniform(-9.0, 17.0, 50_000), rng.uniform(-11.0, 11.0, 50_000)
    x[:20] = MOUND_GRID.origin[0] + 0.05  # on the first and last cell centres: the clamped borders
    x[20:40] = MOUND_GRID.origin[0] + (MOUND_GRID.shape[1] - 0.5) * MOUND_GRID.cell
    expected = sample_clamped(MOUND_GRID, heights, x, y)
    assert np.array_equal(_sample_clamped_into(MOUND_GRID, heights, x.copy(), y.copy()), expected)
