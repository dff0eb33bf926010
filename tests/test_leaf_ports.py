"""Leaves on py_trees' own typed ports: declarations, wiring to the shared keys, remaps, py_trees' type checks."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from py_trees.ports import PortInformation, PortsMixin

from executive_fakes import fake_registry

from earthcut.behaviours import keys
from earthcut.behaviours.leaf import Leaf, LeafConfig, Port
from earthcut.executive.registry import default_registry, using
from earthcut.executive.tree import build_tree, parse_tree
from earthcut.executive.tree.wiring import check_wiring
from earthcut.executive.tree.xml_read import parse_xml_tree
from earthcut.model.yamlfile import parse_yaml

CHOICE = "/demo/choice"


class Pick(Leaf):
    """Writes its ``value`` at its ``choice`` port."""

    OUTPUT_PORTS = {"choice": Port(CHOICE, "the value picked", data_type=float)}

    class Config(LeafConfig):
        value: float = 1.5

    def update(self) -> Status:
        self.write("choice", self.config.value)
        return Status.SUCCESS


class Take(Leaf):
    """Reads its ``choice`` port; notes what it read."""

    INPUT_PORTS = {"choice": Port(CHOICE, "the value to take", data_type=float)}
    taken: ClassVar[list[float]] = []

    def update(self) -> Status:
        Take.taken.append(self.read("choice"))
        return Status.SUCCESS


class Label(Leaf):
    """Reads ``choice`` as text: disagrees with Pick and Take on the key's type."""

    INPUT_PORTS = {"choice": Port(CHOICE, "a label", data_type=str)}


@pytest.fixture(autouse=True)
def registry():
    py_trees.blackboard.Blackboard.storage.clear()
    Take.taken.clear()
    reg = fake_registry()
    for cls in (Pick, Take, Label):
        reg.add("behaviours", cls.__name__, cls)
    with using(reg):
        yield reg
    py_trees.blackboard.Blackboard.storage.clear()


def parse(text: str, registry):
    return parse_tree(parse_yaml(text, "tree.yaml"), ("tree",), registry)


def tick_through(text: str, registry, xml: bool = False) -> py_trees.behaviour.Behaviour:
    spec = parse_xml_tree(text, "task.xml", registry) if xml else parse(text, registry)
    root = build_tree(spec, registry=registry).root
    root.tick_once()
    assert root.status == Status.SUCCESS, root.feedback_message
    return root


def test_every_registered_leaf_declares_py_trees_ports():
    registry = default_registry()
    for name in registry.names("behaviours"):
        cls = registry.load("behaviours", name)
        assert issubclass(cls, PortsMixin) and issubclass(cls, py_trees.behaviour.Behaviour), name
        assert isinstance(cls.INPUT_PORTS, dict) and isinstance(cls.OUTPUT_PORTS, dict), name
        assert cls.input_ports() is cls.INPUT_PORTS and cls.output_ports() is cls.OUTPUT_PORTS
        assert not set(cls.INPUT_PORTS) & set(cls.OUTPUT_PORTS), name  # py_trees forbids a port both ways
        for port, spec in {**cls.INPUT_PORTS, **cls.OUTPUT_PORTS}.items():
            assert isinstance(spec, PortInformation) and spec.key.startswith("/"), (name, port)
            assert cls.get_port_type(port) is spec.data_type


def test_a_built_leaf_is_wired_by_setup_ports_to_its_ports_shared_keys(registry):
    root = build_tree(parse("tree:\n  root: EstimateState\n", registry), registry=registry).root
    assert isinstance(root, PortsMixin)
    assert root.ports == {"command": keys.MACHINE_COMMAND, "estimate": keys.MACHINE_ESTIMATE}
    for port, key in root.ports.items():  # py_trees' own remapping (not a private key of the node's)
        assert root._get_blackboard_key(port) == key


def test_a_leaf_reads_what_another_wrote_at_the_default_key(registry):
    tick_through("tree:\n  root: {Sequence: {children: [{Pick: {value: 2.5}}, Take]}}\n", registry)
    assert Take.taken == [2.5]
    assert py_trees.blackboard.Blackboard.get(CHOICE) == 2.5


def test_an_inline_tree_remapping_both_ports_wires_both_leaves_to_the_remapped_key(registry):
    text = """
tree:
  root:
    Sequence:
      children:
        - Pick: {value: 4.0, ports: {choice: /demo/elsewhere}}
        - Take: {ports: {choice: /demo/elsewhere}}
"""
    root = tick_through(text, registry)
    pick, take = root.children
    assert pick.ports["choice"] == take.ports["choice"] == "/demo/elsewhere"
    assert pick._get_blackboard_key("choice") == take._get_blackboard_key("choice") == "/demo/elsewhere"
    assert Take.taken == [4.0]
    storage = py_trees.blackboard.Blackboard.storage
    assert storage["/demo/elsewhere"] == 4.0 and CHOICE not in storage
    assert check_wiring(parse(text, registry), parse_yaml(text, "tree.yaml")) == []


def test_an_xml_tree_remaps_a_port_the_same_way(registry):
    text = """<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <Pick value="3.0" choice="{/demo/elsewhere}"/>
      <Take choice="{/demo/elsewhere}"/>
    </Sequence>
  </BehaviorTree>
</root>
"""
    tick_through(text, registry, xml=True)
    assert Take.taken == [3.0] and py_trees.blackboard.Blackboard.get("/demo/elsewhere") == 3.0


def test_a_remap_of_one_leaf_only_leaves_the_reader_without_a_writer(registry):
    text = "tree:\n  root: {Sequence: {children: [{Pick: {ports: {choice: /demo/elsewhere}}}, Take]}}\n"
    found = check_wiring(parse(text, registry), parse_yaml(text, "tree.yaml"))
    assert len(found) == 1 and f"Take's 'choice' reads {CHOICE}, which nothing in the tree writes" in found[0].message


def test_the_type_agreement_check_uses_the_ports_declared_data_types(registry):
    text = "tree:\n  root: {Sequence: {children: [Pick, Label]}}\n"
    found = check_wiring(parse(text, registry), parse_yaml(text, "tree.yaml"))
    assert len(found) == 1 and (found[0].line, found[0].column) == (2, 38)  # at Label
    assert f"Label's 'choice' takes {CHOICE} as str, but Pick's 'choice' as float" in found[0].message


def test_a_wrong_type_at_a_typed_port_is_refused_by_py_trees(registry):
    estimator = build_tree(parse("tree:\n  root: EstimateState\n", registry), registry=registry).root
    with pytest.raises(TypeError, match="is not of type"):  # the MachineState output
        estimator.write("estimate", "not a machine state")
    assert not py_trees.blackboard.Blackboard.exists(keys.MACHINE_ESTIMATE)
    py_trees.blackboard.Blackboard.set(keys.MACHINE_COMMAND, [0.0, 0.0, 0.0, 0.0])  # a list, not an ndarray
    with pytest.raises(TypeError, match="is not of type"):
        estimator.read("command")
    py_trees.blackboard.Blackboard.set(keys.MACHINE_COMMAND, np.zeros(4))
    assert np.array_equal(estimator.read("command"), np.zeros(4))


def test_an_optional_input_reads_as_before_nothing_a_key_error_none_a_none(registry):
    take = build_tree(parse("tree:\n  root: Take\n", registry), registry=registry).root
    with pytest.raises(KeyError):  # nothing written: what the leaves catch for "not there yet"
        take.read("choice")
    py_trees.blackboard.Blackboard.set(CHOICE, None)  # py_trees' get_input takes no None; the leaves do
    assert take.read("choice") is None


def test_cut_reads_and_writes_the_target_on_two_ports_of_one_key(registry):
    cut = build_tree(parse("tree:\n  root: Cut\n", registry), registry=registry).root
    assert cut.ports["target"] == cut.ports["raised_target"] == keys.TARGET
    assert "target" in cut.input_ports() and "raised_target" in cut.output_ports()
    text = "tree:\n  root: {Cut: {ports: {target: /demo/target, raised_target: /demo/target}}}\n"
    moved = build_tree(parse(text, registry), registry=registry).root
    assert moved._get_blackboard_key("target") == moved._get_blackboard_key("raised_target") == "/demo/target"
