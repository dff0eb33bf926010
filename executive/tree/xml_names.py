"""How the node types of the YAML tree format are spelled in BehaviorTree.CPP's XML.

Most keep their names; a Selector is a ``Fallback`` (BehaviorTree.CPP's name, which
py_trees' XML parser reads too; ``Selector`` is read as well). An EternalGuard's
children are its condition leaves, then the guarded node last. ForEach's ``source``
and ``target`` are blackboard keys, written ``{key}`` like a leaf's ports.
"""

from __future__ import annotations

from .node_attrs import FLOW_NODES

#: the XML tag of a node type
XML_TAG: dict[str, str] = {name: {"Selector": "Fallback"}.get(name, name) for name in FLOW_NODES}
#: node type of each tag read (both spellings of a Selector)
TYPE_OF_TAG: dict[str, str] = {**{tag: name for name, tag in XML_TAG.items()}, **{name: name for name in FLOW_NODES}}
#: attributes of a node type that are blackboard keys
KEY_ATTRIBUTES: dict[str, tuple[str, ...]] = {"ForEach": ("source", "target")}
#: a subtree used in a tree (BehaviorTree.CPP's tag)
SUBTREE_TAG = "SubTree"
#: attributes of <SubTree> that are not port remappings
SUBTREE_ATTRIBUTES = ("ID", "name", "_autoremap")
