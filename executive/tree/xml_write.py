"""Any built tree written as BehaviorTree.CPP v4 XML (``earthcut tree MISSION --format xml``).

The tree is written from its YAML tree document (:func:`~.serialise.tree_document`), node
for node: each subtree once as a ``<BehaviorTree>``, used by ``<SubTree ID>``; a leaf's
parameters that differ from their defaults as attributes, its remapped ports as
``port="{key}"``. :mod:`.xml_read` reads it back to the same tree; with
``models=True`` the file ends with the ``<TreeNodesModel>`` of every registered node
(:mod:`.nodes_model`), so that Groot2 shows earthcut's nodes with their ports.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

from py_trees.behaviour import Behaviour

from ..registry import Registry
from .node_attrs import SUBTREE
from .nodes import NODE_TYPES
from .serialise import tree_document
from .xml_names import KEY_ATTRIBUTES, SUBTREE_TAG, XML_TAG
from .xml_values import key_text, value_text

#: the ID of the main <BehaviorTree> (another where a subtree has that name)
MAIN_TREE = "MainTree"


def _element(node: Any) -> ET.Element:
    if isinstance(node, str):
        return ET.Element(node)
    (kind, attrs), = node.items()
    if kind == SUBTREE:
        return ET.Element(SUBTREE_TAG, {"ID": attrs})
    attrs = dict(attrs or {})
    if kind not in NODE_TYPES:  # a leaf: parameters, then ports as keys
        ports = attrs.pop("ports", {})
        element = ET.Element(kind, _attributes(attrs))
        for port, key in ports.items():
            element.set(port, key_text(key))
        return element
    children = attrs.pop("children", None) or []
    conditions = attrs.pop("conditions", None) or []
    child = attrs.pop("child", None)
    keys = {k: key_text(attrs.pop(k)) for k in KEY_ATTRIBUTES.get(kind, ()) if k in attrs}
    element = ET.Element(XML_TAG[kind], {**_attributes(attrs), **keys})
    for sub in [*children, *conditions, *([child] if child is not None else [])]:  # a guard's child comes last
        element.append(_element(sub))
    return element


def _attributes(attrs: dict[str, Any]) -> dict[str, str]:
    return {k: (v if k == "name" else value_text(v)) for k, v in attrs.items()}


def document_xml(document: dict[str, Any], models: ET.Element | None = None) -> str:
    """A tree document (``{root:, subtrees:}``) as BehaviorTree.CPP v4 XML text."""
    subtrees = document.get("subtrees") or {}
    main = MAIN_TREE
    while main in subtrees:
        main += "_"
    root = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": main})
    for tree_id, node in [(main, document["root"]), *subtrees.items()]:
        tree = ET.SubElement(root, "BehaviorTree", {"ID": tree_id})
        tree.append(_element(node))
    if models is not None:
        root.append(models)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def tree_xml(root: Behaviour, registry: Registry | None = None, models: bool = True) -> str:
    """A built tree as BehaviorTree.CPP v4 XML, with the node models of ``registry``'s nodes when ``models``."""
    from .nodes_model import tree_nodes_model  # noqa: PLC0415 - loads every registered leaf

    return document_xml(tree_document(root), tree_nodes_model(registry) if models else None)
