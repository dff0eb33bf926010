"""Leaf models (executive/leaf_model.py) and their cache (executive/leaf_model_cache.py): a tree is checked
against what each leaf declares, read without importing the leaf, and the answers are the class's own."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from earthcut.behaviours.leaf import Leaf, LeafConfig, Port
from earthcut.executive import leaf_model_cache
from earthcut.executive.leaf_model import LeafModel, NotALeaf, type_id
from earthcut.executive.leaf_model_cache import LeafModelCache, cache_dir, source_signature
from earthcut.executive.registry import Registry
from earthcut.executive.tree.parse import parse_tree
from earthcut.model.yamlfile import parse_yaml

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "missions" / "quick.yaml"


@pytest.fixture(scope="module")
def classes() -> dict[str, type[Leaf]]:
    """Every installed leaf by name, loaded."""
    registry = Registry()
    return {name: registry.load("behaviours", name) for name in registry.names("behaviours")}


# ----------------------------------------------------------------------------- the model answers as the class


def test_every_leaf_model_answers_as_its_class(classes):
    for name, cls in classes.items():
        model = LeafModel.of(cls, name)
        assert model.default_name() == cls.default_name(), name
        assert model.built() == cls.built() and model.issue == cls.issue, name
        assert model.condition == cls.condition and model.requires == tuple(cls.requires), name
        assert model.port_names() == cls.port_names(), name
        assert model.port_table() == cls.port_table(), name
        for port, spec in cls.all_ports().items():
            assert model.all_ports()[port].key == spec.key and model.all_ports()[port].required == spec.required
        assert model.config_model() is cls.Config, name
        required = [field for field, info in cls.Config.model_fields.items() if info.is_required()]
        assert model.needs_parameters == bool(required), name


def test_a_remapped_port_table_is_the_class_s(classes):
    cls = classes["PlanCycle"]
    model = LeafModel.of(cls)
    assert model.port_table({"plan": "/other/plan"}) == cls.port_table({"plan": "/other/plan"})
    with pytest.raises(ValueError, match="no port"):
        model.port_table({"nonsense": "/x"})


def test_type_names_tell_the_declared_types_apart_as_the_types_do(classes):
    """The wiring check compares ports' data types by name: two names are equal exactly where the types are."""
    types = {port.data_type for cls in classes.values() for port in cls.all_ports().values()}
    types |= {Any, object, list[int], dict}
    assert len(types) > 8
    for a, b in itertools.combinations_with_replacement(types, 2):
        assert (a == b) == (type_id(a) == type_id(b)), (a, b)


def test_every_leaf_with_defaults_for_all_its_parameters_takes_them(classes):
    """A tree that gives a leaf no parameters gets its Config's defaults when the leaf is built (not when the tree
    is checked): they must validate."""
    for name, cls in classes.items():
        if not LeafModel.of(cls).needs_parameters:
            assert isinstance(cls.Config(), LeafConfig), name


def test_a_model_survives_json_whole(classes):
    for name, cls in classes.items():
        model = LeafModel.of(cls, name)
        again = LeafModel.from_json(json.loads(json.dumps(model.to_json())))
        assert again == model and again.config_model() is cls.Config, name


def test_a_behaviour_that_is_not_a_leaf_is_refused_by_name():
    with pytest.raises(NotALeaf, match="'Plain' is registered but is not an earthcut leaf"):
        LeafModel.of(object, "Plain")


# ----------------------------------------------------------------------------- parsing with models


class _Counting(Leaf):
    INPUT_PORTS = {"estimate": Port("/machine/estimate", "filtered state")}

    class Config(LeafConfig):
        speed: float = 1.0


def test_a_leaf_the_tree_gives_no_parameters_gets_its_defaults_when_first_read():
    registry = Registry(entry_points=False)
    registry.add("behaviours", "Counting", _Counting)
    text = "tree:\n  root:\n    Sequence:\n      children: [Counting, {Counting: {speed: 2.5}}]\n"
    tree = parse_tree(parse_yaml(text, "tree.yaml"), ("tree",), registry)
    plain, given = tree.children
    assert plain.leaf == LeafModel.of(_Counting) and plain._config is None  # nothing made yet
    assert plain.config == _Counting.Config() and plain.config is plain.config
    assert given.config.speed == 2.5
    assert tree.config is None and tree.leaf is None  # a composite


# ----------------------------------------------------------------------------- the cache


def _entries() -> dict[str, str]:
    registry = Registry()
    return {e.name: e.source for e in registry.entries("behaviours") if e.builtin}


def _loader(classes, calls: list[str]):
    def load(name: str) -> LeafModel:
        calls.append(name)
        return LeafModel.of(classes[name], name)
    return load


def test_the_cache_is_written_once_and_answers_as_the_classes(classes, tmp_path):
    entries = _entries()
    assert set(entries) == set(classes)  # every installed leaf is earthcut's own
    calls: list[str] = []
    first = LeafModelCache(entries, _loader(classes, calls), tmp_path, signature="s1")
    assert first.get("PlanCycle") == LeafModel.of(classes["PlanCycle"])
    assert sorted(calls) == sorted(entries)  # a miss reads every leaf, once
    again = LeafModelCache(entries, _loader(classes, calls), tmp_path, signature="s1")
    for name, cls in classes.items():
        assert again.get(name) == LeafModel.of(cls, name), name
    assert len(calls) == len(entries)  # the second answered from the file alone


def test_a_changed_signature_or_entry_point_reads_the_classes_again(classes, tmp_path):
    entries = _entries()
    calls: list[str] = []
    LeafModelCache(entries, _loader(classes, calls), tmp_path, signature="s1").get("PlanCycle")
    calls.clear()
    LeafModelCache(entries, _loader(classes, calls), tmp_path, signature="s2").get("PlanCycle")
    assert sorted(calls) == sorted(entries)
    moved = {**entries, "PlanCycle": "earthcut.behaviours.elsewhere:PlanCycle"}
    stale = LeafModelCache(moved, _loader(classes, []), tmp_path, signature="s2")
    stale._models = stale._read()
    assert stale._models is not None and "PlanCycle" not in stale._models and "Cut" in stale._models


def test_a_broken_cache_file_is_read_as_none_and_written_again(classes, tmp_path):
    entries = _entries()
    cache = LeafModelCache(entries, _loader(classes, []), tmp_path, signature="s1")
    cache.path.write_text("{not json")
    assert cache.get("Cut") == LeafModel.of(classes["Cut"])
    assert json.loads(cache.path.read_text())["signature"] == "s1"


def test_an_unwritable_cache_folder_still_answers(classes, tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("in the way")
    cache = LeafModelCache(_entries(), _loader(classes, []), blocked / "cache", signature="s1")
    assert cache.get("Cut") == LeafModel.of(classes["Cut"])
    assert not (blocked / "cache").exists()


def test_a_leaf_that_fails_to_load_is_left_out_and_the_others_cached(classes, tmp_path):
    entries = _entries()

    def load(name: str) -> LeafModel:
        if name == "Cut":
            raise ImportError("broken")
        return LeafModel.of(classes[name], name)

    cache = LeafModelCache(entries, load, tmp_path, signature="s1")
    assert cache.get("Cut") is None and cache.get("Lift") == LeafModel.of(classes["Lift"])
    assert "Cut" not in json.loads(cache.path.read_text())["leaves"]


def test_no_cache_folder_means_no_cache(classes, tmp_path, monkeypatch):
    assert cache_dir({"EARTHCUT_CACHE_DIR": ""}) is None
    assert cache_dir({"EARTHCUT_CACHE_DIR": str(tmp_path)}) == tmp_path
    assert cache_dir({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "earthcut"
    monkeypatch.setenv("EARTHCUT_CACHE_DIR", "")
    calls: list[str] = []
    cache = LeafModelCache(_entries(), _loader(classes, calls), signature="s1")
    assert cache.get("Cut") is None and not calls  # the registry reads the class itself


def test_the_signature_follows_every_source_file(tmp_path, monkeypatch):
    (tmp_path / "sub").mkdir()
    source = tmp_path / "sub" / "leafy.py"
    source.write_text("x = 1\n")
    (tmp_path / "notes.txt").write_text("not a source")
    monkeypatch.setattr(leaf_model_cache, "_package_roots", lambda package: (str(tmp_path),))
    before = source_signature([("Cut", "earthcut.behaviours.phases:Cut")])
    assert "sub/leafy.py" in before and "notes.txt" not in before
    stat = source.stat()
    os.utime(source, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert source_signature([("Cut", "earthcut.behaviours.phases:Cut")]) != before
    assert source_signature([("Cut", "earthcut.behaviours.other:Cut")]) != source_signature(
        [("Cut", "earthcut.behaviours.phases:Cut")])


def test_the_registry_answers_a_leaf_added_in_code_off_its_class(tmp_path, monkeypatch):
    """A member added in code (a test's, an embedding program's) is never taken from the cache, even where it
    replaces one of earthcut's own."""
    monkeypatch.setenv("EARTHCUT_CACHE_DIR", str(tmp_path))
    registry = Registry()
    registry.add("behaviours", "Cut", _Counting)
    assert registry.leaf_model("Cut") == LeafModel.of(_Counting)


_CHECK_WITH_MODELS = """
import json, sys
from earthcut.executive.registry import Registry
registry = Registry()
models = {name: registry.leaf_model(name).to_json() for name in registry.names("behaviours")}
print("\\nRESULT " + json.dumps({"models": models, "modules": sorted(sys.modules)}))
"""


def _models_in_a_fresh_process(cache: Path) -> dict[str, Any]:
    result = subprocess.run([sys.executable, "-c", _CHECK_WITH_MODELS], capture_output=True, text=True,
                            timeout=300, cwd=ROOT, env={**os.environ, "EARTHCUT_CACHE_DIR": str(cache)})
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.rpartition("\nRESULT ")[2])


def test_a_fresh_process_reads_every_leaf_model_from_the_cache_without_importing_a_leaf(classes, tmp_path):
    first = _models_in_a_fresh_process(tmp_path)  # writes the cache
    assert "py_trees" in first["modules"]
    second = _models_in_a_fresh_process(tmp_path)
    assert not [m for m in second["modules"] if m.split(".")[0] == "py_trees"]
    assert not [m for m in second["modules"] if m.startswith("earthcut.behaviours.")
                and m not in ("earthcut.behaviours.keys",)]
    assert second["models"] == first["models"]
    for name, cls in classes.items():
        assert LeafModel.from_json(second["models"][name]) == LeafModel.of(cls, name), name
