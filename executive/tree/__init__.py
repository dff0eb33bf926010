"""The task tree: YAML and BehaviorTree.CPP XML formats, default excavation tree, builder, wiring check,
serialisation, display, stop."""

from .build import BuiltTree, UnbuiltLeaf, build_tree
from .default import default_tree_document
from .parse import parse_tree
from .serialise import describe, tree_document, tree_yaml
from .spec import NodeSpec
from .stop import stop_tree
from .wiring import check_wiring
from .xml_read import parse_xml_tree, read_xml_tree
from .xml_write import tree_xml

__all__ = ["BuiltTree", "NodeSpec", "UnbuiltLeaf", "build_tree", "default_tree_document", "describe",
           "parse_tree", "stop_tree", "tree_document", "tree_yaml", "check_wiring", "parse_xml_tree", "read_xml_tree",
           "tree_xml"]
