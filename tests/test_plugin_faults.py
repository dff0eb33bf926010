"""A plugin that raises or answers with garbage: the leaf fails naming the plugin, never a traceback.

Each leaf that calls a plugin is ticked in a tree written inline, against the scripted
world of ``tests/task_world.py`` (the kinematic backend, scripted mapper, planner and
MPC), with one plugin replaced by a broken one. The trees are ticked here directly, so
an exception escaping ``tick()`` would fail the test where it happens. Asserted: the
leaf's status, its feedback (the code, the plugin's family and name, the message), the
record the leaf keeps for the report, and — where the leaf moves the arm — that the last
command the backend got is neutral and no garbage command ever reached it. The last test
runs a mission end to end (``earthcut run``) with a raising plugin.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from executive_fakes import FakeBackend, FakeMapper, fake_registry
from task_world import KinematicBackend, ScriptedInspection, ScriptedMapper, ScriptedPlanner, SoilLevel, TrackingMpc

from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.errors import TaskError
from earthcut.behaviours.leaf import Leaf
from earthcut.behaviours.plugin_gate import PluginFault, check_cycle_plan, guarded
from earthcut.executive.cli import main
from earthcut.executive.mission import load_mission
from earthcut.executive.mission.runtime import seed_blackboard
from earthcut.executive.registry import default_registry, using
from earthcut.executive.tree import build_tree, parse_tree
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.trajectory import Trajectory
from earthcut.model.yamlfile import parse_yaml
from earthcut.plugins.mapping.results import ErrorStats, UpdateStats
from earthcut.plugins.mpc.result import LocalTrajectory, MpcError, MpcResult
from earthcut.plugins.planning.results import CyclePlan, Outcome, ProfileKind

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "missions" / "quick.yaml"
GRID = GridSpec((-6.0, -7.0), 0.5, (28, 36))  # the scripted world's map


# ---------------------------------------------------------------------- broken plugins


class ExplodingMpc(TrackingMpc):
    """Raises in track(): a solver that blew up."""

    name = "exploding_mpc"

    def track(self, state, reference, t_ref):
        raise RuntimeError("solver exploded")


class NanMpc(TrackingMpc):
    """An 'ok' tick whose command is NaN (or of the wrong shape)."""

    name = "nan_mpc"

    def __init__(self, machine, command):
        super().__init__(machine)
        self.command = np.asarray(command, dtype=float)

    def track(self, state, reference, t_ref):
        times = state.time + np.array([0.0, 0.1])
        trajectory = LocalTrajectory(times, np.stack([state.q, state.q]), np.zeros((1, 4)))
        return MpcResult(True, MpcError.NONE, "", trajectory, self.command.copy(), 0.2)


class ResetRaisesMpc(TrackingMpc):
    name = "reset_raises"

    def reset(self) -> None:
        raise ValueError("warm start corrupt")


class RaisingPlanner(ScriptedPlanner):
    name = "broken_planner"

    def plan_cycle(self, *args, **kwargs):
        raise IndexError("index -9223372036854744128 is out of bounds for axis 0 with size 39600")


class NanPlanner(ScriptedPlanner):
    """An OK plan whose cut has a NaN knot."""

    name = "nan_planner"

    def plan_cycle(self, *args, **kwargs):
        plan = super().plan_cycle(*args, **kwargs)
        cut = plan.phases[1]
        q = cut.q.copy()
        q[-1, 2] = np.nan
        return CyclePlan(plan.outcome, plan.message, kind=plan.kind,
                         phases=(plan.phases[0], Trajectory(cut.t, q, cut.label), *plan.phases[2:]),
                         expected_volume=plan.expected_volume)


class RaisingMapper(ScriptedMapper):
    name = "broken_map"

    def update(self, scans, swept_q=None, time=None, base=None):
        raise MemoryError("cell buffer exhausted")

    def error_against(self, target, roi, tolerance):
        raise ValueError("ROI polygon is degenerate")


class NanCoverageMapper(ScriptedMapper):
    name = "nan_coverage"

    def coverage(self, roi, max_variance=None) -> float:
        return float("nan")


class RaisingInspection(ScriptedInspection):
    name = "broken_mvs"

    def reconstruct(self, capture):
        raise np.linalg.LinAlgError("Schur complement is singular")


# ---------------------------------------------------------------------- the harness


@pytest.fixture(scope="module")
def mission():
    return load_mission(QUICK)


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def world(machine):
    soil = SoilLevel(0.5)
    return soil, KinematicBackend(machine, soil, machine.mid_stroke())


def plugins_for(machine, soil, backend, **replace):
    plugins = {"mapping": ScriptedMapper(machine, soil, GRID), "planning": ScriptedPlanner(machine, soil, backend),
               "mpc": TrackingMpc(machine), "inspection": ScriptedInspection(machine, soil)}
    plugins.update(replace)
    return plugins


def tree(text: str, mission, backend, plugins) -> tuple[py_trees.behaviour.Behaviour, MissionContext]:
    """The tree of ``text`` (a ``tree:`` section) bound to the backend and plugins, the mission's data seeded."""
    registry = default_registry()
    context = mission.context()
    root = build_tree(parse_tree(parse_yaml(text, "tree.yaml"), ("tree",), registry), context, registry).root
    context.bind(backend, plugins)
    seed_blackboard(mission)
    py_trees.blackboard.Blackboard.set(keys.BASE_LOCATION, mission.base_poses()[0])
    py_trees.blackboard.Blackboard.set(keys.ELEVATION_MAP, HeightMap(GRID, np.zeros(GRID.shape),
                                                                     np.full(GRID.shape, 1e-4)))
    root.setup_with_descendants()
    return root, context


def tick(root, backend, seconds: float) -> int:
    """Tick at 10 Hz of machine time until the root finishes; an exception out of tick() fails the test here."""
    for ticks in range(1, int(seconds * 10) + 1):
        backend.advance(0.1)
        root.tick_once()
        if root.status != Status.RUNNING:
            return ticks
    return int(seconds * 10)


def node(root, name: str):
    return next(n for n in root.iterate() if n.name == name)


def assert_neutral_and_no_garbage_sent(backend: KinematicBackend) -> None:
    """The last command is a stop, and every command the backend ever got was four finite velocities."""
    assert backend.commands, "the leaf never commanded the machine"
    assert np.array_equal(backend.commands[-1].velocities, np.zeros(4))
    assert all(np.shape(c.velocities) == (4,) and np.all(np.isfinite(c.velocities)) for c in backend.commands)


PHASE = "tree:\n  root:\n    Sequence:\n      name: Cycle\n      children: [Approach]\n"


def phase_tree(machine, mission, mpc):
    soil, backend = world(machine)
    plugins = plugins_for(machine, soil, backend, mpc=mpc)
    root, context = tree(PHASE, mission, backend, plugins)
    plan = plugins["planning"].plan_cycle(None, None, None, 0.0, machine.mid_stroke(), None,
                                          kind=ProfileKind.NORMAL)
    py_trees.blackboard.Blackboard.set(keys.CYCLE_PLAN, plan)
    context.log.begin_cycle("normal_digging", 0.0)
    return root, context, backend


# ---------------------------------------------------------------------- the MPC in a phase


def test_an_mpc_that_raises_fails_the_phase_with_its_name_and_leaves_the_machine_stopped(machine, mission):
    root, context, backend = phase_tree(machine, mission, ExplodingMpc(machine))
    tick(root, backend, 2.0)
    approach = node(root, "Approach")
    assert approach.status == Status.FAILURE and root.status == Status.FAILURE
    assert approach.feedback_message == ("[750 PLUGIN_RAISED] approach: mpc plugin 'exploding_mpc' raised "
                                         "RuntimeError in track(): solver exploded")
    record = context.log.cycles[-1].phases[-1]
    assert record.status == "failure" and record.code == TaskError.PLUGIN_RAISED
    assert "mpc plugin 'exploding_mpc'" in record.reason and "solver exploded" in record.reason
    assert_neutral_and_no_garbage_sent(backend)


@pytest.mark.parametrize("command, problem", [
    ([0.1, np.nan, 0.0, 0.0], "the command: 1 non-finite value(s) of 4 (nan)"),
    ([0.1, 0.0, np.inf, 0.0], "the command: 1 non-finite value(s) of 4 (inf)"),
    ([0.1, 0.0, 0.0], "the command: shape (3,), not (4,)"),
])
def test_an_mpc_command_that_is_garbage_never_reaches_the_valves(machine, mission, command, problem):
    root, context, backend = phase_tree(machine, mission, NanMpc(machine, command))
    tick(root, backend, 2.0)
    approach = node(root, "Approach")
    assert approach.status == Status.FAILURE
    assert approach.feedback_message == (f"[751 PLUGIN_GARBAGE] approach: mpc plugin 'nan_mpc' returned garbage "
                                         f"from track(): {problem}")
    assert context.log.cycles[-1].phases[-1].code == TaskError.PLUGIN_GARBAGE
    assert_neutral_and_no_garbage_sent(backend)


def test_an_mpc_whose_reset_raises_stops_the_phase_on_its_first_tick(machine, mission):
    root, _, backend = phase_tree(machine, mission, ResetRaisesMpc(machine))
    assert tick(root, backend, 2.0) == 1
    approach = node(root, "Approach")
    assert approach.status == Status.FAILURE
    assert approach.feedback_message.startswith("[750 PLUGIN_RAISED] approach: mpc plugin 'reset_raises' raised "
                                                "ValueError in reset(): warm start corrupt")
    assert_neutral_and_no_garbage_sent(backend)


# ---------------------------------------------------------------------- the planner


PLAN = ("tree:\n  root:\n    Sequence:\n      name: Cycle\n      children:\n"
        "        - PlanCycle: {profile: normal_digging, planning_time: 0.5}\n")


@pytest.mark.parametrize("broken, code, text", [
    (RaisingPlanner, "750 PLUGIN_RAISED",
     "planning plugin 'broken_planner' raised IndexError in plan_cycle(): index -9223372036854744128 is out of bounds"),
    (NanPlanner, "751 PLUGIN_GARBAGE",
     "planning plugin 'nan_planner' returned garbage from plan_cycle(): phase cut's knots: 1 non-finite value(s) "
     "of 8 (nan)"),
])
def test_a_planner_that_raises_or_plans_garbage_fails_plan_cycle_naming_it(machine, mission, broken, code, text):
    soil, backend = world(machine)
    plugins = plugins_for(machine, soil, backend, planning=broken(machine, soil, backend))
    root, context = tree(PLAN, mission, backend, plugins)
    tick(root, backend, 3.0)
    leaf = node(root, "PlanCycle")
    assert leaf.status == Status.FAILURE
    assert leaf.feedback_message.startswith(f"[{code}] {text}"), leaf.feedback_message
    cycle = context.log.cycles[-1]
    assert cycle.status == "failure" and cycle.outcome == code.split()[1] and cycle.message.startswith(text)
    assert py_trees.blackboard.Blackboard.storage.get(keys.CYCLE_PLAN) is None  # nothing for the phases to track
    assert all(np.array_equal(c.velocities, np.zeros(4)) for c in backend.commands)  # the arm held while planning


# ---------------------------------------------------------------------- the mapping plugin


def test_a_mapper_that_raises_in_update_fails_update_landscape(machine, mission):
    soil, backend = world(machine)
    root, _ = tree("tree:\n  root: UpdateLandscape\n", mission, backend,
                   plugins_for(machine, soil, backend, mapping=RaisingMapper(machine, soil, GRID)))
    assert tick(root, backend, 1.0) == 1
    assert root.status == Status.FAILURE
    assert root.feedback_message == ("[750 PLUGIN_RAISED] mapping plugin 'broken_map' raised MemoryError in "
                                     "update(): cell buffer exhausted")


def test_a_map_check_whose_plugin_raises_fails_with_the_reason(machine, mission):
    soil, backend = world(machine)
    root, _ = tree("tree:\n  root: WithinTolerance\n", mission, backend,
                   plugins_for(machine, soil, backend, mapping=RaisingMapper(machine, soil, GRID)))
    tick(root, backend, 1.0)
    assert root.status == Status.FAILURE
    assert root.feedback_message == ("[750 PLUGIN_RAISED] mapping plugin 'broken_map' raised ValueError in "
                                     "error_against(): ROI polygon is degenerate")


def test_a_nan_coverage_fails_map_covers_roi_instead_of_waiting_for_ever(machine, mission):
    """NaN >= 0.95 is False: unchecked, the leaf would wait out its 45 s and blame the LiDARs."""
    soil, backend = world(machine)
    root, _ = tree("tree:\n  root: MapCoversRoi\n", mission, backend,
                   plugins_for(machine, soil, backend, mapping=NanCoverageMapper(machine, soil, GRID)))
    assert tick(root, backend, 60.0) == 1
    assert root.status == Status.FAILURE
    assert root.feedback_message == ("[751 PLUGIN_GARBAGE] mapping plugin 'nan_coverage' returned garbage from "
                                     "coverage(): the coverage nan is not a finite number in [0, 1]")


# ---------------------------------------------------------------------- the inspection plugin


def test_an_inspection_plugin_that_raises_fails_the_inspection_naming_it(machine, mission):
    soil, backend = world(machine)
    soil.excess = 0.0
    inspection = RaisingInspection(machine, soil)
    root, context = tree("tree:\n  root:\n    Inspect: {swing_range: 20, stereo_pairs: 3, compute_time: 1.0}\n",
                         mission, backend, plugins_for(machine, soil, backend, inspection=inspection))
    tick(root, backend, 120.0)
    assert root.status == Status.FAILURE
    text = ("inspection plugin 'broken_mvs' raised LinAlgError in reconstruct(): Schur complement is singular")
    assert root.feedback_message == f"[741 RECONSTRUCTION_FAILED] {text}"
    record = context.log.inspections[-1]
    assert record.status == "failure" and record.code == 741 and record.reason == text and record.pairs == 3
    assert_neutral_and_no_garbage_sent(backend)


# ---------------------------------------------------------------------- the gate itself


class CallsUnguarded(Leaf):
    """A leaf that calls its plugin through the gate but does not catch the fault (a future leaf's mistake)."""

    requires = ("mapping",)
    stopped: list[str] = []

    def update(self) -> Status:
        self.call_plugin("mapping", "coverage", np.zeros((3, 2)))
        return Status.SUCCESS

    def on_plugin_fault(self, fault: PluginFault) -> None:
        CallsUnguarded.stopped.append(fault.code.name)


def test_a_fault_a_leaf_lets_through_still_ends_as_failure_at_tick(machine):
    soil, backend = world(machine)
    context = MissionContext(machine=machine)
    context.bind(backend, {"mapping": NanCoverageMapper(machine, soil, GRID)})
    leaf = CallsUnguarded(context=context)
    leaf.tick_once()
    assert leaf.status == Status.FAILURE and CallsUnguarded.stopped == ["PLUGIN_GARBAGE"]
    assert leaf.feedback_message.startswith("[751 PLUGIN_GARBAGE] mapping plugin 'nan_coverage' returned garbage")


def test_the_gate_passes_good_answers_and_the_callers_own_exceptions_through(machine):
    soil, backend = world(machine)
    mapper = ScriptedMapper(machine, soil, GRID)
    assert guarded(mapper, "mapping", "coverage")(None) == 1.0
    stats = guarded(mapper, "mapping", "update")([], time=1.0)
    assert isinstance(stats, UpdateStats)

    class NoFuse(ScriptedMapper):
        def fuse(self, measurement):
            raise NotImplementedError("this mapper cannot fuse")

    with pytest.raises(NotImplementedError):
        guarded(NoFuse(machine, soil, GRID), "mapping", "fuse", passthrough=(NotImplementedError,))(None)
    with pytest.raises(PluginFault, match="raised NotImplementedError in fuse"):
        guarded(NoFuse(machine, soil, GRID), "mapping", "fuse")(None)


def test_plans_of_the_wrong_shape_are_garbage(machine):
    soil, backend = world(machine)
    good = ScriptedPlanner(machine, soil, backend).plan_cycle(None, None, None, 0.0, machine.mid_stroke(), None,
                                                              kind=ProfileKind.NORMAL)
    assert check_cycle_plan(good) is None
    assert check_cycle_plan(CyclePlan(Outcome.OK, "three phases", phases=good.phases[:3])) == \
        "3 phase trajectories, not 5"
    assert check_cycle_plan(CyclePlan(42, "what")) == "unknown outcome 42"
    assert check_cycle_plan({"outcome": 0}) == "a dict, not a CyclePlan"
    assert check_cycle_plan(CyclePlan(Outcome.NOTHING_TO_DIG, "fine")) is None  # a failure needs no phases


def test_error_statistics_with_nan_figures_over_seen_cells_are_garbage(machine):
    soil, _ = world(machine)

    class NanStats(ScriptedMapper):
        name = "nan_stats"

        def error_against(self, target, roi, tolerance):
            return ErrorStats(0.1, 0.1, 0.1, 0.1, 0.1, 0.0, float("nan"), 1.0, 10, (0.1, 0.1))

    with pytest.raises(PluginFault, match=r"returned garbage from error_against\(\): the fraction within nan is not"):
        guarded(NanStats(machine, soil, GRID), "mapping", "error_against")(None, None, 0.1)
    empty = ErrorStats(*(float("nan"),) * 6, 0.0, 0.0, 0, (0.1, 0.1))  # nothing seen: NaN figures are honest
    assert guarded(type("Empty", (), {"error_against": lambda self, *a: empty})(), "mapping",
                   "error_against")(None, None, 0.1) is empty


# ---------------------------------------------------------------------- a whole run


class ExplodingMapper(FakeMapper):
    """The run test's mapper: a map that answers queries, and an update that raises."""

    name = "kalman_grid"

    def update(self, scans, swept_q=None, time=None, base=None):
        raise RuntimeError("Kalman gain matrix is not positive definite")

    def estimate(self) -> HeightMap:
        return HeightMap(GRID, np.zeros(GRID.shape), np.full(GRID.shape, 1e-4))

    def error_against(self, target, roi, tolerance) -> ErrorStats:
        nan = float("nan")
        return ErrorStats(nan, nan, nan, nan, nan, nan, 0.0, 0.0, 0, (0.1, 0.1))


def test_a_mission_whose_plugin_raises_ends_with_exit_1_a_report_and_no_traceback(capsys, tmp_path):
    text = QUICK.read_text().replace("backend: {kind: sim}", "backend: {kind: fake}")
    assert "backend: {kind: fake}" in text
    mission_file = tmp_path / "mission.yaml"
    mission_file.write_text(text + "\ntree:\n  root:\n    Sequence:\n      name: Job\n"
                                   "      children: [BackendHealthy, UpdateLandscape]\n")
    registry = fake_registry()
    registry.add("mapping", "kalman_grid", ExplodingMapper)
    FakeBackend.instances.clear()
    out = tmp_path / "run"
    with using(registry):
        rc = main(["run", str(mission_file), "--out", str(out)])
    _, err = capsys.readouterr()
    assert rc == 1
    assert "Traceback" not in err
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "stopped" and report["error"] is None
    what = "mapping plugin 'kalman_grid' raised RuntimeError in update(): Kalman gain matrix is not positive definite"
    why = f"[750 PLUGIN_RAISED] {what}"
    # a stopping fault of the mission, with its code, the plugin and the leaf named
    assert report["reason"] == f"fault 750 from mapping:kalman_grid: UpdateLandscape: {what}"
    assert [(f["code"], f["source"], f["severity"]) for f in report["faults"]] == [(750, "mapping:kalman_grid",
                                                                                     "STOP")]
    assert report["faults"][0]["neutral_after_ms"] == 0.0  # stopped in the tick it came in
    assert report["stopped_at"] == {"node": "Job/UpdateLandscape", "status": "FAILURE", "feedback": why}
    assert any(h["node"] == "Job/UpdateLandscape" and h["new"] == "FAILURE" and h["feedback"] == why
               for h in report["history"])
    assert FakeBackend.instances[0].calls[-1] == "stop"  # the backend was stopped (valves neutral)


class PlannerOutOfMemory:
    """The real planner, except that planning a cycle raises (as an out-of-memory lattice would)."""

    @staticmethod
    def make():
        from earthcut.plugins.planning.planner import ExcavationPlanner

        class Raising(ExcavationPlanner):
            def plan_cycle(self, *args, **kwargs):
                raise MemoryError("the A* lattice ran out of memory")

        return Raising


@pytest.mark.slow
def test_a_planner_that_raises_on_the_simulated_quick_mission_stops_the_machine_with_its_code(tmp_path, capsys):
    """The real quick mission on the simulator with the real plugins but a planner that raises: the first
    cycle's plan stops the mission (not 20 retries), valves neutral within the tick, exit 1, no traceback."""
    from earthcut.executive.registry import Registry

    registry = Registry()  # the installed entry points, the planner replaced
    registry.add("planning", "dfs_astar", PlannerOutOfMemory.make())
    out = tmp_path / "run"
    with using(registry):
        rc = main(["run", str(QUICK), "--out", str(out), "--no-log"])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "stopped" and report["error"] is None
    assert report["reason"].startswith("fault 750 from planning:dfs_astar: PlanCycle: planning plugin 'dfs_astar' "
                                       "raised MemoryError in plan_cycle(): the A* lattice ran out of memory")
    planner_faults = [f for f in report["faults"] if f["code"] == 750]
    assert len(planner_faults) == 1 and 0.0 <= planner_faults[0]["neutral_after_ms"] <= 100.0
    assert report["cycles"]["count"] <= 2  # one cycle tried (one record per profile asked), none retried
    assert (out / "grids.npz").is_file() and (out / "elevation.png").is_file()  # the run folder is complete
