"""Showing a tree to a person: an indented text tree (unicode or ascii) or Graphviz dot.

py_trees' own text display shows names only; this one adds what an author needs to
read the task: each node's type and parameters, the subtree it comes from, and which
leaves are not built yet.
"""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from earthcut.behaviours.flow import ConditionGuard
from earthcut.behaviours.leaf import Leaf

from .nodes import node_type_of
from .serialise import file_values

_BRANCHES = {
    "unicode": ("├── ", "└── ", "│   ", "    "),
    "ascii": ("|-- ", "`-- ", "|   ", "    "),
}


def _symbol(node: Behaviour, symbols: dict[Any, str]) -> str:
    if isinstance(node, py_trees.composites.Parallel):
        return symbols["parallel"]
    if isinstance(node, py_trees.decorators.Decorator):
        return symbols["decorator"]
    if isinstance(node, py_trees.composites.Sequence):
        return symbols["sequence_with_memory" if node.memory else "sequence_without_memory"]
    if isinstance(node, py_trees.composites.Selector):
        return symbols["selector_with_memory" if node.memory else "selector_without_memory"]
    return symbols["behaviour"]


def _format(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_format(v)}" for k, v in value.items()) + "}"
    return f"{value:g}" if isinstance(value, float) else str(value)


def describe_line(node: Behaviour) -> str:
    """``name  (Type, param=value, ...)`` for one node."""
    if isinstance(node, Leaf):
        details = [node.kind] if node.kind != node.name.rstrip("?") else []
        details += [f"{k}={_format(v)}" for k, v in file_values(node.config, only_changed=True).items()]
        text = node.name + (f"  ({', '.join(details)})" if details else "")
        if not type(node).built():
            text += f"  -- not built yet ({type(node).issue})"
        return text
    node_type = node_type_of(node)
    kind = node_type.name if node_type else type(node).__name__
    params = node_type.read(node) if node_type else {}
    details = [kind] + [f"{k}={_format(v)}" for k, v in params.items()]
    if hasattr(node, "earthcut_num_failures"):  # a count that follows the mission: say what it is now
        details[-1] += f" ({node.num_failures})"
    if isinstance(node, ConditionGuard):
        details.append("conditions first, then the guarded child")
    ref = getattr(node, "earthcut_subtree", None)
    text = f"{node.name}  ({', '.join(details)})"
    return text + (f"  [subtree {ref}]" if ref else "")


def default_style() -> str:
    """``unicode`` where the terminal can show it, else ``ascii``."""
    return "unicode" if py_trees.console.has_unicode() else "ascii"


def text_tree(root: Behaviour, style: str = "unicode") -> str:
    """The tree as indented text with py_trees' node symbols."""
    symbols = py_trees.display.unicode_symbols if style == "unicode" else py_trees.display.ascii_symbols
    tee, elbow, pipe, blank = _BRANCHES[style]
    lines = [f"{_symbol(root, symbols)} {describe_line(root)}"]

    def walk(node: Behaviour, prefix: str) -> None:
        for i, child in enumerate(node.children):
            last = i == len(node.children) - 1
            lines.append(f"{prefix}{elbow if last else tee}{_symbol(child, symbols)} {describe_line(child)}")
            walk(child, prefix + (blank if last else pipe))

    walk(root, "")
    return "\n".join(lines) + "\n"


#: Graphviz shape and fill per kind of node (py_trees' own colours), and for a leaf not built yet
_DOT_STYLE = {
    "parallel": ("parallelogram", "gold"), "sequence": ("box", "orange"), "selector": ("octagon", "cyan"),
    "decorator": ("ellipse", "ghostwhite"), "leaf": ("ellipse", "gray"), "unbuilt": ("ellipse", "mistyrose"),
}


def _dot_kind(node: Behaviour) -> str:
    if isinstance(node, Leaf):
        return "leaf" if type(node).built() else "unbuilt"
    for kind, cls in (("parallel", py_trees.composites.Parallel), ("decorator", py_trees.decorators.Decorator),
                      ("sequence", py_trees.composites.Sequence), ("selector", py_trees.composites.Selector)):
        if isinstance(node, cls):
            return kind
    return "leaf"


def _dot_label(node: Behaviour) -> str:
    """The node's text-tree line as a quoted dot label, one part a line (name, details, subtree, not built)."""
    parts = describe_line(node).replace("  -- ", "\n").replace("  (", "\n(").replace("  [", "\n[").split("\n")
    escaped = [part.replace("\\", "\\\\").replace('"', '\\"') for part in parts]
    return '"' + "\\n".join(escaped) + '"'


def dot_tree(root: Behaviour, name: str = "tree") -> str:
    """Graphviz dot source of the tree, the graph named ``name`` (the mission's): every node labelled as the text
    tree shows it (type, parameters, subtree), decorators drawn apart from the leaves, leaves not built yet
    dashed and saying so."""
    title = name.replace("\\", "\\\\").replace('"', '\\"')
    lines = [f'digraph "{title}" {{', "  ordering=out;", '  node [fontname="Helvetica", fontsize=9, style=filled];']
    ids: dict[int, str] = {}

    def walk(node: Behaviour) -> None:
        ids[id(node)] = node_id = f"n{len(ids)}"
        kind = _dot_kind(node)
        shape, fill = _DOT_STYLE[kind]
        style = ', style="filled,dashed", color=red' if kind == "unbuilt" else ""
        lines.append(f"  {node_id} [label={_dot_label(node)}, shape={shape}, fillcolor={fill}{style}];")
        for child in node.children:
            walk(child)
            lines.append(f"  {node_id} -> {ids[id(child)]};")

    walk(root)
    lines.append("}")
    return "\n".join(lines) + "\n"
