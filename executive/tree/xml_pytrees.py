"""A BehaviorTree.CPP XML tree built by py_trees' own XML parser, with earthcut's nodes in its registry.

``earthcut run`` builds a mission's ``tree: {file: task.xml}`` here, after :mod:`.xml_read` (earthcut's
validator) has checked the file and located every mistake (``earthcut validate`` reads it only that way).

What py_trees' parser (:func:`py_trees.parsers.behaviour_tree_xml.parse_behaviour_tree_xml`) does, unchanged:

* picks the main ``<BehaviorTree>`` and walks it, looking every tag up in the node registry given to it
  (registry entries take priority over its built-in ``Sequence``/``Fallback``/... tags);
* builds the children of a registered ``Composite`` or ``Decorator`` entry first and passes them to its
  constructor (``children=`` / ``child=``; a Decorator must have exactly one);
* expands ``<SubTree ID="X" port="{key}"/>``: each use gets its namespace (``/NAME``) and a remapping
  table of its ports; every ``{key}`` attribute of a node is resolved through those tables to an absolute
  blackboard key (a key the use does not remap is local to its namespace);
* calls each entry with the node's name and its other attributes as text (``entry(name=...,
  behaviour_class_name=TAG, **attributes)``, types from the entry's signature: all ``str`` here), then its
  ``setup_ports(port_remappings={port: resolved key}, subtree_namespace=...)``;
* refuses two nodes with the same (dotted, parent-prefixed) name.

What this layer adds (the registry and a preparation of the XML it hands the parser):

* the registry: one entry per tag in the file, each a ``PortsMixin`` subclass with the ports of the node it
  stands for (a leaf's ``INPUT_PORTS``/``OUTPUT_PORTS``; ForEach's ``source``/``target``), bound to the
  mission's :class:`~earthcut.behaviours.context.MissionContext` with ``functools.partial`` (the
  dependency injection py_trees documents). An entry is a factory: earthcut's leaves take their
  parameters, ports and context at construction, py_trees gives the ports only afterwards, so on
  ``setup_ports`` the entry builds earthcut's own node — the leaf class with its ``Config`` validated
  from the attribute text (YAML flow values, :mod:`.xml_values`), its ports wired by its own
  ``setup_ports`` to py_trees' resolved keys (the others to their default keys); a composite or decorator
  by :data:`.nodes.NODE_TYPES` (Parallel's ``synchronise``/``selected``, Retry's mission limits,
  the machine-time Timeout, ForEach's keys, the EternalGuard's condition leaves) from its children's
  nodes. The parse returns the entries; the layer returns the nodes they built, a tree of the very
  classes :func:`.build.build_tree` makes from YAML.
* names: py_trees names a node ``parent.child`` (its parents' names joined with dots, an unnamed one
  ``Tag_<uuid>``) and refuses duplicates; earthcut names a node by its own name (default: its type), which
  may repeat. The layer hands py_trees each element under a unique dot-free token and gives the node the
  name the file gives it; each use of a subtree gets its own copy of the ``<BehaviorTree>`` (so that its
  nodes get their own tokens), used by the same ``<SubTree>`` with the same remapping.
* keys py_trees has no syntax for: it scopes every ``{key}`` under the subtree namespace, so earthcut's
  global ``{/abs/key}`` comes back as ``NS//abs/key`` and BehaviorTree.CPP's ``{@key}`` as ``NS/@key``; the
  layer reads both as the global key. An unnamed ``<SubTree>`` gets ``name`` = its ID (py_trees would use
  a uuid) so that its local keys are ``/ID/key`` as :mod:`.xml_read` has them. ``_autoremap="true"``
  (BehaviorTree.CPP; py_trees has none) becomes an explicit ``key="{key}"`` remapping of every key
  the subtree uses and an empty ``name`` (py_trees then keeps the parent's namespace).
* includes: ``<include path=...>`` (and ``<Import>``/``<Include>``) of other files are inlined by earthcut
  (:func:`.xml_include.tree_files`, the very reading :mod:`.xml_read` validates with), not by py_trees'
  ``_inline_imports_into_root``: the layer gathers the ``<BehaviorTree>`` elements of the file and of
  every file it includes and writes the copies each ``<SubTree>`` use gets into the one prepared file it
  hands the parser, which has no include left. So the rules are the validator's (a cycle refused, an ID
  defined twice refused, a file included twice read once) and the tree is node for node the one
  :func:`.build.build_tree` makes from the validated document; each node's ``FILE:LINE:COL`` is in the
  file it is written in. (py_trees' own inlining would resolve the paths against the temporary
  directory the prepared file is written to, and skips a cycle silently.)
* what a YAML-built tree carries beside py_trees: ``earthcut_subtree`` on the root of each expanded
  subtree (``X``, ``X#2`` for a differently remapped use, as :mod:`.xml_read` names them), the leaves
  list and the not-yet-built leaves with their ``FILE:LINE:COL``.
"""

import functools
import re
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from py_trees.behaviour import Behaviour
from py_trees.common import Status
from py_trees.composites import Composite
from py_trees.decorators import Decorator
from py_trees.parsers.behaviour_tree_xml import parse_behaviour_tree_xml
from py_trees.ports import CONST_PREFIX, PortInformation, PortsMixin, decode_const_value

from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.leaf import Leaf
from earthcut.model.yamlfile import ConfigError, read_text

from ..registry import Registry, default_registry
from .build import BuiltTree
from .declared import UnbuiltLeaf
from .nodes import NODE_TYPES, NodeType
from .serialise import describe
from .xml_names import SUBTREE_ATTRIBUTES, SUBTREE_TAG, TYPE_OF_TAG
from .xml_include import tree_files
from .xml_read import parse_xml_tree
from .xml_source import XmlElement, parse_xml
from .xml_values import flow_value, is_key_text, key_of, text_value

__all__ = ["build_xml_tree", "build_xml_text", "node_registry"]


# ----------------------------------------------------------------------------- what the parser is handed


@dataclass(frozen=True)
class _Element:
    """What the layer knows of one element py_trees will instantiate (looked up by its token)."""

    tag: str
    name: str | None  # the name the file gives it (None: the type's default name)
    where: str  # FILE:LINE:COL
    subtree: str | None  # the <BehaviorTree> ID it is the root of a use of, if any


@dataclass
class _Prepared:
    """The XML as handed to py_trees' parser, and the element behind each token."""

    root: ET.Element
    main: str
    elements: dict[str, _Element] = field(default_factory=dict)


#: a key that can be an XML attribute's name (an explicit <SubTree> remapping)
_XML_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")


def _is_autoremap(element: XmlElement) -> bool:
    return element.attrib.get("_autoremap", "false").strip().lower() == "true"


def _relative_keys(items: dict[str, str], skip: tuple[str, ...] = ("name",)) -> set[str]:
    """Names of the keys in braces that resolve in the enclosing scope (not ``{/abs}``, not ``{@root}``)."""
    found = set()
    for name, text in items.items():
        if name in skip or not is_key_text(text):
            continue
        key = key_of(text)
        if not key.startswith(("/", "@")):
            found.add(key)
    return found


class _Preparer:
    def __init__(self, root: XmlElement, file: str):
        self.file = file
        found = tree_files(root, file)  # this file's <BehaviorTree>s and its includes', as the validator reads them
        if found.errors:
            raise ConfigError(found.errors)
        self.trees = found.trees
        main = root.attrib.get("main_tree_to_execute") or found.own[0]
        self.out = _Prepared(ET.Element("root", {"main_tree_to_execute": main}), main)
        self.uses: dict[str, int] = {}
        self._forwarded: dict[str, set[str]] = {}

    def prepare(self) -> _Prepared:
        main = self.trees[self.out.main]
        tree = ET.SubElement(self.out.root, "BehaviorTree", dict(main.attrib))
        tree.append(self.element(main.children[0], None, (self.out.main,)))
        return self.out

    def element(self, element: XmlElement, subtree: str | None, stack: tuple[str, ...]) -> ET.Element:
        if element.tag == SUBTREE_TAG:
            return self.use(element, subtree, stack)
        token = f"n{len(self.out.elements)}"
        self.out.elements[token] = _Element(element.tag, element.attrib.get("name"), element.where, subtree)
        out = ET.Element(element.tag, {**{k: v for k, v in element.attrib.items() if k != "name"}, "name": token})
        for child in element.children:
            out.append(self.element(child, None, stack))
        return out

    def use(self, element: XmlElement, subtree: str | None, stack: tuple[str, ...]) -> ET.Element:
        """A <SubTree>: a copy of its <BehaviorTree> of its own (fresh tokens), used with the same remapping."""
        tree_id = element.attrib["ID"]
        if tree_id in stack:
            raise ValueError(f"subtree {tree_id!r} contains itself")
        definition = self.trees[tree_id]
        self.uses[tree_id] = self.uses.get(tree_id, 0) + 1
        copy_id = f"{tree_id}~use{self.uses[tree_id]}"
        while copy_id in self.trees:
            copy_id += "~"
        copy = ET.SubElement(self.out.root, "BehaviorTree", {**definition.attrib, "ID": copy_id})
        copy.append(self.element(definition.children[0], subtree or tree_id, stack + (tree_id,)))
        attrib = {k: v for k, v in element.attrib.items() if k not in SUBTREE_ATTRIBUTES}
        if _is_autoremap(element):
            # every key the subtree uses, remapped to the same key of the parent's scope; no namespace of its own
            for key in sorted(self.forwarded(tree_id) - set(definition.attrib) - set(attrib)):
                if not _XML_NAME.fullmatch(key):
                    raise ValueError(f"{element.where}: _autoremap of {tree_id!r}: "
                                     f"py_trees' parser takes a subtree's remapping as an attribute, and the key "
                                     f"{key!r} cannot be an attribute's name; remap it explicitly")
                attrib[key] = "{" + key + "}"
            name = ""
        else:
            name = element.attrib.get("name", tree_id)
        return ET.Element(SUBTREE_TAG, {"ID": copy_id, "name": name, **attrib})

    def forwarded(self, tree_id: str) -> set[str]:
        """The keys a use of ``tree_id`` resolves in its caller's scope (for ``_autoremap``)."""
        if tree_id not in self._forwarded:
            self._forwarded[tree_id] = set()  # a cycle is refused by the validator (and by use())
            keys: set[str] = set()
            stack = list(self.trees[tree_id].children)
            while stack:
                element = stack.pop()
                if element.tag == SUBTREE_TAG:
                    inner = self.trees[element.attrib["ID"]]
                    keys |= _relative_keys({**inner.attrib, **element.attrib}, SUBTREE_ATTRIBUTES)
                    if _is_autoremap(element):
                        keys |= self.forwarded(inner.attrib["ID"]) - set(inner.attrib) - set(element.attrib)
                    continue
                keys |= _relative_keys(element.attrib)
                stack.extend(element.children)
            self._forwarded[tree_id] = keys
        return self._forwarded[tree_id]


# ----------------------------------------------------------------------------- registry entries


class _Entry(PortsMixin):
    """What py_trees' parser instantiates for a node: on ``setup_ports`` it builds earthcut's node (``built``)."""

    layer: "_Layer"
    attributes: dict[str, str]
    built: Behaviour | None

    def _keep(self, layer: "_Layer", attributes: dict[str, str]) -> None:
        self.layer, self.attributes, self.built = layer, attributes, None

    def setup_ports(self, port_remappings: dict | None = None, subtree_namespace: str = "/",
                    logger: Any = None) -> None:
        """py_trees' second call: the ports' keys are known now, so the node is built."""
        self.built = self.layer.build(self, dict(port_remappings or {}))


class _LeafEntry(_Entry, Behaviour):
    """A leaf's entry: its subclass per leaf class has the leaf's ports (``leaf_class``)."""

    leaf_class: ClassVar[type[Leaf]]

    def __init__(self, name: str, behaviour_class_name: str = "", *, layer: "_Layer", **kwargs: str) -> None:
        super().__init__(name=name, behaviour_class_name=behaviour_class_name)
        self._keep(layer, kwargs)

    def update(self) -> Status:  # never ticked: the layer returns the node it built
        raise RuntimeError("a py_trees parser entry is not a node")


class _CompositeEntry(_Entry, Composite, register=False):
    """A composite's entry (and the EternalGuard's: its children are its conditions, then the guarded node)."""

    INPUT_PORTS: ClassVar[dict[str, PortInformation]] = {}
    OUTPUT_PORTS: ClassVar[dict[str, PortInformation]] = {}

    def __init__(self, name: str, behaviour_class_name: str = "", *, children: list[Behaviour], layer: "_Layer",
                 **kwargs: str) -> None:
        super().__init__(name=name, behaviour_class_name=behaviour_class_name, children=children)
        self._keep(layer, kwargs)

    def tick(self) -> Iterator[Behaviour]:  # a generator (py_trees makes one at construction), never run
        raise RuntimeError("a py_trees parser entry is not a node")
        yield self


class _DecoratorEntry(_Entry, Decorator, register=False):
    INPUT_PORTS: ClassVar[dict[str, PortInformation]] = {}
    OUTPUT_PORTS: ClassVar[dict[str, PortInformation]] = {}

    def __init__(self, name: str, behaviour_class_name: str = "", *, child: Behaviour, layer: "_Layer",
                 **kwargs: str) -> None:
        super().__init__(name=name, behaviour_class_name=behaviour_class_name, child=child)
        self._keep(layer, kwargs)

    def update(self) -> Status:
        raise RuntimeError("a py_trees parser entry is not a node")


class _ForEachEntry(_DecoratorEntry, register=False):
    """ForEach's ``source`` and ``target`` are blackboard keys: ports here, so py_trees resolves them."""

    INPUT_PORTS: ClassVar[dict[str, PortInformation]] = {"source": PortInformation(data_type=object)}
    OUTPUT_PORTS: ClassVar[dict[str, PortInformation]] = {"target": PortInformation(data_type=object)}


@functools.cache
def _leaf_entry(cls: type[Leaf]) -> type[_LeafEntry]:
    return type(f"{cls.__name__}Entry", (_LeafEntry,), {
        "leaf_class": cls, "INPUT_PORTS": cls.input_ports(), "OUTPUT_PORTS": cls.output_ports()}, register=False)


def _flow_entry(kind: str) -> type[_Entry]:
    if kind == "ForEach":
        return _ForEachEntry
    return _CompositeEntry if NODE_TYPES[kind].is_composite or kind == "EternalGuard" else _DecoratorEntry


def global_key(key: str) -> str:
    """The blackboard key py_trees resolved ``{...}`` to, with earthcut's ``{/abs}`` and ``{@root}`` global."""
    if "//" in key:  # {/abs/key} scoped by py_trees under the namespace: NS//abs/key
        return key[key.index("//") + 1:]
    if "/@" in key:  # BehaviorTree.CPP's root blackboard {@key}: NS/@key
        return "/" + key[key.index("/@") + 2:].lstrip("/")
    return key


# ----------------------------------------------------------------------------- the layer


class _Layer:
    def __init__(self, prepared: _Prepared, context: MissionContext, registry: Registry):
        self.prepared = prepared
        self.context = context
        self.registry = registry
        self.tree = BuiltTree(root=None, context=context)  # type: ignore[arg-type]
        self.labels: list[tuple[Behaviour, str]] = []  # subtree roots, in the order built

    def registry_dict(self, tags: set[str]) -> dict[str, functools.partial]:
        entries = {}
        for tag in sorted(tags):
            if tag in TYPE_OF_TAG:
                entries[tag] = functools.partial(_flow_entry(TYPE_OF_TAG[tag]), layer=self)
            else:
                entries[tag] = functools.partial(_leaf_entry(self.registry.load("behaviours", tag)), layer=self)
        return entries

    def element(self, entry: Behaviour) -> _Element:
        return self.prepared.elements[entry.name.rsplit(".", 1)[-1]]

    def build(self, entry: _Entry, remaps: dict[str, str]) -> Behaviour:
        element = self.element(entry)  # type: ignore[arg-type]
        if isinstance(entry, _LeafEntry):
            node = self._leaf(entry, element, remaps)
        else:
            node = self._flow(entry, element, remaps)
        node.earthcut_subtree = None
        if element.subtree is not None:
            self.labels.append((node, element.subtree))
        return node

    def _leaf(self, entry: _LeafEntry, element: _Element, remaps: dict[str, str]) -> Leaf:
        cls = entry.leaf_class
        config = cls.Config.model_validate({k: text_value(v) for k, v in entry.attributes.items()})
        ports = {}
        for port, key in remaps.items():
            if CONST_PREFIX in key:
                raise ValueError(f"{element.where}: {element.tag}'s port {port!r} needs a key in braces")
            ports[port] = global_key(key)
        node = cls(name=element.name or cls.default_name(), config=config, ports=ports, context=self.context,
                   kind=element.tag)
        self.tree.leaves.append(node)
        if not cls.built():
            self.tree.unbuilt.append(UnbuiltLeaf(element.tag, node.name, cls.issue or "", element.where))
        return node

    def _flow(self, entry: _Entry, element: _Element, remaps: dict[str, str]) -> Behaviour:
        kind = TYPE_OF_TAG[element.tag]
        node_type: NodeType = NODE_TYPES[kind]
        attrs: dict[str, Any] = {k: flow_value(k, v) for k, v in entry.attributes.items()}
        for port, key in remaps.items():  # ForEach's source and target
            attrs[port] = text_value(decode_const_value(key)) if CONST_PREFIX in key else global_key(key)
        children = [child.built for child in entry.children]  # type: ignore[attr-defined]
        conditions: list[Behaviour] = []
        if kind == "EternalGuard":
            conditions, children = children[:-1], children[-1:]
            attrs["conditions"] = conditions
        if node_type.is_composite:
            attrs["children"] = children
        else:
            attrs["child"] = children[0]
        model = node_type.attrs.model_validate({**attrs, "name": element.name})
        params = model.model_dump(exclude={"name", "children", "child", "conditions"})
        return node_type.build(model.name or kind, params, children, conditions, self.context)

    def label_subtrees(self) -> None:
        """``earthcut_subtree`` on each subtree use's root: ``X``, or ``X#2``... where a use reads otherwise."""
        roots = dict((id(node), tree_id) for node, tree_id in self.labels)
        variants: dict[str, list[tuple[str, dict[str, Any]]]] = {}

        def visit(node: Behaviour) -> None:
            tree_id = roots.get(id(node))
            if tree_id is not None:
                found = variants.setdefault(tree_id, [])
                shape = describe(node)
                for name, other in found:
                    if other == shape:
                        node.earthcut_subtree = name
                        break
                else:
                    name = tree_id if not found else f"{tree_id}#{len(found) + 1}"
                    found.append((name, shape))
                    node.earthcut_subtree = name
            for child in node.children:
                visit(child)

        visit(self.tree.root)


def _tags(element: ET.Element) -> set[str]:
    return {e.tag for e in element.iter() if e.tag not in ("root", "BehaviorTree", SUBTREE_TAG)}


def node_registry(context: MissionContext | None = None, registry: Registry | None = None,
                  tags: set[str] | None = None) -> dict[str, functools.partial]:
    """A node registry as py_trees' parser takes it: ``{tag: functools.partial(entry, ...)}`` for ``tags`` (default:
    every composite and decorator tag and every registered leaf), bound to ``context``.

    For inspection: the entries find their elements by the tokens of a prepared file, so a parse goes through
    :func:`build_xml_text`, which hands py_trees the registry of the tags its file uses."""
    registry = registry or default_registry()
    layer = _Layer(_Prepared(ET.Element("root"), ""), context if context is not None else MissionContext(), registry)
    return layer.registry_dict(tags if tags is not None else {*TYPE_OF_TAG, *registry.names("behaviours")})


def build_xml_text(text: str, file: str, context: MissionContext | None = None, registry: Registry | None = None,
                   *, validate: bool = True) -> BuiltTree:
    """The tree of XML ``text`` built by py_trees' parser through the layer.

    ``validate``: check it with earthcut's validator first (:func:`.xml_read.parse_xml_tree`: a mistake is a
    located :class:`~earthcut.model.yamlfile.ConfigError`); without, the text must be one it accepted.
    """
    registry = registry or default_registry()
    context = context if context is not None else MissionContext()
    if validate:
        parse_xml_tree(text, file, registry)
    prepared = _Preparer(parse_xml(text, file), file).prepare()
    layer = _Layer(prepared, context, registry)
    with tempfile.TemporaryDirectory(prefix="earthcut-tree-") as folder:
        handed = Path(folder) / "tree.xml"
        handed.write_text(ET.tostring(prepared.root, encoding="unicode"), encoding="utf-8")
        entry = parse_behaviour_tree_xml(str(handed), main_tree_id=prepared.main,
                                         node_registry=layer.registry_dict(_tags(prepared.root)))
    layer.tree.root = entry.built  # type: ignore[attr-defined]
    layer.label_subtrees()
    return layer.tree


def build_xml_tree(path: str | Path, context: MissionContext | None = None, registry: Registry | None = None,
                   *, validate: bool = True) -> BuiltTree:
    """The tree of the XML file at ``path`` built by py_trees' parser (see :func:`build_xml_text`)."""
    return build_xml_text(read_text(path, "a tree"), str(path), context, registry, validate=validate)
