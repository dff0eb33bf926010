"""The mission schema an editor uses rejects what only the installed members know: a bad soil name, a plugin-config
typo, an unknown node type and a tree-parameter typo; every shipped mission (and the default tree) still passes."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
import yaml
from shipped_missions import shipped_missions

from earthcut.executive.mission import load_mission
from earthcut.executive.schemas import mission_schema, schema_json
from earthcut.executive.registry import Registry
from earthcut.executive.tree import build_tree, tree_document

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = shipped_missions()
QUICK = yaml.safe_load((ROOT / "missions" / "quick.yaml").read_text())


@pytest.fixture(scope="module")
def validator():
    schema = json.loads(schema_json("mission"))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def mistake(validator, mission: dict) -> tuple[list, str]:
    """Where the most relevant error points and what it says (the schema must reject the mission)."""
    error = jsonschema.exceptions.best_match(validator.iter_errors(mission))
    assert error is not None, "the schema accepted the mistake"
    return list(error.absolute_path), error.message


def with_tree(root) -> dict:
    return {**copy.deepcopy(QUICK), "tree": {"root": root}}


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: str(p.relative_to(ROOT / "missions")))
def test_every_shipped_mission_validates(validator, path):
    errors = [f"{list(e.absolute_path)}: {e.message}" for e in validator.iter_errors(yaml.safe_load(path.read_text()))]
    assert not errors


def test_a_bad_soil_name_is_rejected_at_the_soil(validator):
    mission = {**copy.deepcopy(QUICK), "backend": {"kind": "sim", "soil": "sand"}}
    path, message = mistake(validator, mission)
    assert path == ["backend", "soil"] and "'sand'" in message and "loam" in message
    ok = {**copy.deepcopy(QUICK), "backend": {"kind": "sim", "soil": "clay_loam", "noise_scale": 0.5}}
    assert not list(validator.iter_errors(ok))


def test_a_backend_key_of_another_backend_and_an_unknown_kind_are_rejected(validator):
    path, message = mistake(validator, {**copy.deepcopy(QUICK), "backend": {"kind": "sim", "channel": "can0"}})
    assert path == ["backend"] and "'channel'" in message
    path, message = mistake(validator, {**copy.deepcopy(QUICK), "backend": {"kind": "simulator"}})
    assert path == ["backend", "kind"] and "'simulator'" in message


def test_a_plugin_config_typo_is_rejected_at_the_config(validator):
    mission = copy.deepcopy(QUICK)
    mission["plugins"]["mpc"] = {"name": "osqp", "config": {"horizn": 20}}
    path, message = mistake(validator, mission)
    assert path == ["plugins", "mpc", "config"] and "'horizn'" in message
    mission["plugins"]["mpc"] = {"name": "osqp", "config": {}}
    mission["plugins"]["mapping"] = {"name": "kalman_grid", "config": {"cell": -0.4}}
    path, _ = mistake(validator, mission)
    assert path == ["plugins", "mapping", "config", "cell"]
    mission["plugins"]["mapping"] = "kalmn_grid"
    path, message = mistake(validator, mission)
    assert path == ["plugins", "mapping"] and "kalman_grid" in message


def test_inspection_none_and_an_inline_choice_pass(validator):
    mission = copy.deepcopy(QUICK)
    mission["plugins"]["inspection"] = "none"
    mission["plugins"]["mpc"] = {"name": "osqp"}
    assert not list(validator.iter_errors(mission))


def test_an_unknown_behaviour_in_the_tree_is_rejected_where_it_is(validator):
    path, message = mistake(validator, with_tree({"Sequence": {"children": ["Succeed", "MoveBse"]}}))
    assert path == ["tree", "root", "Sequence", "children", 1] and "'MoveBse'" in message
    path, message = mistake(validator, with_tree({"Sequense": {"children": ["Succeed"]}}))
    assert path == ["tree", "root"] and "'Sequense'" in message
    path, message = mistake(validator, with_tree({"EternalGuard": {"conditions": ["EstopClear", "MoveBase"],
                                                                   "child": "Succeed"}}))
    assert path == ["tree", "root", "EternalGuard", "conditions", 1]  # a guard's conditions are condition leaves


def test_a_tree_parameter_typo_is_rejected_at_the_leaf(validator):
    path, message = mistake(validator, with_tree({"Sequence": {"children": [{"Wait": {"duration": 2, "durration": 3}}]}}))
    assert path == ["tree", "root", "Sequence", "children", 0, "Wait"] and "'durration'" in message
    path, message = mistake(validator, with_tree({"Wait": {"duration": "soon"}}))
    assert path == ["tree", "root", "Wait", "duration"]
    path, message = mistake(validator, with_tree({"MoveBase": {"ports": {"taget": "/mission/base_location"}}}))
    assert path == ["tree", "root", "MoveBase", "ports"] and "'taget'" in message
    path, message = mistake(validator, with_tree({"Retry": {"num_failure": 3, "child": "Succeed"}}))
    assert path[:2] == ["tree", "root"] and "num_failure" in message


def test_a_leaf_with_a_required_parameter_is_not_a_bare_name(validator):
    assert mistake(validator, with_tree({"Sequence": {"children": ["Wait"]}}))[0][:4] == \
        ["tree", "root", "Sequence", "children"]
    assert not list(validator.iter_errors(with_tree({"Sequence": {"children": [{"Wait": {"duration": 1}}, "Succeed",
                                                                                {"Succeed": None}]}})))


@pytest.mark.parametrize("name", ["quick", "slope45"])
def test_the_default_tree_written_out_validates(validator, name):
    """`earthcut tree MISSION --format yaml` gives a tree: section the editor accepts as it is."""
    mission = load_mission(ROOT / "missions" / f"{name}.yaml")
    document = tree_document(build_tree(mission.tree, mission.context()).root)
    data = {**yaml.safe_load((ROOT / "missions" / f"{name}.yaml").read_text()), "tree": json.loads(json.dumps(document))}
    assert "tree" in data and "subtrees" in data["tree"]
    assert not [f"{list(e.absolute_path)}: {e.message}" for e in validator.iter_errors(data)]


def test_the_schema_is_the_same_text_every_time_with_its_definitions_sorted():
    first = schema_json("mission")
    assert first == schema_json("mission")
    defs = list(json.loads(first)["$defs"])
    assert defs == sorted(defs)


def test_the_schema_follows_the_registry():
    """A plugin added in code is a name the schema accepts, with its Config; the committed file uses the entry
    points, whatever a test's default registry is."""
    from executive_fakes import FakeMpc

    registry = Registry()
    registry.add("mpc", "fake_mpc", FakeMpc)
    schema = mission_schema(registry)
    validator = jsonschema.Draft202012Validator(schema)
    mission = copy.deepcopy(QUICK)
    mission["plugins"]["mpc"] = {"name": "fake_mpc", "config": {"horizon": 5}}
    assert not list(validator.iter_errors(mission))
    mission["plugins"]["mpc"]["config"] = {"horizon": 0}
    assert list(validator.iter_errors(mission))
