"""A built tree back to the YAML tree format, read from the py_trees behaviours themselves.

:func:`describe` gives each node's type, name, parameters (in file units: degrees
back from radians) and children; :func:`tree_document` writes the same as a ``tree:``
section, with expanded subtrees written back as references. ``earthcut tree --format
yaml`` prints it, so an author can start from the default tree and edit it.
"""

from __future__ import annotations

import math
import types
import typing
from pathlib import Path
from typing import Any

import yaml
from py_trees.behaviour import Behaviour
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from earthcut.behaviours.flow import ConditionGuard
from earthcut.behaviours.leaf import Leaf

from .node_attrs import SUBTREE
from .nodes import NodeType, node_type_of


def _is_degrees(info: FieldInfo | Any) -> bool:
    extra = getattr(info, "json_schema_extra", None)
    if isinstance(extra, dict) and extra.get("unit") == "deg":
        return True
    # an optional angle: ``degrees(...) | None``
    annotation = getattr(info, "annotation", None) if isinstance(info, FieldInfo) else None
    return typing.get_origin(annotation) in (typing.Union, types.UnionType) and any(
        _annotation_is_degrees(arg) for arg in typing.get_args(annotation))


def _annotation_is_degrees(annotation: Any) -> bool:
    if typing.get_origin(annotation) is typing.Annotated:
        return any(_is_degrees(m) for m in typing.get_args(annotation)[1:])
    return False


def _number(value: float) -> float | int:
    rounded = float(f"{value:.12g}")
    return int(rounded) if rounded.is_integer() and abs(rounded) < 1e15 else rounded


def _file_value(value: Any, degrees: bool, annotation: Any = None) -> Any:
    if isinstance(value, BaseModel):
        return file_values(value)
    if isinstance(value, (tuple, list)):
        args = typing.get_args(annotation) if annotation is not None else ()
        return [_file_value(v, degrees or (i < len(args) and _annotation_is_degrees(args[i])))
                for i, v in enumerate(value)]
    if isinstance(value, float):
        return _number(math.degrees(value) if degrees else value)
    if isinstance(value, Path):
        return str(value)
    return value


def file_values(config: BaseModel, *, only_changed: bool = False) -> dict[str, Any]:
    """A config model's fields as written in a file (degrees, lists), optionally only non-defaults."""
    out: dict[str, Any] = {}
    for name, info in type(config).model_fields.items():
        value = _file_value(getattr(config, name), _is_degrees(info), info.annotation)
        if only_changed and not info.is_required():
            default = info.get_default(call_default_factory=True)
            default = file_values(default) if isinstance(default, BaseModel) else _file_value(default, False)
            if default == value:
                continue
        out[info.alias or name] = value
    return out


def _node_type(node: Behaviour) -> NodeType:
    node_type = node_type_of(node)
    if node_type is None:
        raise TypeError(f"{node.name!r} is a {type(node).__name__}, which the YAML tree format does not know")
    return node_type


def _remapped_ports(leaf: Leaf) -> dict[str, str]:
    defaults = {port: spec.key for port, spec in type(leaf).all_ports().items()}
    return {port: key for port, key in leaf.ports.items() if defaults.get(port) != key}


def _flow_children(node: Behaviour) -> tuple[list[Behaviour], list[Behaviour]]:
    if isinstance(node, ConditionGuard):
        return [node.decorated], list(node.conditions)
    return list(node.children), []


def describe(node: Behaviour) -> dict[str, Any]:
    """Type, name, parameters (file units) and children of a built node, recursively."""
    if isinstance(node, Leaf):
        return {"type": node.kind, "name": node.name, "params": file_values(node.config),
                "ports": dict(node.ports), "children": [], "conditions": []}
    node_type = _node_type(node)
    children, conditions = _flow_children(node)
    return {"type": node_type.name, "name": node.name, "params": node_type.read(node),
            "children": [describe(c) for c in children], "conditions": [describe(c) for c in conditions]}


def tree_document(root: Behaviour) -> dict[str, Any]:
    """The ``tree:`` section that builds ``root`` again."""
    subtrees: dict[str, Any] = {}
    document = {"root": _document(root, subtrees, top=True)}
    if subtrees:
        document["subtrees"] = subtrees
    return document


def _document(node: Behaviour, subtrees: dict[str, Any], top: bool = False) -> Any:
    ref = getattr(node, "earthcut_subtree", None)
    if ref and not top:
        if ref not in subtrees:
            subtrees[ref] = None  # reserve the place: definitions appear in the order first used
            subtrees[ref] = _document(node, subtrees, top=True)
        return {SUBTREE: ref}
    if isinstance(node, Leaf):
        params = file_values(node.config, only_changed=True)
        ports = _remapped_ports(node)
        if node.name != type(node).default_name():
            params = {"name": node.name, **params}
        if ports:
            params["ports"] = ports
        return {node.kind: params} if params else node.kind
    node_type = _node_type(node)
    attrs: dict[str, Any] = {}
    if node.name != node_type.name:
        attrs["name"] = node.name
    attrs.update(node_type.read(node))
    children, conditions = _flow_children(node)
    if conditions:
        attrs["conditions"] = [_document(c, subtrees) for c in conditions]
    if node_type.is_composite:
        attrs["children"] = [_document(c, subtrees) for c in children]
    else:
        attrs["child"] = _document(children[0], subtrees)
    return {node_type.name: attrs}


def tree_yaml(root: Behaviour) -> str:
    """:func:`tree_document` as YAML text, ready to paste under ``tree:``."""
    return yaml.safe_dump({"tree": tree_document(root)}, sort_keys=False, default_flow_style=False, width=100)

