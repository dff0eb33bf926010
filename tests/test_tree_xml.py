"""BehaviorTree.CPP v4 XML trees: export, import, the round trip with YAML, located mistakes, node models."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import py_trees
import pytest

from executive_fakes import fake_registry
from shipped_missions import shipped_missions

from earthcut.executive.cli import main
from earthcut.executive.mission import load_mission
from earthcut.executive.registry import default_registry, using
from earthcut.executive.tree import build_tree, describe, tree_yaml
from earthcut.executive.tree.nodes import NODE_TYPES
from earthcut.executive.tree.nodes_model import tree_nodes_model
from earthcut.executive.tree.xml_names import XML_TAG
from earthcut.executive.tree.xml_read import parse_xml_tree
from earthcut.executive.tree.xml_values import text_value, value_text
from earthcut.executive.tree.xml_write import tree_xml
from earthcut.model.yamlfile import ConfigError

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
SHIPPED = shipped_missions()


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.storage.clear()
    yield


@pytest.fixture
def fakes():
    with using(fake_registry()) as reg:
        yield reg


def parse(text: str, registry):
    return parse_xml_tree(text, "task.xml", registry)


def build(text: str, registry, context=None):
    return build_tree(parse(text, registry), context, registry)


def mistakes(text: str, registry) -> list[tuple[int, int, str]]:
    with pytest.raises(ConfigError) as caught:
        parse(text, registry)
    return [(m.line, m.column, m.message) for m in caught.value.messages]


# ----------------------------------------------------------------------------- round trip


@pytest.mark.parametrize("mission", SHIPPED, ids=lambda p: str(p.relative_to(MISSIONS)))
def test_every_shipped_default_tree_round_trips_through_xml(mission):
    registry = default_registry()
    loaded = load_mission(mission, registry)
    built = build_tree(loaded.tree, loaded.context(), registry)
    text = tree_xml(built.root, registry)
    again = build_tree(parse_xml_tree(text, "exported.xml", registry), loaded.context(), registry)
    assert describe(again.root) == describe(built.root)  # names, types, parameters, ports, node by node
    assert tree_yaml(again.root) == tree_yaml(built.root)  # and the YAML written from either is the same text
    assert tree_xml(again.root, registry, models=False) == tree_xml(built.root, registry, models=False)


EVERY_KIND_XML = """<?xml version="1.0"?>
<root BTCPP_format="4" main_tree_to_execute="Top">
  <BehaviorTree ID="Top">
    <Parallel name="Top" policy="success_on_selected" selected="Work" synchronise="false">
      <Recorder name="Background"/>
      <Sequence name="Work" memory="false">
        <SubTree ID="Checks"/>
        <Retry num_failures="4">
          <Timeout duration="2.5">
            <Repeat num_success="2"><Wait duration="0.5"/></Repeat>
          </Timeout>
        </Retry>
        <ForEach source="{/demo/items}" target="{/demo/item}"><Succeed/></ForEach>
        <OneShot policy="on_successful_completion"><Inverter><Fail/></Inverter></OneShot>
        <EternalGuard name="Guard">
          <EstopClear/>
          <CheckBlackboard key="/demo/ok" value="true"/>
          <MoveBase target="{/demo/where}"/>
        </EternalGuard>
        <Fallback name="Choice"><Fail/><Succeed/></Fallback>
        <Selector name="Choice2"><Fail/><Succeed/></Selector>
        <Inspect swing_range="60" boom_angle="20.5" stereo_pairs="8"/>
      </Sequence>
    </Parallel>
  </BehaviorTree>
  <BehaviorTree ID="Checks">
    <Sequence><BackendHealthy/><TargetReachable/></Sequence>
  </BehaviorTree>
</root>
"""


def test_every_node_type_reads_from_xml_and_round_trips(fakes):
    built = build(EVERY_KIND_XML, fakes)
    top = built.root
    assert isinstance(top.policy, py_trees.common.ParallelPolicy.SuccessOnSelected) and not top.policy.synchronise
    work = top.children[1]
    checks, retry, for_each, one_shot, guard, choice, choice2, inspect = work.children
    assert work.memory is False and checks.earthcut_subtree == "Checks"
    assert retry.num_failures == 4 and retry.decorated.duration == 2.5
    assert retry.decorated.decorated.num_success == 2
    assert (for_each.source_key, for_each.target_key) == ("/demo/items", "/demo/item")
    assert [c.name for c in guard.conditions] == ["EstopClear?", "CheckBlackboard?"]
    assert guard.conditions[1].config.value is True
    assert guard.decorated.ports["target"] == "/demo/where"
    assert type(choice) is type(choice2) is py_trees.composites.Selector and choice.memory
    assert inspect.config.stereo_pairs == 8 and inspect.config.boom_angle == pytest.approx(0.35779249665883756)
    again = build(tree_xml(top, fakes), fakes)
    assert describe(again.root) == describe(top)


def test_xml_to_yaml_and_back_is_the_same_tree(fakes):
    from test_executive_tree import parse as parse_yaml_tree  # noqa: PLC0415

    built = build(EVERY_KIND_XML, fakes)
    again = build_tree(parse_yaml_tree(tree_yaml(built.root), fakes), None, fakes)
    assert describe(again.root) == describe(built.root)


@pytest.mark.parametrize("value", [0.2, 1e-05, 3, -1, True, False, "true", "3", "tip_grading", "a: b", "",
                                   [0.1, 1e-05], ["Task"], "/mission/x", "max_dig_cycles"])
def test_parameter_text_reads_back_to_the_value(value):
    assert text_value(value_text(value)) == value


# ----------------------------------------------------------------------------- a tree written by hand

HAND_WRITTEN = """<root BTCPP_format="4" main_tree_to_execute="Main">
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
        </Fallback>
      </ForEach>
      <SubTree ID="Drive" name="Again" goal="{@mission/base_location}"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Drive">
    <MoveBase name="Drive" target="{goal}" max_drives="2"/>
  </BehaviorTree>
</root>
"""


def test_a_hand_written_tree_with_remapped_subtree_ports_builds(fakes):
    built = build(HAND_WRITTEN, fakes)
    _, each_base, again = built.root.children
    get_there = each_base.decorated
    to_base, for_each = get_there.children
    assert isinstance(get_there, py_trees.composites.Selector)
    assert isinstance(for_each.decorated, py_trees.decorators.Retry) and for_each.decorated.num_failures == 3
    to_start = for_each.decorated.decorated
    assert to_base.ports["target"] == "/mission/base_location" and to_base.config.max_drives == 2
    assert for_each.target_key == "/start" and to_start.ports["target"] == "/start"  # {start}: the main tree's
    assert again.ports["target"] == "/mission/base_location"  # {@key}: the root blackboard's key
    # each remapping of a subtree is its own subtree of the document; the same remapping is shared
    assert (to_base.earthcut_subtree, to_start.earthcut_subtree, again.earthcut_subtree) == ("Drive", "Drive#2",
                                                                                             "Drive")


def test_an_unremapped_subtree_key_is_local_to_the_subtree(fakes):
    text = HAND_WRITTEN.replace(' goal="{start}"', "")
    to_start = build(text, fakes).root.children[1].decorated.children[1].decorated.decorated
    assert to_start.ports["target"] == "/ToStart/goal"  # as py_trees' parser scopes it


def test_a_mission_names_an_xml_tree_file(tmp_path):
    (tmp_path / "machines").mkdir()
    (tmp_path / "machines" / "hx300.yaml").write_text((MISSIONS / "machines" / "hx300.yaml").read_text())
    default = load_mission(MISSIONS / "quick.yaml")
    (tmp_path / "task.xml").write_text(tree_xml(build_tree(default.tree, default.context()).root))
    path = tmp_path / "quick_xml.yaml"
    path.write_text((MISSIONS / "quick.yaml").read_text() + "tree:\n  file: task.xml\n")
    written = load_mission(path)
    assert not written.tree_is_default
    assert describe(build_tree(written.tree, written.context()).root) == \
        describe(build_tree(default.tree, default.context()).root)
    assert written.tree.walk().__next__().where.startswith(str(tmp_path / "task.xml") + ":4:")

    path.write_text((MISSIONS / "quick.yaml").read_text() + "tree:\n  file: nope.xml\n")
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    assert any("tree file not found" in m.message and m.path == ("tree", "file") for m in caught.value.messages)


# ----------------------------------------------------------------------------- located mistakes


@pytest.mark.parametrize("text, where, message", [
    ("<root><BehaviorTree ID='M'>\n  <Sequense><Succeed/></Sequense>\n</BehaviorTree></root>",
     (2, 3), "did you mean 'Sequence'?"),
    ("<root><BehaviorTree ID='M'>\n  <Sequence>\n    <Succeed/>\n    <Wiat/>\n  </Sequence>\n</BehaviorTree></root>",
     (4, 5), "did you mean 'Wait'?"),
    ("<root><BehaviorTree ID='M'>\n  <Wait\n     duration='-1'/>\n</BehaviorTree></root>",
     (3, 6), "greater than or equal to 0"),
    ("<root><BehaviorTree ID='M'>\n  <Retry><Succeed/></Retry>\n</BehaviorTree></root>",
     (2, 3), "required field"),
    ("<root><BehaviorTree ID='M'>\n  <Retry num_failures='2'><Succeed/><Fail/></Retry>\n</BehaviorTree></root>",
     (2, 3), "decorates one node (found 2 children)"),
    ("<root><BehaviorTree ID='M'>\n  <SubTree ID='Nope'/>\n</BehaviorTree></root>",
     (2, 12), "no <BehaviorTree> has the ID 'Nope'"),
    ("<root><BehaviorTree ID='M'>\n  <SubTree ID='M'/>\n</BehaviorTree></root>",
     (2, 12), "contains itself (M -> M)"),
    ("<root><BehaviorTree ID='M'>\n  <MoveBase target='{/a}}'/>\n</BehaviorTree></root>",
     (2, 13), "malformed blackboard key"),
    ("<root><BehaviorTree ID='M'>\n  <MoveBase tagret='{/a}'/>\n</BehaviorTree></root>",
     (2, 13), "did you mean 'target'?"),
    ("<root><BehaviorTree ID='M'>\n  <MoveBase max_drivs='2'/>\n</BehaviorTree></root>",
     (2, 13), "did you mean 'max_drives'?"),
    ("<root main_tree_to_execute='Mian'><BehaviorTree ID='Main'><Succeed/></BehaviorTree></root>",
     (1, 7), "did you mean 'Main'?"),
    ("<root><BehaviorTree ID='M'>\n  <Sequence><Succeed></Sequence>\n</BehaviorTree></root>",
     (2, 24), "not well-formed XML: mismatched tag"),
    ("<root><BehaviorTree ID='M'>\n  <EternalGuard><Succeed/></EternalGuard>\n</BehaviorTree></root>",
     (2, 3), "condition leaves, then the guarded node last"),
    ("<root main_tree_to_execute='M'><BehaviorTree ID='M'>\n  <SubTree ID='S' port='5'/>\n</BehaviorTree>"
     "<BehaviorTree ID='S'><Succeed/></BehaviorTree></root>", (2, 19), "write {key}"),
    ("<!DOCTYPE root [<!ENTITY a 'aaaa'>]><root/>", (1, 16), "DOCTYPE"),
    ("<tree/>", (1, 1), "one <root> element"),
])
def test_xml_mistakes_are_located(fakes, text, where, message):
    found = mistakes(text, fakes)
    assert any((line, column) == where and message in text_ for line, column, text_ in found), found


def test_xml_messages_never_come_as_a_traceback(fakes, capsys, tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text((MISSIONS / "quick.yaml").read_text() + "tree:\n  file: task.xml\n")
    (tmp_path / "task.xml").write_text("<root><BehaviorTree ID='M'>\n  <Sequence><Nope/></Sequence>"
                                       "\n</BehaviorTree></root>")
    (tmp_path / "machines").mkdir()
    (tmp_path / "machines" / "hx300.yaml").write_text((MISSIONS / "machines" / "hx300.yaml").read_text())
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'task.xml'}:2:13: " in err and "unknown node type 'Nope'" in err
    assert "Traceback" not in err


# ----------------------------------------------------------------------------- node models


def test_the_tree_nodes_model_lists_every_node_with_its_ports():
    registry = default_registry()
    model = ET.fromstring(ET.tostring(tree_nodes_model(registry)))  # well-formed
    by_id = {e.attrib["ID"]: e for e in model}
    assert set(by_id) == {XML_TAG[k] for k in NODE_TYPES} | set(registry.names("behaviours"))
    move = by_id["MoveBase"]
    assert move.tag == "Action" and by_id["EstopClear"].tag == "Condition"
    ports = {p.attrib["name"]: p for p in move}
    assert ports["target"].tag == "input_port" and ports["target"].attrib["default"] == "{/mission/base_location}"
    assert ports["heading_tolerance"].attrib["default"] == "3"  # degrees, as a file gives it
    assert ports["max_drives"].text == "drives (the first and corrections) before giving up"
    assert by_id["EstimateState"].find("output_port[@name='estimate']").attrib["default"] == "{/machine/estimate}"
    assert by_id["Fallback"].tag == "Control" and by_id["Retry"].tag == "Decorator"
    assert by_id["Fallback"].find("input_port[@name='memory']").attrib["default"] == "true"


def test_earthcut_tree_format_xml(capsys):
    assert main(["tree", str(MISSIONS / "quick.yaml"), "--format", "xml"]) == 0
    out = capsys.readouterr().out
    root = ET.fromstring(out)
    assert root.attrib["BTCPP_format"] == "4" and root.find("TreeNodesModel") is not None
    assert [t.attrib["ID"] for t in root.findall("BehaviorTree")][0] == root.attrib["main_tree_to_execute"]


def test_earthcut_leaves_format_groot_is_the_palette_of_every_node(capsys):
    registry = default_registry()
    assert main(["leaves", "--format", "groot"]) == 0
    root = ET.fromstring(capsys.readouterr().out)  # well-formed
    assert root.tag == "root" and root.attrib["BTCPP_format"] == "4" and root.find("BehaviorTree") is None
    (model,) = root.findall("TreeNodesModel")
    assert {e.attrib["ID"] for e in model} == {XML_TAG[k] for k in NODE_TYPES} | set(registry.names("behaviours"))
    cut = next(e for e in model if e.attrib["ID"] == "Cut")
    assert {p.attrib["name"]: p.tag for p in cut if p.attrib["name"] in ("target", "raised_target")} == \
        {"target": "input_port", "raised_target": "output_port"}
    assert main(["leaves", "Cut", "--format", "groot"]) == 2  # the palette is every node's, not a choice


# ----------------------------------------------------------------------------- wiring: writers and types


def wiring(text: str, registry) -> list[tuple[int, int, str]]:
    from earthcut.executive.tree.wiring import check_wiring  # noqa: PLC0415
    from earthcut.executive.tree.xml_read import xml_tree_source  # noqa: PLC0415
    from earthcut.executive.tree.xml_source import parse_xml  # noqa: PLC0415
    from earthcut.executive.tree.parse import parse_tree  # noqa: PLC0415

    source = xml_tree_source(parse_xml(text, "task.xml"), "task.xml")
    return [(m.line, m.column, m.message) for m in check_wiring(parse_tree(source, ("tree",), registry), source)]


def test_the_hand_written_tree_is_wired(fakes):
    assert wiring(HAND_WRITTEN, fakes) == []  # every input seeded or written (ForEach's target feeds {start})


def test_a_required_input_nobody_writes_is_refused_where_it_is_read(fakes):
    text = HAND_WRITTEN.replace('target="{start}"', 'target="{elsewhere}"')
    found = wiring(text, fakes)
    assert [(line, column) for line, column, _ in found] == [(20, 5)]  # the MoveBase of the subtree's 2nd use
    assert "'target' reads /start, which nothing in the tree writes" in found[0][2]


def test_leaves_that_disagree_on_a_key_type_are_refused(fakes):
    text = HAND_WRITTEN.replace('goal="{@mission/base_location}"', 'goal="{/sensors/lidar_scans}"')
    found = wiring(text, fakes)  # a BasePose port on the key of the LiDAR scans
    assert len(found) == 1 and found[0][:2] == (20, 5), found
    assert "'target' takes /sensors/lidar_scans as BasePose, but UpdateLandscape's 'scans' as list[" in found[0][2]
    assert "must agree on its type" in found[0][2]


def test_the_executive_seeds_the_keys_the_check_counts_as_written():
    from earthcut.behaviours import keys  # noqa: PLC0415
    from earthcut.executive.mission.runtime import seed_blackboard  # noqa: PLC0415

    seed_blackboard(load_mission(MISSIONS / "quick.yaml"))
    assert set(py_trees.blackboard.Blackboard.storage) == set(keys.SEEDED)


def test_a_mission_whose_tree_reads_an_unwritten_key_does_not_load(tmp_path):
    (tmp_path / "machines").mkdir()
    (tmp_path / "machines" / "hx300.yaml").write_text((MISSIONS / "machines" / "hx300.yaml").read_text())
    (tmp_path / "task.xml").write_text("<root><BehaviorTree ID='M'>\n  <Sequence>\n    <UpdateLandscape/>\n"
                                       "    <MoveBase target='{/nowhere}'/>\n  </Sequence>\n</BehaviorTree></root>")
    path = tmp_path / "m.yaml"
    path.write_text((MISSIONS / "quick.yaml").read_text() + "tree:\n  file: task.xml\n")
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    assert [(m.file, m.line, m.column) for m in caught.value.messages] == [(str(tmp_path / "task.xml"), 4, 5)]


# ----------------------------------------------------------------------------- files that include others


def split_tree(text: str, folder: Path) -> Path:
    """One tree file's ``text`` written as three files that include one another, the same tree: ``main.xml`` keeps
    the main tree (and the node models) and includes ``subtrees/more.xml`` (the first half of the other
    <BehaviorTree>s), which includes ``../lib/rest.xml`` (the rest; relative to itself, not to main.xml)."""
    root = ET.fromstring(text)
    main_id = root.attrib["main_tree_to_execute"]
    others = [e for e in root if e.tag == "BehaviorTree" and e.attrib["ID"] != main_id]
    assert len(others) >= 2, "a tree with two subtrees at least"
    half = len(others) // 2
    files = {"main.xml": ("subtrees/more.xml", [e for e in root if e not in others]),
             "subtrees/more.xml": ("../lib/rest.xml", others[:half]), "lib/rest.xml": (None, others[half:])}
    for name, (include, elements) in files.items():
        out = ET.Element("root", {"BTCPP_format": "4", **({"main_tree_to_execute": main_id}
                                                             if name == "main.xml" else {})})
        if include is not None:
            ET.SubElement(out, "include", {"path": include})
        out.extend(elements)
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(ET.tostring(out, encoding="unicode"))
    return folder / "main.xml"


def xml_mission(folder: Path, tree_file: str) -> Path:
    """quick.yaml with its tree in ``tree_file`` (relative to the mission, in ``folder``)."""
    (folder / "machines").mkdir(exist_ok=True)
    (folder / "machines" / "hx300.yaml").write_text((MISSIONS / "machines" / "hx300.yaml").read_text())
    path = folder / f"quick_{Path(tree_file).stem}.yaml"
    path.write_text((MISSIONS / "quick.yaml").read_text() + f"tree:\n  file: {tree_file}\n")
    return path


def test_a_tree_split_into_files_that_include_one_another_is_the_one_file_tree(tmp_path):
    default = load_mission(MISSIONS / "quick.yaml")
    text = tree_xml(build_tree(default.tree, default.context()).root)
    (tmp_path / "one.xml").write_text(text)
    split_tree(text, tmp_path)
    assert "<include" in (tmp_path / "subtrees" / "more.xml").read_text()
    one, split = load_mission(xml_mission(tmp_path, "one.xml")), load_mission(xml_mission(tmp_path, "main.xml"))
    one_built, split_built = build_tree(one.tree, one.context()), build_tree(split.tree, split.context())
    assert describe(split_built.root) == describe(one_built.root)  # node by node
    assert tree_yaml(split_built.root) == tree_yaml(one_built.root)  # and the same subtrees
    assert [(type(x), x.name) for x in split_built.leaves] == [(type(x), x.name) for x in one_built.leaves]
    where = {Path(node.where.rsplit(":", 2)[0]) for node in split.tree.walk()}  # each node in its own file
    assert where == {tmp_path / "main.xml", tmp_path / "subtrees" / "more.xml", tmp_path / "lib" / "rest.xml"}


INCLUDED = "<root>\n  <BehaviorTree ID='S'>\n    <Wait duration='1'/>\n  </BehaviorTree>\n</root>"


def including(include: str) -> str:
    return (f"<root main_tree_to_execute='M'>\n  {include}\n  <BehaviorTree ID='M'>\n    <SubTree ID='S'/>\n"
            f"  </BehaviorTree>\n</root>")


@pytest.mark.parametrize("include", ["<include path='sub.xml'/>", "<Include file='sub.xml'/>",
                                     "<Import src='sub.xml'/>", "<INCLUDE path=' ./sub.xml '/>"])
def test_an_include_is_read_in_each_spelling(fakes, tmp_path, monkeypatch, include):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub.xml").write_text(INCLUDED)
    wait = build(including(include), fakes).root
    assert (wait.name, wait.earthcut_subtree, wait.config.duration) == ("Wait", "S", 1)


def test_a_file_included_twice_is_read_once_and_the_main_tree_is_the_file_own(fakes, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub.xml").write_text(INCLUDED)
    (tmp_path / "a.xml").write_text("<root><include path='sub.xml'/><BehaviorTree ID='A'><SubTree ID='S'/>"
                                    "</BehaviorTree></root>")
    text = ("<root><include path='a.xml'/><include path='sub.xml'/>\n<BehaviorTree ID='M'><Sequence>"
            "<SubTree ID='A'/><SubTree ID='S'/></Sequence></BehaviorTree></root>")
    top = build(text, fakes).root  # no main_tree_to_execute: M, the one tree this file defines
    assert [c.earthcut_subtree for c in top.children] == ["A", "S"]


def included_mistakes(text: str, files: dict[str, str | bytes], registry) -> list[tuple[str, int, int, str]]:
    """The located messages of ``text`` read as ``task.xml`` in the current folder beside ``files``."""
    for name, content in files.items():
        (Path.cwd() / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ConfigError) as caught:
        parse(text, registry)
    return [(m.file, m.line, m.column, m.message) for m in caught.value.messages]


@pytest.mark.parametrize("include, files, where, message", [
    ("<include path='nope.xml'/>", {}, ("task.xml", 2, 3), "included file not found: nope.xml"),
    ("<include/>", {}, ("task.xml", 2, 3), "an <include> names the file it includes: path="),
    ("<include path=' '/>", {}, ("task.xml", 2, 3), "an <include> names the file it includes: path="),
    ("<include path='sub.xml'/>", {"sub.xml": b"<root>\n  <BehaviorTree ID='\xff'/></root>"}, ("task.xml", 2, 3),
     "cannot include sub.xml: sub.xml:2:21: cannot read file: 'utf-8' codec can't decode byte 0xff"),
    ("<include path='sub.xml'/>", {"sub.xml": "<root>\n  <BehaviorTree ID='S'><Wait></BehaviorTree>\n</root>"},
     ("task.xml", 2, 3), "cannot include sub.xml: sub.xml:2:32: not well-formed XML: mismatched tag"),
    ("<include path='sub.xml'/>", {"sub.xml": "<tree>\n</tree>"}, ("task.xml", 2, 3),
     "cannot include sub.xml: its root element is <tree>, not the <root> of a BehaviorTree.CPP tree file "
     "(sub.xml:1:1)"),
    ("<include path='task.xml'/>", {}, ("task.xml", 2, 3), "the includes make a cycle (task.xml -> task.xml)"),
    ("<include path='a.xml'/>", {"a.xml": "<root>\n  <include path='task.xml'/>\n</root>"}, ("a.xml", 2, 3),
     "the includes make a cycle (task.xml -> a.xml -> task.xml)"),
    ("<include path='sub.xml'/>", {"sub.xml": INCLUDED.replace("'S'", "'M'")}, ("task.xml", 3, 17),
     "two <BehaviorTree> elements have the ID 'M' (the first at sub.xml:2:3)"),
    ("<include path='sub.xml' ros_pkg='nav'/>", {}, ("task.xml", 2, 27), "<include ros_pkg=...> is not read"),
    # mistakes inside the included file, in that file
    ("<include path='sub.xml'/>", {"sub.xml": INCLUDED.replace("duration", "duraton")}, ("sub.xml", 3, 11),
     "did you mean 'duration'?"),
    ("<include path='sub.xml'/>", {"sub.xml": INCLUDED.replace("<Wait duration='1'/>", "<SubTree ID='Nope'/>")},
     ("sub.xml", 3, 14), "no <BehaviorTree> has the ID 'Nope'"),
    ("<include path='sub.xml'/>", {"sub.xml": INCLUDED.replace("<BehaviorTree ID='S'>", "<BehaviorTree>")},
     ("sub.xml", 2, 3), "a <BehaviorTree> needs an ID"),
    ("<include path='sub.xml'/>", {"sub.xml": "<root>\n  <Tree/>\n</root>"}, ("sub.xml", 2, 3),
     "unexpected <Tree> in <root>"),
    ("<include path='sub.xml'/>", {"sub.xml": "<root>\n  <BehaviorTree ID='S'>\n    <include path='x.xml'/>"
                                              "\n  </BehaviorTree>\n</root>"},
     ("sub.xml", 3, 5), "<include> is read only as a direct child of <root>"),
])
def test_include_mistakes_are_located(fakes, tmp_path, monkeypatch, include, files, where, message):
    monkeypatch.chdir(tmp_path)
    found = included_mistakes(including(include), files, fakes)
    assert any((file, line, column) == where and message in text_ for file, line, column, text_ in found), found


def test_an_include_inside_a_tree_is_refused_where_it_stands(fakes, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub.xml").write_text(INCLUDED)
    text = "<root>\n  <BehaviorTree ID='M'>\n    <Sequence>\n      <include path='sub.xml'/>\n    </Sequence>" \
           "\n  </BehaviorTree>\n</root>"
    assert included_mistakes(text, {}, fakes) == [
        ("task.xml", 4, 7, "<include> is read only as a direct child of <root> (as BehaviorTree.CPP and py_trees "
                           "read it), not inside <BehaviorTree>")]


def test_a_mistake_two_includes_down_is_located_in_its_file_by_validate(tmp_path, capsys):
    default = load_mission(MISSIONS / "quick.yaml")
    split_tree(tree_xml(build_tree(default.tree, default.context()).root), tmp_path)
    rest = tmp_path / "lib" / "rest.xml"
    lines = rest.read_text().replace("<PlanCycle ", "<PlanCycle colour='red' ", 1).splitlines()
    line = next(i for i, row in enumerate(lines, 1) if "colour=" in row)
    rest.write_text("\n".join(lines))
    column = lines[line - 1].index("colour=") + 1
    assert main(["validate", str(xml_mission(tmp_path, "main.xml"))]) == 2
    err = capsys.readouterr().err
    assert f"{rest}:{line}:{column}: " in err and "unknown field 'colour'" in err, err
    assert "Traceback" not in err
