"""The JSON Schemas of mission and machine files, for editors (``earthcut schema``, docs/schema/).

The pydantic models of :mod:`.mission.schema` leave open what only the installed members
can say: a plugin's ``config``, the backend's keys beside ``kind`` and the ``tree:``
section. This module closes them from the registry, so that an editor marks a bad soil
name, a plugin-config typo, an unknown node type and a tree-parameter typo as it would
a typo anywhere else:

* ``plugins.<slot>``: the slot's plugin names; ``{name, config}`` with the named plugin's
  ``Config`` schema for ``config`` (``if name is X then config is X.Config``);
* ``backend``: ``kind`` one of the backends, the other keys that backend's ``Config``;
* ``tree``: a node is a leaf name (one whose parameters all have defaults) or a
  one-key mapping ``{Type: attributes}`` — composites and decorators with their
  attribute models (children, child and conditions again nodes), ``Subtree: NAME``,
  and every registered leaf with its ``Config`` fields, ``name`` and ``ports``.

The members' models go under ``$defs`` by their class's module path, sorted, so the text
is the same on every run. The registry is the installed entry points, not a test's
stand-in, because the schema is committed (docs/schema/mission.schema.json).
"""

from __future__ import annotations

import json
import sys
from typing import Any

from pydantic import BaseModel

from .registry import PLUGIN_FAMILIES, LoadFailed, Registry

DRAFT = "https://json-schema.org/draft/2020-12/schema"
TREE_NODE = "TreeNode"
TREE_CONDITION = "TreeCondition"
_REF = "#/$defs/"


def schema_json(which: str = "mission", registry: Registry | None = None) -> str:
    """The JSON Schema text committed under docs/schema/ (``earthcut schema`` prints it)."""
    if which == "machine":
        from earthcut.model.machine_file import MachineSpec  # noqa: PLC0415

        schema = {"$schema": DRAFT, **MachineSpec.model_json_schema()}
    else:
        schema = mission_schema(registry if registry is not None else Registry())
    return json.dumps(schema, indent=2) + "\n"


def mission_schema(registry: Registry) -> dict[str, Any]:
    """The mission file's schema with plugin configs, backend configs and the tree generated from ``registry``."""
    from .mission.schema import Mission  # noqa: PLC0415

    schema = {"$schema": DRAFT, **Mission.model_json_schema()}
    closer = _Closer(schema["$defs"], registry)
    for family in PLUGIN_FAMILIES:
        closer.plugin_slot(family)
    schema["$defs"].pop("PluginChoice", None)  # replaced by one per slot
    closer.backend()
    closer.tree()
    schema["$defs"] = dict(sorted(schema["$defs"].items()))
    return schema


def _ref(name: str) -> dict[str, str]:
    return {"$ref": _REF + name}


def _one_key(description: str, bare: list[str], kinds: dict[str, Any]) -> dict[str, Any]:
    """A node written as one of the names ``bare`` or as a mapping with exactly one key of ``kinds``."""
    return {"description": description,
            "anyOf": [{"enum": sorted(bare), "type": "string"},
                      {"additionalProperties": False, "maxProperties": 1, "minProperties": 1,
                       "properties": dict(sorted(kinds.items())), "type": "object"}]}


def _qualified(model: type[BaseModel]) -> str:
    return f"{model.__module__}.{model.__qualname__}"


class _Closer:
    """Fills the open parts of the mission schema's ``$defs`` in place."""

    def __init__(self, defs: dict[str, Any], registry: Registry):
        self.defs = defs
        self.registry = registry

    # ------------------------------------------------------------------ members

    def members(self, family: str) -> dict[str, Any]:
        """name -> loaded class (None where it fails to load: it gets an open config, and a warning)."""
        found = {}
        for entry in self.registry.entries(family):
            obj = entry.try_load()
            if obj is None:
                print(f"earthcut schema: warning: {entry.family} {entry.name!r} failed to load ({entry.error}); "
                      f"its config is left open", file=sys.stderr)
            found[entry.name] = obj
        return found

    def configs(self, family: str) -> dict[str, Any]:
        """name -> the member's Config model, loaded without the member where it names its config module (None
        where it fails to load: it gets an open config, and a warning)."""
        found = {}
        for entry in self.registry.entries(family):
            try:
                found[entry.name] = entry.config_model()
            except LoadFailed as exc:
                print(f"earthcut schema: warning: {entry.family} {entry.name!r} failed to load ({exc.reason}); "
                      f"its config is left open", file=sys.stderr)
                found[entry.name] = None
        return found

    def add(self, model: type[BaseModel] | None, name: str) -> dict[str, Any]:
        """``model``'s schema as ``$defs[name]`` (its own ``$defs`` under its qualified name); a ``$ref`` to it."""
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            self.defs[name] = {"type": "object", "properties": {}}
            return _ref(name)
        prefix = _qualified(model)
        schema = model.model_json_schema(ref_template=_REF + prefix + ".{model}")
        for sub, body in schema.pop("$defs", {}).items():
            self.defs[f"{prefix}.{sub}"] = body
        self.defs[name] = schema
        return _ref(name)

    def model(self, model: type[BaseModel] | None) -> dict[str, Any]:
        """A ``$ref`` to ``model``'s schema, added once under its qualified name."""
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return {"type": "object"}
        name = _qualified(model)
        return _ref(name) if name in self.defs else self.add(model, name)

    # ------------------------------------------------------------------ plugins

    def plugin_slot(self, family: str) -> None:
        configs = self.configs(family)
        names = sorted(configs)
        choice = f"PluginChoice.{family}"
        self.defs[choice] = {
            "additionalProperties": False,
            "description": f"a plugin for the {family} slot by name, with its config section (its Config model)",
            "properties": {"name": {"enum": names, "type": "string"}, "config": {"type": "object"}},
            "required": ["name"],
            "title": f"PluginChoice ({family})",
            "type": "object",
            "allOf": [{"if": {"properties": {"name": {"const": n}}, "required": ["name"]},
                       "then": {"properties": {"config": self.model(configs[n])}}}
                      for n in names],
        }
        slot = self.defs["Plugins"]["properties"][family]
        by_name = {"enum": names + (["none"] if family == "inspection" else []), "type": "string"}
        ref = {"description": f"the {family} plugin's name, or {{name: ..., config: {{...}}}}",
               "oneOf": [by_name, _ref(choice)]}
        if "anyOf" in slot:  # optional slot: [ref, null]
            slot["anyOf"] = [ref, {"type": "null"}]
        else:
            slot.pop("oneOf", None)
            slot.update(ref)

    # ------------------------------------------------------------------ backend

    def backend(self) -> None:
        configs = self.configs("backends")
        names = sorted(configs)
        branches = []
        for name in names:
            definition = f"BackendChoice.{name}"
            self.add(configs[name], definition)
            body = self.defs[definition]
            body["properties"] = {"kind": {"const": name}, **body.get("properties", {})}
            body["required"] = ["kind", *body.get("required", [])]
            body["additionalProperties"] = False
            body["title"] = f"backend {name}"
            branches.append({"if": {"properties": {"kind": {"const": name}}, "required": ["kind"]},
                             "then": _ref(f"BackendChoice.{name}")})
        choice = self.defs["BackendChoice"]
        choice["properties"]["kind"]["enum"] = names
        choice["allOf"] = branches

    # ------------------------------------------------------------------ tree

    def tree(self) -> None:
        from .tree.node_attrs import SUBTREE  # noqa: PLC0415
        from .tree.nodes import NODE_TYPES  # noqa: PLC0415

        node, condition = _ref(TREE_NODE), _ref(TREE_CONDITION)
        kinds: dict[str, Any] = {}
        for kind, node_type in NODE_TYPES.items():
            attrs = node_type.attrs.model_json_schema()
            props = attrs["properties"]
            for key, item in (("children", node), ("conditions", condition)):
                if key in props:
                    props[key] = {**props[key], "items": item, "type": "array"}
                    props[key].pop("title", None)
            if "child" in props:
                props["child"] = {**node, "description": "the decorated node"}
            attrs["description"] = node_type.summary
            attrs["title"] = kind
            self.defs[f"{TREE_NODE}.{kind}"] = attrs
            kinds[kind] = _ref(f"{TREE_NODE}.{kind}")
        kinds[SUBTREE] = {"description": "a named subtree of tree.subtrees", "type": "string"}
        bare, conditions = [], {}
        for name, cls in self.members("behaviours").items():
            if name in kinds:  # a composite or decorator of that name wins in the parser too
                continue
            kinds[name], optional = self.leaf(name, cls)
            if optional:
                bare.append(name)
            if getattr(cls, "condition", False):
                conditions[name] = kinds[name]
        self.defs[TREE_NODE] = _one_key(
            "a node: a leaf name, or one mapping {Type: attributes} (a composite, a decorator, Subtree: NAME, or a "
            "leaf with its parameters, name and ports)", bare, kinds)
        self.defs[TREE_CONDITION] = _one_key(
            "a condition leaf (an EternalGuard's check): its name, or {Leaf: parameters}",
            [n for n in bare if n in conditions], conditions)
        section = self.defs["TreeSection"]["properties"]
        section["root"] = {**node, "description": section["root"].get("description", "the root node")}
        section["subtrees"] = {**section["subtrees"], "additionalProperties": node}

    def leaf(self, name: str, cls: Any) -> tuple[dict[str, Any], bool]:
        """The attributes of a leaf node (its Config's fields, name, ports) and whether all are optional."""
        definition = f"{TREE_NODE}.leaf.{name}"
        self.add(getattr(cls, "Config", None), definition)
        body = self.defs[definition]
        ports = cls.port_names() if hasattr(cls, "port_names") else []
        props = {"name": {"description": "shown in displays and reports; default: the leaf's type", "type": "string"},
                 **body.get("properties", {})}
        props["ports"] = {"additionalProperties": False, "description": "port -> blackboard key (remapping)",
                          "properties": {p: {"pattern": "^/", "type": "string"} for p in ports},
                          "type": "object"}
        body["properties"] = props
        body["additionalProperties"] = False
        body["title"] = name
        summary = getattr(cls, "summary", "")
        if summary:
            body["description"] = summary
        required = bool(body.get("required"))
        if required:
            return _ref(definition), False
        return {"anyOf": [_ref(definition), {"type": "null"}]}, True
