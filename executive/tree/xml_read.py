"""BehaviorTree.CPP v4 XML trees read into the YAML tree format's document, every mistake located.

An XML tree is translated element by element into the document a ``tree:`` section
holds (``{root:, subtrees:}``), with the line and column of each element and attribute
as its marks; :class:`~.parse.TreeParser` then checks it exactly as it checks YAML
(node types with did-you-mean, leaf parameters against their ``Config``, ports), so a
mistake in either format reads ``FILE:LINE:COL: path: message``.

The XML side follows BehaviorTree.CPP and py_trees' parser (:mod:`py_trees.parsers`):

* ``<root main_tree_to_execute="ID">`` holds ``<BehaviorTree ID>`` elements, each with one
  root node; ``<TreeNodesModel>`` (Groot2's node models) is skipped;
* a node's tag is its type; ``name`` its name; an attribute in braces is a port
  (``target="{/mission/base_location}"``), any other a parameter (YAML flow text);
* ``<SubTree ID="X" port="{key}"/>`` uses subtree X with its ports remapped: a key without
  a leading ``/`` is looked up in the enclosing subtree's remappings, else it is local to
  the subtree's namespace (``/NAME/key``), as py_trees' parser scopes it; ``{/abs/key}``
  (or BehaviorTree.CPP's ``{@key}``) is the global key. Each distinct remapping of a
  subtree becomes its own subtree of the document (``X``, ``X#2``, ...);
* ``<include path="subtrees/drive.xml"/>`` (BehaviorTree.CPP v4; py_trees' ``<Import src>`` and
  ``<Include file>`` too), a direct child of ``<root>``, makes the included file's ``<BehaviorTree>``
  elements known as if written here (:mod:`.xml_include` says the rules); a mistake in an included
  file is located in it (the document's marks carry their files: :class:`~.xml_source.Mark`, which
  :meth:`LocatedData.locate <earthcut.model.yamlfile.LocatedData.locate>` honours).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from py_trees.parsers.behaviour_tree_xml import get_absolute_reference

from earthcut.model.yamlfile import ConfigError, DataPath, Located, LocatedData

from ..registry import Registry
from .node_attrs import FLOW_NODES, is_composite
from .parse import MAX_TREE_NODES, parse_tree
from .spec import NodeSpec
from .xml_names import KEY_ATTRIBUTES, SUBTREE_ATTRIBUTES, SUBTREE_TAG, TYPE_OF_TAG
from .xml_include import tree_files
from .xml_source import Position, XmlElement, parse_xml, read_xml
from .xml_values import flow_value, is_key_text, key_of, text_value



@dataclass(frozen=True)
class _Scope:
    """Where keys resolve: the subtree instance's namespace and its port remappings (name -> absolute key)."""

    namespace: str = "/"
    remaps: dict[str, str] = field(default_factory=dict)


class _Reader:
    def __init__(self, root: XmlElement, file: str):
        self.root = root
        self.file = file
        self.errors: list[Located] = []
        self.key_marks: dict[DataPath, Position] = {}
        self.value_marks: dict[DataPath, Position] = {}
        self.trees: dict[str, XmlElement] = {}  # every <BehaviorTree>, this file's and its includes'
        self.own: list[str] = []  # the IDs of this file's own
        self.subtrees: dict[str, Any] = {}  # document subtree name -> its root node
        self.variants: dict[str, list[str]] = {}  # BehaviorTree ID -> its document subtree names
        self.count = 0

    # ------------------------------------------------------------------ helpers

    def error(self, position: Position, path: DataPath, message: str) -> None:
        """A message at ``position`` (a :class:`~.xml_source.Mark`: in the file it carries)."""
        self.errors.append(Located(getattr(position, "file", self.file), position[0], position[1], path, message))

    def mark(self, path: DataPath, position: Position) -> None:
        self.key_marks.setdefault(path, position)
        self.value_marks.setdefault(path, position)

    def resolve(self, text: str, scope: _Scope, position: Position, path: DataPath) -> str | None:
        """The absolute blackboard key an attribute in braces names."""
        name = key_of(text)
        if name.startswith("/"):
            return name
        if name.startswith("@"):  # BehaviorTree.CPP v4: the root blackboard
            return "/" + name[1:].lstrip("/")
        if name in scope.remaps:
            return scope.remaps[name]
        return get_absolute_reference(name, scope.namespace)

    def is_key(self, text: str, position: Position, path: DataPath) -> bool | None:
        try:
            return is_key_text(text)
        except ValueError:
            self.error(position, path, f"malformed blackboard key {text!r}: write one key in braces, {{/mission/x}}")
            return None

    # ------------------------------------------------------------------ document

    def read(self) -> LocatedData:
        root = self.root
        if root.tag != "root":
            self.error(root.position, (), f"a BehaviorTree.CPP tree file has one <root> element (found <{root.tag}>)")
            raise ConfigError(self.errors)
        found = tree_files(root, self.file)  # this file's <BehaviorTree>s and those of the files it includes
        self.errors.extend(found.errors)
        self.trees, self.own = found.trees, found.own
        main = self._main()
        tree: dict[str, Any] = {}
        if main is not None:
            self.mark(("tree",), self.trees[main].position)
            tree["root"] = self.body(self.trees[main], ("tree", "root"), _Scope(), (main,))
        if self.errors:
            raise ConfigError(self.errors)
        if self.subtrees:
            tree["subtrees"] = self.subtrees
        return LocatedData(self.file, {"tree": tree}, self.key_marks, self.value_marks)

    def _main(self) -> str | None:
        main = self.root.attrib.get("main_tree_to_execute")
        if main is None:
            if len(self.own) == 1:  # the file's own tree; those of the files it includes are its subtrees
                return self.own[0]
            self.error(self.root.position, (), "main_tree_to_execute is needed: the file has "
                                               f"{len(self.own)} <BehaviorTree> elements" if self.own else
                       "the file has no <BehaviorTree>")
            return None
        if main not in self.trees:
            self.error(self.root.attr_position("main_tree_to_execute"), (), self._unknown_tree(main))
            return None
        return main

    def _unknown_tree(self, tree_id: str) -> str:
        message = f"no <BehaviorTree> has the ID {tree_id!r}"
        close = difflib.get_close_matches(tree_id, list(self.trees), n=1, cutoff=0.6)
        if close:
            return message + f"; did you mean {close[0]!r}?"
        if any(tree.file != self.file for tree in self.trees.values()):
            return message + f"; the file and those it includes have {', '.join(self.trees)}"
        return message + (f"; the file has {', '.join(self.trees)}" if self.trees else "")

    def body(self, tree: XmlElement, path: DataPath, scope: _Scope, stack: tuple[str, ...]) -> Any:
        """The one root node of a <BehaviorTree>."""
        if len(tree.children) != 1:
            self.error(tree.position, path, f"<BehaviorTree ID={tree.attrib.get('ID')!r}> holds one root node "
                                            f"(found {len(tree.children)})")
            return None
        return self.node(tree.children[0], path, scope, stack)

    # ------------------------------------------------------------------ nodes

    def node(self, element: XmlElement, path: DataPath, scope: _Scope, stack: tuple[str, ...]) -> Any:
        self.count += 1
        if self.count > MAX_TREE_NODES:
            if self.count == MAX_TREE_NODES + 1:
                self.error(element.position, path, f"the tree has more than {MAX_TREE_NODES:,} nodes once its "
                                                   f"subtrees are expanded; at most {MAX_TREE_NODES:,}")
            return None
        self.mark(path, element.position)
        if element.tag == SUBTREE_TAG:
            return self.subtree(element, path, scope, stack)
        if element.tag in TYPE_OF_TAG:
            return self.flow(element, path, scope, stack)
        return self.leaf(element, path, scope)

    def leaf(self, element: XmlElement, path: DataPath, scope: _Scope) -> Any:
        kind = element.tag
        attrs_path = path + (kind,)
        self.mark(attrs_path, element.position)
        attrs: dict[str, Any] = {}
        ports: dict[str, str] = {}
        for name, text in element.attrib.items():
            position = element.attr_position(name)
            if name == "name":
                attrs["name"] = text
                self.mark(attrs_path + ("name",), position)
                continue
            key = self.is_key(text, position, attrs_path + (name,))
            if key:
                self.mark(attrs_path + ("ports", name), position)
                resolved = self.resolve(text, scope, position, attrs_path + ("ports", name))
                if resolved is not None:
                    ports[name] = resolved
            elif key is not None:
                self.mark(attrs_path + (name,), position)
                attrs[name] = text_value(text)
        if element.children:
            close = difflib.get_close_matches(kind, [*TYPE_OF_TAG, SUBTREE_TAG], n=1, cutoff=0.6)
            if close:
                self.error(element.position, attrs_path, f"unknown node type {kind!r}; did you mean {close[0]!r}?")
            else:
                self.error(element.children[0].position, attrs_path,
                           f"{kind} is not a composite or decorator: it has no children")
        if ports:
            self.mark(attrs_path + ("ports",), element.position)
            attrs["ports"] = ports
        return {kind: attrs} if attrs else kind

    def flow(self, element: XmlElement, path: DataPath, scope: _Scope, stack: tuple[str, ...]) -> Any:
        kind = TYPE_OF_TAG[element.tag]
        attrs_path = path + (kind,)
        self.mark(attrs_path, element.position)
        attrs: dict[str, Any] = {}
        for name, text in element.attrib.items():
            position = element.attr_position(name)
            self.mark(attrs_path + (name,), position)
            if name == "name":
                attrs[name] = text
            elif name in KEY_ATTRIBUTES.get(kind, ()) and self.is_key(text, position, attrs_path + (name,)):
                attrs[name] = self.resolve(text, scope, position, attrs_path + (name,))
            else:  # YAML text; Parallel's selected also a name, or names;separated;so
                attrs[name] = flow_value(name, text)
        children = element.children
        if is_composite(FLOW_NODES[kind]):
            self.mark(attrs_path + ("children",), element.position)
            attrs["children"] = [self.node(c, attrs_path + ("children", i), scope, stack)
                                 for i, c in enumerate(children)]
        elif kind == "EternalGuard":
            if len(children) < 2:
                self.error(element.position, attrs_path, f"{element.tag}'s children are its condition leaves, then "
                                                         f"the guarded node last (found {len(children)} children)")
                return None
            self.mark(attrs_path + ("conditions",), element.position)
            attrs["conditions"] = [self.node(c, attrs_path + ("conditions", i), scope, stack)
                                   for i, c in enumerate(children[:-1])]
            attrs["child"] = self.node(children[-1], attrs_path + ("child",), scope, stack)
        else:
            if len(children) != 1:
                self.error(element.position, attrs_path,
                           f"{element.tag} decorates one node (found {len(children)} children)")
                return None
            attrs["child"] = self.node(children[0], attrs_path + ("child",), scope, stack)
        return {kind: attrs}

    def subtree(self, element: XmlElement, path: DataPath, scope: _Scope, stack: tuple[str, ...]) -> Any:
        tree_id = element.attrib.get("ID")
        if not tree_id:
            self.error(element.position, path, "a <SubTree> needs the ID of the <BehaviorTree> it uses")
            return None
        id_position = element.attr_position("ID")
        if tree_id not in self.trees:
            self.error(id_position, path + ("Subtree",), self._unknown_tree(tree_id))
            return None
        if tree_id in stack:
            cycle = " -> ".join((*stack[stack.index(tree_id):], tree_id))
            self.error(id_position, path + ("Subtree",), f"subtree {tree_id!r} contains itself ({cycle})")
            return None
        definition = self.trees[tree_id]
        remaps: dict[str, str] = {}
        for source, items in ((definition, definition.attrib), (element, element.attrib)):
            for name, text in items.items():
                if name in SUBTREE_ATTRIBUTES:
                    continue
                position = source.attr_position(name)
                key = self.is_key(text, position, path + ("Subtree", name))
                if key is None:
                    continue
                if not key:
                    self.error(position, path + ("Subtree", name), f"a subtree's port maps to a blackboard key: "
                                                                   f"write {{key}} (got {text!r})")
                    continue
                resolved = self.resolve(text, scope, position, path + ("Subtree", name))
                if resolved is not None:
                    remaps[name] = resolved
        if element.attrib.get("_autoremap", "false").strip().lower() == "true":
            inner = _Scope(scope.namespace, {**scope.remaps, **remaps})
        else:
            inner = _Scope(get_absolute_reference(element.attrib.get("name", tree_id), scope.namespace), remaps)
        self.mark(path + ("Subtree",), id_position)
        return {"Subtree": self._variant(tree_id, definition, inner, stack + (tree_id,))}

    def _variant(self, tree_id: str, definition: XmlElement, scope: _Scope, stack: tuple[str, ...]) -> str:
        """The document subtree for this use of ``tree_id``: an existing one where it reads the same."""
        names = self.variants.setdefault(tree_id, [])
        name = tree_id if not names else f"{tree_id}#{len(names) + 1}"
        self.key_marks.setdefault(("tree", "subtrees", name), definition.position)
        node = self.body(definition, ("tree", "subtrees", name), scope, stack)
        for existing in names:
            if self.subtrees[existing] == node:
                return existing
        names.append(name)
        self.subtrees[name] = node
        return name


def xml_tree_source(root: XmlElement, file: str) -> LocatedData:
    """The tree document (``{tree: {root:, subtrees:}}``) of an XML tree, with marks; ConfigError if the XML's
    structure is wrong (the nodes themselves are checked by :func:`~.parse.parse_tree`)."""
    return _Reader(root, file).read()


def parse_xml_tree(text: str, file: str, registry: Registry) -> NodeSpec:
    """Parse XML text of a tree into a :class:`NodeSpec`; :class:`ConfigError` with located messages."""
    return parse_tree(xml_tree_source(parse_xml(text, file), file), ("tree",), registry)


def read_xml_tree(path: str | Path, registry: Registry) -> NodeSpec:
    """Read and parse an XML tree file."""
    return parse_tree(xml_tree_source(read_xml(path), str(path)), ("tree",), registry)
