"""The task tree: YAML and BehaviorTree.CPP XML formats, default excavation tree, builder, wiring check,
serialisation, display, stop.

Each name is imported from its submodule when first read (PEP 562): checking a mission with a
YAML tree (``earthcut validate``) then imports neither the XML reader nor the writer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from earthcut.model.lazy import lazy_exports

#: exported name -> the submodule that defines it
_MODULE_OF = {
    "BuiltTree": "build", "UnbuiltLeaf": "declared", "build_tree": "build",
    "default_tree_document": "default",
    "parse_tree": "parse",
    "describe": "serialise", "tree_document": "serialise", "tree_yaml": "serialise",
    "NodeSpec": "spec",
    "stop_tree": "stop",
    "check_wiring": "wiring",
    "parse_xml_tree": "xml_read", "read_xml_tree": "xml_read",
    "tree_xml": "xml_write",
}

__all__ = ["BuiltTree", "NodeSpec", "UnbuiltLeaf", "build_tree", "check_wiring", "default_tree_document", "describe",
           "parse_tree", "parse_xml_tree", "read_xml_tree", "stop_tree", "tree_document", "tree_xml", "tree_yaml"]


__getattr__, __dir__ = lazy_exports(__name__, _MODULE_OF)

if TYPE_CHECKING:
    from .build import BuiltTree, build_tree
    from .declared import UnbuiltLeaf
    from .default import default_tree_document
    from .parse import parse_tree
    from .serialise import describe, tree_document, tree_yaml
    from .spec import NodeSpec
    from .stop import stop_tree
    from .wiring import check_wiring
    from .xml_read import parse_xml_tree, read_xml_tree
    from .xml_write import tree_xml
