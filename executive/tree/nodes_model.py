"""The ``<TreeNodesModel>`` of every registered node, as Groot2 reads it.

Each leaf is an ``<Action>`` (a ``<Condition>`` for a check), each composite a
``<Control>`` and each decorator a ``<Decorator>``; its ports are ``<input_port>`` /
``<output_port>`` elements with a type, a default (a leaf port's default blackboard key,
``{/mission/roi}``; a parameter's default value, in file units) and the description as
text. A leaf's parameters are input ports with literal values, as BehaviorTree.CPP
models them. Gathered from the classes themselves (:mod:`..leaf_reference`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

from pydantic import BaseModel

from ..leaf_reference import parameters, reference
from ..registry import Registry, default_registry
from .nodes import NODE_TYPES
from .serialise import file_values
from .xml_names import KEY_ATTRIBUTES, XML_TAG
from .xml_values import key_text, value_text

_STRUCTURE = ("name", "children", "child", "conditions")


def _defaults(model: type[BaseModel]) -> dict[str, Any]:
    """A model's defaults in file units (degrees), for the fields that have one."""
    required = {name: None for name, info in model.model_fields.items() if info.is_required()}
    try:  # validated where it can be (degrees are converted by validation), else the defaults as declared
        values = file_values(model.model_construct(**required) if required else model())
    except Exception:  # noqa: BLE001 - a default that cannot be written: none shown
        return {}
    return {name: value for name, value in values.items() if name not in required}


def _port(parent: ET.Element, direction: str, name: str, type_name: str, default: str | None,
          description: str) -> None:
    attrs = {"name": name, "type": type_name}
    if default is not None:
        attrs["default"] = default
    ET.SubElement(parent, f"{direction}_port", attrs).text = description or None


def _parameters(parent: ET.Element, model: type[BaseModel], skip: tuple[str, ...] = (),
                keys: tuple[str, ...] = ()) -> None:
    defaults = _defaults(model)
    for info in parameters(model):
        if info.name in skip:
            continue
        default = None if info.required or info.name not in defaults else defaults[info.name]
        direction = "output" if info.name == "target" and keys else "input"  # ForEach writes its target
        text = key_text(default) if info.name in keys and default is not None else (
            None if default is None else value_text(default))
        _port(parent, direction, info.name, info.type, text, info.description)


def tree_nodes_model(registry: Registry | None = None) -> ET.Element:
    """``<TreeNodesModel>`` of the composites, decorators and registered leaves (those that load)."""
    registry = registry or default_registry()
    model = ET.Element("TreeNodesModel")
    for kind, node_type in NODE_TYPES.items():
        category = "Control" if node_type.is_composite or kind == "EternalGuard" else "Decorator"
        element = ET.SubElement(model, category, {"ID": XML_TAG[kind]})
        _parameters(element, node_type.attrs, _STRUCTURE, KEY_ATTRIBUTES.get(kind, ()))
    for leaf in sorted(reference(registry).leaves, key=lambda leaf: leaf.name):
        cls = registry.load("behaviours", leaf.name)
        element = ET.SubElement(model, "Condition" if leaf.condition else "Action", {"ID": leaf.name})
        for port in leaf.ports:
            _port(element, "input" if port.access == "read" else "output", port.name, _port_type(cls, port.name),
                  key_text(port.key), port.description)
        _parameters(element, cls.Config)
    return model


def nodes_model_xml(registry: Registry | None = None) -> str:
    """A file of node models alone (``earthcut leaves --format groot``): what Groot2's "load palette" imports
    to show earthcut's nodes with their ports and parameters before any tree uses them."""
    root = ET.Element("root", {"BTCPP_format": "4"})
    root.append(tree_nodes_model(registry))
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _port_type(cls: Any, port: str) -> str:
    """The declared data type of a leaf's port, by name (``Any`` where it declares none)."""
    data_type = cls.get_port_type(port)
    if data_type in (Any, object):  # a port that takes any value
        return "Any"
    return getattr(data_type, "__name__", None) or str(data_type).replace("typing.", "")
