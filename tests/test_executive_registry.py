"""The registry: entry points by family, members added in code, plain errors for unknown or broken ones."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from executive_fakes import FakeMapper

from earthcut.behaviours.leaf import Leaf, Unbuilt
from earthcut.executive.registry import (CONFIG_GROUPS, GROUPS, LoadFailed, Registry, UnknownEntry, default_registry,
                                        using)

ROOT = Path(__file__).resolve().parents[1]


def declared_entry_points() -> dict[str, dict[str, str]]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return project.get("entry-points", {})


def test_every_family_is_an_entry_point_group():
    assert set(GROUPS.values()) == {"earthcut.mapping", "earthcut.planning", "earthcut.mpc", "earthcut.inspection",
                                    "earthcut.backends", "earthcut.behaviours"}


def test_the_installed_entry_points_match_pyproject():
    """Guards against a stale install (after editing pyproject, reinstall: pip install -e . --no-deps)."""
    registry = Registry()
    assert set(declared_entry_points()) <= set(GROUPS.values()) | set(CONFIG_GROUPS.values())
    for group, members in declared_entry_points().items():
        if group in CONFIG_GROUPS.values():
            family = next(f for f, g in CONFIG_GROUPS.items() if g == group)
            for name, target in members.items():
                assert registry.entry(family, name).config_source == target
            continue
        family = next(f for f, g in GROUPS.items() if g == group)
        for name, target in members.items():
            assert registry.entry(family, name).source == target


def test_every_plugin_and_backend_names_its_config_in_a_light_module():
    """Checking a mission loads the configs alone (earthcut validate imports no solver): each member's config
    entry point is the class's own Config, and naming it imports nothing of the member."""
    registry = Registry()
    for family in CONFIG_GROUPS:
        for entry in registry.entries(family):
            assert entry.config_loader is not None, f"{family} {entry.name!r}: no {CONFIG_GROUPS[family]} entry"
            model = entry.config_model()
            assert not entry.loaded, f"{family} {entry.name!r}: its config loaded the member"
            cls = entry.try_load()
            if cls is not None:  # a member that cannot load here (a missing optional library) is not compared
                assert cls.Config is model, f"{family} {entry.name!r}: {entry.config_source} is not its Config"


def test_every_built_in_plugin_and_backend_takes_its_config_defaults():
    """A mission may name a built-in member without a config section, and validate then loads no Config for it
    (the loader's Selection makes the defaults when a run reads them): the defaults alone must validate."""
    registry = Registry()
    members = [entry for family in CONFIG_GROUPS for entry in registry.entries(family)]
    assert len(members) >= 10 and all(entry.builtin for entry in members)
    for entry in members:
        model = entry.config_model()
        assert isinstance(model.model_validate({}), model), f"{entry.family} {entry.name!r}"


def test_only_earthcut_s_own_entry_points_are_built_in():
    registry = Registry()
    assert registry.entry("mpc", "osqp").builtin and registry.entry("behaviours", "Cut").builtin
    assert not registry.add("mpc", "osqp", FakeMapper).builtin  # one added in code: its Config is checked


def test_a_config_is_read_off_the_class_where_no_config_entry_point_names_it():
    registry = Registry(entry_points=False)
    registry.add("mapping", "lazy", FakeMapper)
    assert registry.config_model("mapping", "lazy") is FakeMapper.Config
    registry.add("mapping", "bare", object())
    assert registry.config_model("mapping", "bare") is None


def test_a_config_module_that_fails_to_import_is_reported_plainly():
    registry = Registry(entry_points=False)
    entry = registry.add("mapping", "kalman_grid", FakeMapper)
    entry.config_loader, entry.config_source = (lambda: 1 / 0), "tests:Nowhere"
    with pytest.raises(LoadFailed) as caught:
        registry.config_model("mapping", "kalman_grid")
    assert str(caught.value) == ("mapping plugin 'kalman_grid' is installed but failed to load: its config "
                                 "tests:Nowhere: ZeroDivisionError: division by zero")


def test_every_declared_behaviour_is_a_leaf_named_like_its_class():
    registry = Registry()
    names = registry.names("behaviours")
    assert {"MoveBase", "PlanCycle", "Approach", "Cut", "Lift", "Convey", "Dump", "Inspect", "Wait", "EstopClear"} <= set(names)
    for name in names:
        cls = registry.load("behaviours", name)
        assert issubclass(cls, Leaf) and cls.__name__ == name
        assert cls.__doc__ and cls.summary, name
        if issubclass(cls, Unbuilt):
            assert cls.issue and not cls.built()
        else:
            assert cls.built()


def test_listing_loads_nothing():
    calls = []
    registry = Registry(entry_points=False)
    registry.add("mapping", "lazy", loader=lambda: calls.append("loaded") or FakeMapper)
    assert registry.names("mapping") == ["lazy"] and calls == []
    assert registry.load("mapping", "lazy") is FakeMapper and registry.load("mapping", "lazy") is FakeMapper
    assert calls == ["loaded"]  # once


def test_members_added_in_code_replace_entry_points():
    registry = Registry()
    registry.add("mapping", "kalman_grid", FakeMapper)
    assert registry.load("mapping", "kalman_grid") is FakeMapper
    assert registry.entry("mapping", "kalman_grid").source == "added in code"
    registry.remove("mapping", "kalman_grid")
    assert "kalman_grid" not in registry.names("mapping")


def test_unknown_names_list_the_installed_ones():
    registry = Registry(entry_points=False)
    registry.add("mpc", "osqp", object())
    registry.add("mpc", "unconstrained", object())
    with pytest.raises(UnknownEntry) as caught:
        registry.load("mpc", "osqq")
    assert str(caught.value) == "unknown mpc plugin 'osqq'; did you mean 'osqp'?; installed: osqp, unconstrained"
    with pytest.raises(UnknownEntry) as caught:
        registry.load("inspection", "mvs")
    assert str(caught.value) == "unknown inspection plugin 'mvs'; no inspection plugin is installed"
    with pytest.raises(UnknownEntry, match="unknown backend 'sym'"):
        registry.load("backends", "sym")


def test_a_member_that_fails_to_import_is_reported_plainly():
    def broken():
        raise ImportError("cannot import name 'Grid' from 'earthcut.model'")

    registry = Registry(entry_points=False)
    entry = registry.add("mapping", "kalman_grid", loader=broken)
    with pytest.raises(LoadFailed) as caught:
        registry.load("mapping", "kalman_grid")
    assert str(caught.value) == ("mapping plugin 'kalman_grid' is installed but failed to load: "
                                 "ImportError: cannot import name 'Grid' from 'earthcut.model'")
    assert entry.try_load() is None and entry.error.startswith("ImportError")


def test_using_swaps_the_default_registry_and_restores_it():
    before = default_registry()
    replacement = Registry(entry_points=False)
    with using(replacement):
        assert default_registry() is replacement
    assert default_registry() is before


def test_adding_to_an_unknown_family_is_refused():
    with pytest.raises(ValueError, match="unknown family 'maping'"):
        Registry(entry_points=False).add("maping", "x", object())
