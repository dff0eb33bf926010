"""The task tree: the YAML tree format, the builder, the default tree and its round trip to YAML."""

from __future__ import annotations

import math
import re
from pathlib import Path

import py_trees
import pytest
import yaml
from py_trees.common import ParallelPolicy, Status

from executive_fakes import FakeBackend, Recorder, fake_backend, fake_registry

from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.flow import ConditionGuard, MachineTimeout
from earthcut.behaviours.leaf import Unbuilt
from earthcut.executive.mission import load_mission
from earthcut.executive.registry import using
from earthcut.executive.tree import build_tree, describe, parse_tree, tree_document, tree_yaml
from earthcut.executive.tree.declared import unbuilt_leaves
from earthcut.executive.tree.render import dot_tree, text_tree
from earthcut.model.yamlfile import ConfigError, format_path, parse_yaml

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"


@pytest.fixture(autouse=True)
def registry():
    py_trees.blackboard.Blackboard.storage.clear()
    Recorder.calls.clear()
    with using(fake_registry()) as reg:
        yield reg


def parse(text: str, registry):
    return parse_tree(parse_yaml(text, "tree.yaml"), ("tree",), registry)


def build(text: str, registry, context=None):
    return build_tree(parse(text, registry), context, registry)


def fake_context(machine, **config) -> tuple[MissionContext, FakeBackend]:
    backend = fake_backend(machine, **config)
    context = MissionContext(machine=machine)
    context.bind(backend)
    return context, backend


EVERY_KIND = """
tree:
  root:
    Parallel:
      name: Top
      policy: success_on_selected
      selected: [Work]
      synchronise: false
      children:
        - Recorder: {name: Background}
        - Sequence:
            name: Work
            memory: false
            children:
              - Subtree: Checks
              - Retry:
                  num_failures: 4
                  child:
                    Timeout:
                      duration: 2.5
                      child:
                        Repeat: {num_success: 2, child: {Wait: {duration: 0.5}}}
              - ForEach: {source: /demo/items, target: /demo/item, child: Succeed}
              - OneShot: {policy: on_successful_completion, child: {Inverter: {child: Fail}}}
              - EternalGuard:
                  name: Guard
                  conditions: [EstopClear, {CheckBlackboard: {key: /demo/ok, value: true}}]
                  child: {MoveBase: {ports: {target: /demo/where}}}
              - Selector: {name: Choice, children: [Fail, Succeed]}
              - Subtree: Checks
              - Inspect: {swing_range: 60, boom_angle: 20.5, stereo_pairs: 8}
              - Survey: {passes: 2}
  subtrees:
    Checks:
      Sequence: {memory: true, children: [BackendHealthy, TargetReachable]}
"""


def test_every_node_type_builds_the_py_trees_node(registry):
    built = build(EVERY_KIND, registry)
    top = built.root
    assert isinstance(top, py_trees.composites.Parallel) and top.name == "Top"
    assert isinstance(top.policy, ParallelPolicy.SuccessOnSelected) and not top.policy.synchronise
    work = top.children[1]
    assert [c.name for c in top.policy.children] == ["Work"] and top.policy.children[0] is work
    assert isinstance(work, py_trees.composites.Sequence) and work.memory is False
    checks, retry, for_each, one_shot, guard, choice, checks_again, inspect, survey = work.children
    assert isinstance(checks, py_trees.composites.Sequence) and checks.memory
    assert checks.earthcut_subtree == "Checks" and checks_again.earthcut_subtree == "Checks"
    assert checks is not checks_again  # each reference is its own instance
    assert isinstance(retry, py_trees.decorators.Retry) and retry.num_failures == 4
    timeout = retry.decorated
    assert isinstance(timeout, MachineTimeout) and timeout.duration == 2.5
    assert isinstance(timeout.decorated, py_trees.decorators.Repeat) and timeout.decorated.num_success == 2
    assert (for_each.source_key, for_each.target_key) == ("/demo/items", "/demo/item")
    assert one_shot.policy == py_trees.common.OneShotPolicy.ON_SUCCESSFUL_COMPLETION
    assert isinstance(one_shot.decorated, py_trees.decorators.Inverter)
    assert isinstance(guard, ConditionGuard) and [c.name for c in guard.conditions] == ["EstopClear?",
                                                                                       "CheckBlackboard?"]
    assert guard.decorated.kind == "MoveBase" and guard.decorated.ports["target"] == "/demo/where"
    assert isinstance(choice, py_trees.composites.Selector) and choice.memory  # memory defaults to true
    assert inspect.config.boom_angle == pytest.approx(math.radians(20.5))
    assert survey.config.passes == 2
    assert {u.kind for u in built.unbuilt} == {"Survey"}
    assert built.required_plugins() == {"inspection", "mapping", "mpc"}  # MoveBase relocalises with the mapping plugin


def test_unbuilt_leaves_say_where_they_are_written(registry):
    built = build(EVERY_KIND, registry)
    [survey] = [u for u in built.unbuilt if u.kind == "Survey"]
    assert survey.where == "tree.yaml:32:17" and survey.issue == "a survey issue (test)"


def test_the_tree_package_exports_each_name_from_its_module_when_first_read():
    import earthcut.executive.tree as package
    from earthcut.executive.tree import _MODULE_OF

    assert sorted(_MODULE_OF) == sorted(package.__all__)
    for name, module in _MODULE_OF.items():
        assert getattr(package, name).__module__ == f"earthcut.executive.tree.{module}"
    with pytest.raises(AttributeError):
        package.no_such_name  # noqa: B018


def test_the_unbuilt_leaves_are_found_without_building_the_tree(registry):
    """``earthcut validate`` counts them from the parsed tree: the same list, in the same order, as a build gives."""
    spec = parse(EVERY_KIND, registry)
    found = unbuilt_leaves(spec)
    assert [(u.kind, u.where) for u in found] == [("Survey", "tree.yaml:32:17")]
    assert found == build_tree(spec, None, registry).unbuilt


def test_an_unbuilt_leaf_fails_on_its_first_tick_and_says_why(registry):
    built = build("tree:\n  root: {Survey: {passes: 1}}\n", registry)
    leaf = built.root
    assert isinstance(leaf, Unbuilt)
    leaf.tick_once()
    assert leaf.status == Status.FAILURE
    assert leaf.feedback_message == "not built yet: Survey (issue: a survey issue (test))"


def test_timeout_counts_machine_time(registry, machine):
    context, backend = fake_context(machine)
    built = build("tree:\n  root: {Timeout: {duration: 1.0, child: {Recorder: {name: Slow}}}}\n", registry, context)
    root = built.root
    statuses = []
    for _ in range(11):
        backend.advance(0.1)
        root.tick_once()
        statuses.append(root.status)
    assert statuses[:10] == [Status.RUNNING] * 10  # started at 0.1 s, so it may run until 1.1 s
    assert statuses[10] == Status.FAILURE
    assert root.feedback_message == "timed out after 1 s of machine time"
    assert Recorder.terminated() == ["Slow"]


def test_a_failing_guard_condition_stops_the_guarded_child(registry, machine):
    context, _ = fake_context(machine)
    text = ("tree:\n  root:\n    EternalGuard:\n      conditions: [{CheckBlackboard: {key: /demo/ok}}]\n"
            "      child: {Recorder: {name: Digging}}\n")
    root = build(text, registry, context).root
    py_trees.blackboard.Blackboard.set("/demo/ok", True)
    root.tick_once()
    root.tick_once()
    assert root.status == Status.RUNNING and root.decorated.status == Status.RUNNING
    py_trees.blackboard.Blackboard.set("/demo/ok", False)
    root.tick_once()
    assert root.status == Status.FAILURE
    assert Recorder.terminated() == ["Digging"]
    assert root.feedback_message.startswith("guard failed: CheckBlackboard?")


def test_the_dig_cycle_choice_holds_within_a_cycle_and_is_made_again_every_cycle(registry):
    """The default tree's DigCycle (Selector with memory) with stand-in leaves."""
    text = """
tree:
  root:
    Retry:
      num_failures: 10
      child:
        Sequence:
          children:
            - Selector:
                name: DigCycle
                children:
                  - Sequence:
                      children:
                        - CheckBlackboard: {name: "Near?", key: /demo/near}
                        - Recorder: {name: TipGrade, ticks: 2}
                  - Recorder: {name: NormalDig, ticks: 3}
            - Fail: {name: "NotYet?"}
"""
    root = build(text, registry).root
    board = py_trees.blackboard.Blackboard
    board.set("/demo/near", False)
    root.tick_once()
    board.set("/demo/near", True)  # soil still moving: the cycle under way keeps digging normally
    root.tick_once()
    root.tick_once()  # NormalDig done; NotYet? fails; Retry starts a new cycle
    root.tick_once()  # new cycle: now within the threshold -> tip grading
    board.set("/demo/near", False)  # e.g. a micro-landslip
    root.tick_once()
    root.tick_once()  # TipGrade done; next cycle goes back to normal digging
    starts = [name for what, name, _ in Recorder.calls if what == "initialise"]
    assert starts == ["NormalDig", "TipGrade", "NormalDig"]


# ----------------------------------------------------------------------------- default tree


def test_slope45_default_tree_is_the_whole_task(registry):
    mission = load_mission(MISSIONS / "slope45.yaml")
    built = build_tree(mission.tree, mission.context(), registry=registry)
    text = text_tree(built.root)
    for expected in ["Preflight", "SafetyGuard", "ForEachBaseLocation", "MoveBase", "RedigUntilInspectionPasses",
                     "(Retry, num_failures=max_inspections (3))", "DigUntilWithinTolerance", "(Retry, num_failures=max_dig_cycles (80))", "DigCycle",
                     "(Selector, memory=True)", "TipGrading", "WithinTipGradingThreshold?", "TipGrade", "NormalDig",
                     "PlanCycle  (profile=tip_grading)", "PlanCycle  (profile=normal_digging)", "Approach", "Cut",
                     "Lift", "Convey", "Dump", "WithinTolerance?", "Inspect", "InspectionPassed?",
                     "Report", "UpdateLandscape", "EstimateState", "MapCoversRoi"]:
        assert expected in text, expected
    names = [n.name for n in built.root.iterate()]
    # inspection after digging, and a failed inspection re-enters digging: both under the inspection Retry
    retry = next(n for n in built.root.iterate() if n.name == "RedigUntilInspectionPasses")
    inner = [n.name for n in retry.iterate()]
    assert inner.index("DigUntilWithinTolerance") < inner.index("Inspect") < inner.index("InspectionPassed?")
    assert names.count("MoveBase") == 2  # the round of base locations, and the revisit of those out of tolerance
    revisit = next(n for n in built.root.iterate() if n.name == "RevisitBaseLocations")
    again = [n.name for n in revisit.iterate()]
    selector = next(n for n in revisit.iterate() if n.name == "RevisitIfNeeded")
    assert [c.name for c in selector.children[0].children] == ["FinishedEarlier?", "WithinTolerance?"]
    assert "Inspect" in again and "DigUntilWithinTolerance" in again and "MoveBase" in again
    # a base location whose work fails is recorded and passed over, in both rounds; the mission fails at the end
    assert names.count("BaseLocationUnfinished") == 2
    rounds = next(n for n in built.root.iterate() if n.name == "BaseLocations")
    assert [c.name for c in rounds.children] == ["ForEachBaseLocation", "RevisitRoundsDone",
                                                 "AllBaseLocationsFinished?"]
    # the revisit round is repeated while a share finished before is out of tolerance again (bounded), and the
    # rounds' end, however it comes, goes on to the check of every base location
    done = rounds.children[1]
    assert isinstance(done, py_trees.decorators.FailureIsSuccess)
    repeat = done.decorated
    assert isinstance(repeat, py_trees.decorators.Retry) and repeat.num_failures == 2
    assert [c.name for c in repeat.decorated.children] == ["RevisitBaseLocations", "RecheckBaseLocations"]
    recheck = repeat.decorated.children[1].decorated
    assert [c.name for c in recheck.children] == ["NotFinishedEarlier", "WithinTolerance?"]
    assert isinstance(recheck.children[0], py_trees.decorators.Inverter)


@pytest.mark.parametrize("remove", ["settings", "plugin"])
def test_without_inspection_the_default_tree_has_no_inspection_steps(registry, tmp_path, remove):
    text = (MISSIONS / "quick.yaml").read_text().replace("machine: hx300", f"machine: {MISSIONS}/machines/hx300.yaml")
    if remove == "settings":
        text = re.sub(r"\ninspection:\n(  .*\n)+", "\n", text)
    else:
        text = text.replace("  inspection: mvs_two_step\n", "  inspection: none\n")
    path = tmp_path / "quick.yaml"
    path.write_text(text)
    built = build_tree((m := load_mission(path)).tree, m.context(), registry=registry)
    names = {n.name for n in built.root.iterate()}
    assert "Inspect" not in names and "RedigUntilInspectionPasses" not in names
    assert {"NormalDig", "TipGrade", "MoveBase"} <= names


def test_ascii_and_dot_formats(registry):
    built = build_tree((m := load_mission(MISSIONS / "slope45.yaml")).tree, m.context(), registry=registry)
    assert text_tree(built.root, "ascii").isascii()
    dot = dot_tree(built.root)
    assert dot.startswith("digraph") and "NormalDig" in dot


# ----------------------------------------------------------------------------- round trip


@pytest.mark.parametrize("mission", ["slope45.yaml", "quick.yaml"])
def test_default_tree_to_yaml_and_back_is_the_same_tree(registry, mission):
    built = build_tree((m := load_mission(MISSIONS / mission)).tree, m.context(), registry=registry)
    text = tree_yaml(built.root)
    again = build(text, registry, m.context())
    assert describe(again.root) == describe(built.root)
    assert tree_yaml(again.root) == text
    assert "Subtree: DigCycle" in text and "Subtree: Preflight" in text
    # what the mission sets is not copied in: the written tree follows later edits of the mission
    assert "num_failures: max_dig_cycles" in text and "num_failures: max_inspections" in text
    assert "tolerance:" not in text and "swing_range" not in text


def test_a_retry_count_named_after_a_mission_limit_follows_the_mission(registry):
    text = """
tree:
  root:
    Retry:
      num_failures: max_dig_cycles
      child: Fail
"""
    context = MissionContext(limits={"max_dig_cycles": 7, "max_inspections": 2})
    retry = build(text, registry, context).root
    assert retry.num_failures == 7
    assert "num_failures: max_dig_cycles" in tree_yaml(retry)
    with pytest.raises(KeyError, match="max_dig_cycles"):
        build(text, registry)  # no mission: the name cannot be resolved
    with pytest.raises(ConfigError, match="max_dig_cycle"):
        build(text.replace("max_dig_cycles", "max_dig_cycle"), registry)


def test_round_trip_of_every_node_type(registry):
    built = build(EVERY_KIND, registry)
    again = build(tree_yaml(built.root), registry)
    first, second = describe(built.root), describe(again.root)
    assert first == second
    inspect = first["children"][1]["children"][-2]
    given = {key: inspect["params"][key] for key in ("swing_range", "boom_angle", "stereo_pairs")}
    assert given == {"swing_range": 60, "boom_angle": 20.5, "stereo_pairs": 8}  # degrees again
    assert inspect["params"]["prior_rotation_sigma"] == pytest.approx(0.5)  # a default, in degrees too


def test_describe_compares_node_by_node(registry):
    """The comparison used by the round trip sees a changed parameter, name or type."""
    base = describe(build(EVERY_KIND, registry).root)
    for old, new in [("num_failures: 4", "num_failures: 5"), ("name: Guard", "name: Guarded"),
                     ("memory: false", "memory: true"), ("Inverter", "PassThrough"),
                     ("boom_angle: 20.5", "boom_angle: 21")]:
        assert describe(build(EVERY_KIND.replace(old, new), registry).root) != base, old


def test_a_mission_with_the_printed_tree_runs_the_same_tree(registry, tmp_path):
    default = load_mission(MISSIONS / "slope45.yaml")
    built = build_tree(default.tree, default.context(), registry=registry)
    text = (MISSIONS / "slope45.yaml").read_text() + tree_yaml(built.root)
    (tmp_path / "machines").mkdir()
    (tmp_path / "machines" / "hx300.yaml").write_text((MISSIONS / "machines" / "hx300.yaml").read_text())
    path = tmp_path / "slope45_tree.yaml"
    path.write_text(text)
    written = load_mission(path)
    assert not written.tree_is_default
    assert describe(build_tree(written.tree, written.context(), registry=registry).root) == describe(built.root)


def test_tree_document_writes_each_subtree_once(registry):
    document = tree_document(build(EVERY_KIND, registry).root)
    assert list(document["subtrees"]) == ["Checks"]
    assert yaml.safe_dump(document).count("Subtree: Checks") == 2


# ----------------------------------------------------------------------------- located errors


@pytest.mark.parametrize("text, where, message", [
    ("tree:\n  root: {Sequense: {children: [Succeed]}}\n", (2, 10, "tree.root.Sequense"), "did you mean 'Sequence'?"),
    ("tree:\n  root:\n    Sequence:\n      children: [Succeed, Wiat]\n", (4, 27, "tree.root.Sequence.children[1]"),
     "did you mean 'Wait'?"),
    ("tree:\n  root: {Wait: {duration: -1}}\n", (2, 27, "tree.root.Wait.duration"), "greater than or equal to 0"),
    ("tree:\n  root: {Retry: {child: Succeed}}\n", (2, 17, "tree.root.Retry.num_failures"), "required field"),
    ("tree:\n  root: {Subtree: Nope}\n", (2, 19, "tree.root.Subtree"), "no subtrees are defined"),
    ("tree:\n  root: Sequence\n", (2, 9, "tree.root"), "Sequence needs its attributes"),
    ("tree:\n  root: {Sequence: {children: []}}\n", (2, 31, "tree.root.Sequence.children"), "at least 1 item"),
    ("tree:\n  root: {Parallel: {policy: success_on_selected, children: [Succeed]}}\n",
     (2, 20, "tree.root.Parallel"), "needs 'selected'"),
    ("tree:\n  root: {MoveBase: {ports: {target: mission/base}}}\n", (2, 37, "tree.root.MoveBase.ports.target"),
     "absolute blackboard key"),
    ("tree:\n  root: Succeed\n  subtrees:\n    Wait: {Sequence: {children: [Succeed]}}\n",
     (4, 5, "tree.subtrees.Wait"), "already a node type"),
    ("tree:\n  root: [Succeed]\n", (2, 9, "tree.root"), "a node must be"),
])
def test_tree_mistakes_are_located(registry, text, where, message):
    with pytest.raises(ConfigError) as caught:
        parse(text, registry)
    located = [(m.line, m.column, format_path(m.path)) for m in caught.value.messages]
    assert any(loc[:2] == where[:2] and loc[2] == where[2] for loc in located), (located, caught.value)
    assert any(message in m.message for m in caught.value.messages), caught.value

