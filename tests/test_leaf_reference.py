"""`earthcut leaves`: every registered leaf with its ports, parameters, plugin slots and truth table; docs/leaves.md
is its Markdown and is current."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from earthcut.behaviours.leaf import Leaf, LeafConfig, Port
from earthcut.executive import cli
from earthcut.executive.leaf_reference import (describe, markdown_reference, reference, rst_tables, text_reference,
                                               type_text)
from earthcut.executive.registry import Registry, using

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed():
    """The reference of the installed leaves (the entry points, not a test's stand-ins)."""
    registry = Registry()
    return registry, reference(registry)


def test_committed_leaf_reference_is_current(installed):
    committed = (ROOT / "docs" / "leaves.md").read_text()
    assert committed == markdown_reference(installed[1]), "run: earthcut leaves --markdown > docs/leaves.md"


def test_every_registered_leaf_appears_with_its_ports_and_parameters(installed, capsys):
    registry, ref = installed
    assert not ref.failed
    with using(registry):
        assert cli.main(["leaves", "--json"]) == 0
    listed = {leaf["name"]: leaf for leaf in json.loads(capsys.readouterr().out)["leaves"]}
    assert sorted(listed) == registry.names("behaviours")
    markdown = (ROOT / "docs" / "leaves.md").read_text()
    for name in registry.names("behaviours"):
        cls = registry.load("behaviours", name)
        leaf = listed[name]
        ports = {p["name"]: (p["key"], p["access"]) for p in leaf["ports"]}
        assert ports == {**{p: (s.key, "read") for p, s in cls.input_ports().items()},
                         **{p: (s.key, "write") for p, s in cls.output_ports().items()}}
        assert [p["name"] for p in leaf["parameters"]] == list(cls.Config.model_fields)
        assert leaf["requires"] == list(cls.requires) and leaf["summary"] == cls.summary
        assert f"### {name}\n" in markdown
        for port, (key, _) in ports.items():
            assert f"| `{port}` |" in markdown and f"`{key}`" in markdown


def test_parameters_say_type_default_and_meaning(installed):
    by_name = {leaf.name: leaf for leaf in installed[1].leaves}
    [duration] = by_name["Wait"].parameters
    assert (duration.type, duration.required, duration.default) == ("float >= 0", True, None)
    assert duration.description == "machine time to wait [s]"
    sensors = {p.name: p for p in by_name["SensorsFresh"].parameters}["sensors"]
    assert sensors.default == ["cabin_lidar", "boom_lidar"] and sensors.type.startswith("list[str]")
    op = {p.name: p for p in by_name["CheckBlackboard"].parameters}["op"]
    assert op.type == '"==" | "!=" | "<" | "<=" | ">" | ">="' and op.default == "=="
    heading = {p.name: p for p in by_name["MoveBase"].parameters}["heading_tolerance"]
    assert heading.type == "float > 0, <= 45" and heading.default == 3.0  # degrees, as a file gives them


def test_truth_tables_come_from_the_leaf_or_the_module_it_belongs_to(installed):
    by_name = {leaf.name: leaf for leaf in installed[1].leaves}
    assert by_name["EstopClear"].truth_table.source == "class"
    assert "SUCCESS" in by_name["EstopClear"].truth_table.text
    for phase in ("Approach", "Cut", "Lift", "Convey", "Dump"):  # the module's table names no leaf: all five
        assert by_name[phase].truth_table.source == "module" and "NO_PLAN" in by_name[phase].truth_table.text
    assert "RECONSTRUCTION_FAILED" in by_name["Inspect"].truth_table.text
    assert by_name["InspectionPassed"].truth_table is None  # the module's table is Inspect's, by its caption
    assert by_name["MoveBase"].truth_table.caption == "Stages, tick by tick:"
    assert by_name["PlanCycle"].lifecycle.startswith("Lifecycle:") and "* ``terminate``" in by_name["PlanCycle"].lifecycle
    assert by_name["UpdateLandscape"].lifecycle.startswith("Lifecycle: every tick")
    simple_conditions = ("EstopClear", "SensorsFresh", "BackendHealthy", "CalibrationLoaded", "TargetReachable",
                         "CheckBlackboard", "Wait")
    assert all(by_name[n].truth_table is not None for n in simple_conditions)


def test_rst_tables_and_types():
    doc = "Intro.\n\nEvery tick:\n\n===  ===\na    b\n===  ===\nx    y\n===  ===\n\nAfter."
    [table] = rst_tables(doc)
    assert table.caption == "Every tick:" and table.text.splitlines()[-1] == "===  ==="
    assert type_text({"anyOf": [{"type": "number", "exclusiveMinimum": 0}, {"type": "null"}]}) == "float > 0 | null"
    assert type_text({"type": "array", "prefixItems": [{"type": "number"}, {"type": "number"}]}) == "[float, float]"


def test_a_leaf_without_table_shows_its_summary_and_docstring():
    class Probe(Leaf):
        """SUCCESS when the probe touches ground."""

        summary = "probe the ground"
        condition = True
        requires = ("mapping",)
        INPUT_PORTS = {"elevation": Port("/map/elevation", "current map")}

        class Config(LeafConfig):
            depth: float = 0.5

    info = describe("Probe", Probe)
    assert info.truth_table is None and info.lifecycle is None
    text = text_reference(type(reference(Registry(entry_points=False)))((info,), ()))
    assert "Probe  (condition) -- probe the ground" in text and "SUCCESS when the probe touches ground." in text
    assert "elevation  read   /map/elevation  current map" in text and "depth  float (default 0.5)" in text
    assert "plugins: mapping" in text


def test_unknown_leaf_names_are_refused_with_a_suggestion(capsys):
    with using(Registry()):
        assert cli.main(["leaves", "Wiat"]) == 2
        assert "did you mean 'Wait'?" in capsys.readouterr().err
        assert cli.main(["leaves", "Wait"]) == 0
        out = capsys.readouterr().out
    assert out.startswith("earthcut.behaviours.generic\n  Wait  (action)") and "duration  float >= 0 (required)" in out
