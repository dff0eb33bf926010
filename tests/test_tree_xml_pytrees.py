"""XML trees built by py_trees' own parser (``py_trees.parsers.behaviour_tree_xml``) with earthcut's node registry.

Every shipped mission's default tree, exported as XML and parsed back by py_trees' parser through
:mod:`earthcut.executive.tree.xml_pytrees`, is the tree earthcut's builder makes from YAML node by node;
a hand-written BehaviorTree.CPP tree builds the same through either; and a mission whose tree is that XML
file runs in simulation to the same report as its default tree.
"""

from __future__ import annotations

import json
from pathlib import Path

import py_trees
import pytest
from py_trees.common import ParallelPolicy

from shipped_missions import shipped_missions

from earthcut.behaviours.flow import ConditionGuard, MachineTimeout
from earthcut.behaviours.leaf import Leaf
from earthcut.executive.mission import load_mission
from earthcut.executive.registry import default_registry
from earthcut.executive.tree import build_tree, describe, tree_yaml
from earthcut.executive.tree.nodes import NODE_TYPES, node_type_of
from earthcut.executive.tree.xml_names import TYPE_OF_TAG
from earthcut.executive.tree.xml_pytrees import build_xml_text, build_xml_tree, global_key, node_registry
from earthcut.executive.tree.xml_read import parse_xml_tree
from earthcut.executive.tree.xml_write import tree_xml
from earthcut.model.yamlfile import ConfigError

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
SHIPPED = shipped_missions()


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.storage.clear()
    yield


def wired(leaf: Leaf) -> dict[str, tuple[str, str]]:
    """Each port of a built leaf -> (access, the blackboard key its py_trees client is wired to)."""
    client = leaf.blackboard_client
    out = {}
    for port in leaf.port_names():
        name = client.absolute_name(port)
        access = "read" if name in client.read else "write" if name in client.write else "?"
        out[port] = (access, client.remappings.get(name, name))
    return out


def assert_same(a, b, a_context, b_context, path: str = "root") -> None:
    """``a`` (py_trees' parser) and ``b`` (earthcut's builder) are the same tree, node by node."""
    where = f"{path} ({b.name})"
    assert type(a) is type(b), where
    assert a.name == b.name, where
    assert getattr(a, "earthcut_subtree", None) == getattr(b, "earthcut_subtree", None), where
    if isinstance(b, Leaf):
        assert a.kind == b.kind, where
        assert a.config == b.config, where  # every parameter, validated by the leaf's Config
        assert a.ports == b.ports, where  # port -> blackboard key, every port
        assert wired(a) == wired(b), where  # and the keys py_trees' setup_ports registered
        assert len(a.blackboards) == len(b.blackboards) == 1, where
        assert a.context is a_context and b.context is b_context, where
    else:
        node_type = node_type_of(b)
        assert node_type is not None, where
        assert node_type.read(a) == node_type.read(b), where  # memory, policy, num_failures, keys, ...
        if isinstance(b, py_trees.decorators.Retry):
            assert a.num_failures == b.num_failures, where  # a mission limit resolved from the context
        if isinstance(b, MachineTimeout):
            assert a.duration == b.duration and a.context is a_context, where
        if isinstance(b, py_trees.composites.Parallel):
            assert type(a.policy) is type(b.policy), where
            if isinstance(b.policy, ParallelPolicy.SuccessOnSelected):
                assert [c.name for c in a.policy.children] == [c.name for c in b.policy.children], where
                assert all(c in a.children for c in a.policy.children), where
        if isinstance(b, ConditionGuard):
            assert len(a.conditions) == len(b.conditions) and a.decorated is a.children[-1], where
        if isinstance(b, py_trees.decorators.Decorator):
            assert a.decorated.parent is a, where
    assert len(a.children) == len(b.children), where
    for i, (x, y) in enumerate(zip(a.children, b.children)):
        assert x.parent is a, where
        assert_same(x, y, a_context, b_context, f"{path}/{i}")


def assert_same_built(a, b) -> None:
    assert_same(a.root, b.root, a.context, b.context)
    assert [(type(x), x.name) for x in a.leaves] == [(type(x), x.name) for x in b.leaves]
    assert [(u.kind, u.name, u.issue) for u in a.unbuilt] == [(u.kind, u.name, u.issue) for u in b.unbuilt]
    assert describe(a.root) == describe(b.root)
    assert tree_yaml(a.root) == tree_yaml(b.root)


# ----------------------------------------------------------------------------- every shipped default tree


@pytest.mark.parametrize("mission", SHIPPED, ids=lambda p: str(p.relative_to(MISSIONS)))
def test_every_shipped_default_tree_parsed_by_py_trees_is_the_yaml_tree(mission, tmp_path):
    registry = default_registry()
    loaded = load_mission(mission, registry)
    assert loaded.tree_is_default and loaded.tree_file is None
    yaml_built = build_tree(loaded.tree, loaded.context(), registry)
    path = tmp_path / "task.xml"
    path.write_text(tree_xml(yaml_built.root, registry))  # what `earthcut tree MISSION --format xml` writes
    py_trees.blackboard.Blackboard.storage.clear()
    parsed = build_xml_tree(path, loaded.context(), registry)
    assert_same_built(parsed, yaml_built)


def test_the_parse_goes_through_py_trees_parser(monkeypatch, tmp_path):
    """The layer hands the file to py_trees' parse_behaviour_tree_xml, with a registry of PortsMixin entries."""
    from py_trees.parsers import behaviour_tree_xml  # noqa: PLC0415

    from earthcut.executive.tree import xml_pytrees  # noqa: PLC0415

    calls = []
    real = behaviour_tree_xml.parse_behaviour_tree_xml

    def spy(xml_file, **kwargs):
        calls.append((xml_file, kwargs))
        return real(xml_file, **kwargs)

    monkeypatch.setattr(xml_pytrees, "parse_behaviour_tree_xml", spy)
    loaded = load_mission(MISSIONS / "quick.yaml")
    text = tree_xml(build_tree(loaded.tree, loaded.context()).root)
    build_xml_text(text, "quick.xml", loaded.context())
    (xml_file, kwargs), = calls
    registry = kwargs["node_registry"]
    assert {"Parallel", "Sequence", "Fallback", "Retry", "ForEach", "EternalGuard", "MoveBase"} <= set(registry)
    for tag in registry:  # py_trees' own check of every entry it is given: a PortsMixin behaviour class
        cls = behaviour_tree_xml.get_class_from_registry(tag, registry)
        assert issubclass(cls, py_trees.ports.PortsMixin) and issubclass(cls, py_trees.behaviour.Behaviour)
    assert not Path(xml_file).exists()  # the prepared XML was a temporary file


def test_the_registry_has_every_node_type_and_leaf():
    registry = default_registry()
    entries = node_registry(registry=registry)
    assert set(entries) == set(TYPE_OF_TAG) | set(registry.names("behaviours"))
    move = entries["MoveBase"].func
    assert set(move.input_ports()) == set(registry.load("behaviours", "MoveBase").input_ports())
    assert issubclass(entries["Fallback"].func, py_trees.composites.Composite)
    assert issubclass(entries["Retry"].func, py_trees.decorators.Decorator)
    assert set(entries["ForEach"].func.input_ports()) == {"source"}
    assert set(entries["ForEach"].func.output_ports()) == {"target"}
    assert set(NODE_TYPES) <= set(entries)


@pytest.mark.parametrize("key, expected", [
    ("//mission/x", "/mission/x"), ("/Drive//mission/x", "/mission/x"), ("/A/B//m/x", "/m/x"),
    ("/@mission/x", "/mission/x"), ("/Drive/@mission/x", "/mission/x"), ("/start", "/start"),
    ("/ToStart/goal", "/ToStart/goal"),
])
def test_py_trees_scoped_global_keys_read_as_global(key, expected):
    assert global_key(key) == expected


# ----------------------------------------------------------------------------- a tree written by hand

HAND_WRITTEN = """<?xml version="1.0"?>
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="Main">
      <UpdateLandscape/>
      <ForEach name="EachBase" source="{/mission/base_locations}" target="{@mission/base_location}">
        <Fallback name="GetThere">
          <SubTree ID="Drive" name="ToBase" goal="{/mission/base_location}"/>
          <ForEach source="{/mission/base_locations}" target="{start}">
            <Retry num_failures="3">
              <SubTree ID="Drive" name="ToStart" goal="{start}"/>
            </Retry>
          </ForEach>
          <Retry name="Twice" num_failures="max_dig_cycles">
            <SubTree ID="Local" name="Here"/>
          </Retry>
        </Fallback>
      </ForEach>
      <SubTree ID="Drive" name="Again" goal="{@mission/base_location}"/>
      <SubTree ID="Drive" name="Again" goal="{@mission/base_location}"/>
      <SubTree ID="Shared" _autoremap="true"/>
      <Timeout duration="2.5"><Wait duration="0.5"/></Timeout>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Drive">
    <MoveBase name="Drive" target="{goal}" max_drives="2"/>
  </BehaviorTree>
  <BehaviorTree ID="Local">
    <Sequence>
      <SetBlackboard key="/demo/flag" value="true"/>
      <MoveBase target="{here}"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Shared">
    <MoveBase name="ToTheStart" target="{start}"/>
  </BehaviorTree>
</root>
"""


def test_a_hand_written_tree_builds_the_same_through_py_trees_parser():
    registry = default_registry()
    context = load_mission(MISSIONS / "quick.yaml").context()
    parsed = build_xml_text(HAND_WRITTEN, "hand.xml", context, registry)
    py_trees.blackboard.Blackboard.storage.clear()
    earthcut = build_tree(parse_xml_tree(HAND_WRITTEN, "hand.xml", registry), context, registry)
    assert_same_built(parsed, earthcut)

    root = parsed.root
    _, each_base, again, again2, shared, timeout = root.children
    get_there = each_base.decorated
    to_base, for_each, twice = get_there.children
    assert type(get_there) is py_trees.composites.Selector  # <Fallback>
    assert (each_base.source_key, each_base.target_key) == ("/mission/base_locations", "/mission/base_location")
    assert to_base.ports["target"] == "/mission/base_location" and to_base.config.max_drives == 2
    assert isinstance(for_each.decorated, py_trees.decorators.Retry) and for_each.decorated.num_failures == 3
    to_start = for_each.decorated.decorated
    assert for_each.target_key == "/start" and to_start.ports["target"] == "/start"  # {start}: the main tree's
    assert again.ports["target"] == again2.ports["target"] == "/mission/base_location"  # {@key}: the root's
    assert twice.num_failures == context.limits["max_dig_cycles"]
    local_move = twice.decorated.children[1]
    assert local_move.ports["target"] == "/Here/here"  # not remapped: local to the use, as py_trees scopes it
    assert shared.name == "ToTheStart" and shared.ports["target"] == "/start"  # _autoremap: the parent's key
    assert isinstance(timeout, MachineTimeout) and timeout.duration == 2.5 and timeout.context is context
    # the names are the file's (py_trees would name them parent.child), each subtree use labelled as YAML has it
    assert root.name == "Main"
    assert [n.name for n in root.children] == ["UpdateLandscape", "EachBase", "Drive", "Drive", "ToTheStart",
                                               "Timeout"]
    assert (to_base.earthcut_subtree, to_start.earthcut_subtree, again.earthcut_subtree) == ("Drive", "Drive#2",
                                                                                             "Drive")


def test_an_xml_mistake_is_still_located_before_py_trees_parses():
    text = HAND_WRITTEN.replace('max_drives="2"', 'max_drivs="2"')
    line = next(i for i, row in enumerate(text.splitlines(), 1) if "max_drivs" in row)
    column = text.splitlines()[line - 1].index("max_drivs") + 1
    with pytest.raises(ConfigError) as caught:
        build_xml_text(text, "hand.xml")
    assert any(m.file == "hand.xml" and (m.line, m.column) == (line, column) and "did you mean 'max_drives'?"
               in m.message for m in caught.value.messages), caught.value.messages


def test_a_mission_with_an_xml_tree_file_runs_it_through_py_trees(tmp_path, monkeypatch):
    from earthcut.executive import run  # noqa: PLC0415

    (tmp_path / "machines").mkdir()
    (tmp_path / "machines" / "hx300.yaml").write_text((MISSIONS / "machines" / "hx300.yaml").read_text())
    default = load_mission(MISSIONS / "quick.yaml")
    (tmp_path / "task.xml").write_text(tree_xml(build_tree(default.tree, default.context()).root))
    path = tmp_path / "quick_xml.yaml"
    path.write_text((MISSIONS / "quick.yaml").read_text() + "tree:\n  file: task.xml\n")
    written = load_mission(path)
    assert written.tree_file == tmp_path / "task.xml"
    built = run.build_mission_tree(written, written.context())
    py_trees.blackboard.Blackboard.storage.clear()
    assert_same_built(built, build_tree(default.tree, default.context()))


# ----------------------------------------------------------------------------- files that include others


def test_a_tree_split_into_files_that_include_one_another_builds_the_same_through_py_trees(tmp_path, monkeypatch):
    """main.xml includes subtrees/more.xml, which includes ../lib/rest.xml: earthcut inlines them into the one
    file it hands py_trees, and the tree is the one-file tree (and the YAML-built one) node by node."""
    from py_trees.parsers import behaviour_tree_xml  # noqa: PLC0415

    from test_tree_xml import split_tree  # noqa: PLC0415

    from earthcut.executive.tree import xml_pytrees  # noqa: PLC0415

    handed = []
    real = behaviour_tree_xml.parse_behaviour_tree_xml

    def spy(xml_file, **kwargs):
        handed.append(Path(xml_file).read_text())
        return real(xml_file, **kwargs)

    monkeypatch.setattr(xml_pytrees, "parse_behaviour_tree_xml", spy)
    registry = default_registry()
    context = load_mission(MISSIONS / "quick.yaml").context()
    (tmp_path / "hand").mkdir()
    main = split_tree(HAND_WRITTEN, tmp_path / "hand")
    parsed = build_xml_tree(main, context, registry)
    assert "include" not in handed[-1].lower()  # py_trees is handed one file: no <include> of its own to read
    py_trees.blackboard.Blackboard.storage.clear()
    assert_same_built(parsed, build_xml_text(HAND_WRITTEN, "hand.xml", context, registry))
    py_trees.blackboard.Blackboard.storage.clear()
    assert_same_built(parsed, build_tree(parse_xml_tree(main.read_text(), str(main), registry), context, registry))

    default = load_mission(MISSIONS / "quick.yaml")
    yaml_built = build_tree(default.tree, default.context(), registry)
    main = split_tree(tree_xml(yaml_built.root, registry), tmp_path)
    py_trees.blackboard.Blackboard.storage.clear()
    assert_same_built(build_xml_tree(main, default.context(), registry), yaml_built)


def test_a_mission_whose_xml_tree_includes_files_runs_it_through_py_trees(tmp_path):
    from test_tree_xml import split_tree, xml_mission  # noqa: PLC0415

    from earthcut.executive import run  # noqa: PLC0415

    default = load_mission(MISSIONS / "quick.yaml")
    split_tree(tree_xml(build_tree(default.tree, default.context()).root), tmp_path)
    written = load_mission(xml_mission(tmp_path, "main.xml"))  # validated, includes and all
    assert written.tree_file == tmp_path / "main.xml"
    built = run.build_mission_tree(written, written.context())  # validate=False: py_trees' parser through the layer
    py_trees.blackboard.Blackboard.storage.clear()
    assert_same_built(built, build_tree(written.tree, written.context()))
    py_trees.blackboard.Blackboard.storage.clear()
    assert_same_built(built, build_tree(default.tree, default.context()))


def test_an_include_mistake_stops_the_py_trees_build_located(tmp_path):
    (tmp_path / "task.xml").write_text("<root>\n  <include path='gone.xml'/>\n  <BehaviorTree ID='M'><Succeed/>"
                                       "</BehaviorTree>\n</root>")
    for validate in (True, False):
        with pytest.raises(ConfigError) as caught:
            build_xml_tree(tmp_path / "task.xml", validate=validate)
        assert [(m.file, m.line, m.column) for m in caught.value.messages] == [(str(tmp_path / "task.xml"), 2, 3)]
        assert "included file not found" in caught.value.messages[0].message


# ----------------------------------------------------------------------------- the same run

WALL_FIELDS = {"wall_time_s", "started_at", "timing", "behaviours", "duration", "files", "checkpoint"}


def _report(out: Path) -> dict:
    report = json.loads((out / "report.json").read_text())
    for name in WALL_FIELDS | {"mission_file", "error"}:
        report.pop(name, None)
    for cycle in report["cycles"]["list"]:
        cycle.pop("plan_ms")
        for phase in cycle["phases"]:
            phase.pop("max_mpc_ms")
    return report


@pytest.mark.slow(wall_s=70)
def test_level_patch_runs_to_the_same_report_from_its_xml_tree(tmp_path):
    from earthcut.executive.run import run_mission  # noqa: PLC0415

    source = MISSIONS / "benchmarks" / "short" / "level_patch.yaml"
    run_mission(source, out=tmp_path / "yaml", seed=0, handle_signals=False, progress_display=False, run_log=False)
    default = load_mission(source)
    (tmp_path / "task.xml").write_text(tree_xml(build_tree(default.tree, default.context()).root))
    text = source.read_text().replace("machine: hx300", f"machine: {MISSIONS / 'machines' / 'hx300.yaml'}")
    mission = tmp_path / "level_patch.yaml"
    mission.write_text(text + "\ntree:\n  file: task.xml\n")
    assert load_mission(mission).tree_file == tmp_path / "task.xml"
    run_mission(mission, out=tmp_path / "xml", seed=0, handle_signals=False, progress_display=False, run_log=False)
    yaml_report, xml_report = _report(tmp_path / "yaml"), _report(tmp_path / "xml")
    assert yaml_report["status"] == "success", yaml_report.get("reason")
    assert xml_report == yaml_report
