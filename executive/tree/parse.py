"""The YAML tree format: a ``tree:`` section parsed into :class:`NodeSpec`, every mistake located.

Format (BehaviorTree.CPP-like, one mapping per node)::

    tree:
      root:
        Sequence:
          name: Mission
          memory: true
          children:
            - Subtree: Preflight          # a named subtree, defined once below
            - Retry:
                num_failures: 3
                child:
                  MoveBase: {position_tolerance: 0.2, ports: {target: /mission/base_location}}
            - Wait: {duration: 2.0}
            - Succeed                      # a leaf with no parameters may be just its name
      subtrees:
        Preflight:
          Sequence: {children: [BackendHealthy, CalibrationLoaded]}

Composites and decorators are those of :mod:`.node_attrs`; any other type is a leaf
registered under ``earthcut.behaviours``, whose parameters are validated against its
``Config`` model and whose ``ports`` map port names to blackboard keys. A leaf is checked
against what it declares (:meth:`Registry.leaf_model`), so parsing imports only the
``Config`` of a leaf the tree gives parameters.
"""

from __future__ import annotations

import dataclasses
import difflib
from typing import Any

import pydantic

from earthcut.model.yamlfile import ConfigError, DataPath, Located, LocatedData, validate

from ..leaf_model import LeafModel, NotALeaf
from ..registry import LoadFailed, Registry, UnknownEntry
from .node_attrs import FLOW_NODES, SUBTREE, is_composite
from .spec import NodeSpec

_LEAF_KEYS = ("name", "ports")

#: most nodes a tree may have once its subtrees are expanded (each use of a subtree is a copy of it): the
#: default excavation tree has under 100; subtrees of subtrees would otherwise multiply without bound
MAX_TREE_NODES = 2_000


class _TooLarge(Exception):
    """The tree went past :data:`MAX_TREE_NODES` (its located message is already recorded)."""


def prefixed(messages: list[Located], prefix: DataPath) -> list[Located]:
    """Messages of a re-rooted section (``LocatedData.sub``) with their full data paths."""
    return [dataclasses.replace(m, path=tuple(prefix) + tuple(m.path)) for m in messages]


def located_at(located: LocatedData, path: DataPath, data: Any) -> LocatedData:
    """The located data below ``path`` with ``data`` in place of its value (marks kept)."""
    sub = located.sub(path)
    return dataclasses.replace(sub, data=data)


class TreeParser:
    """Parses one tree document (``{root: NODE, subtrees: {NAME: NODE}}``) at ``base`` of ``located``."""

    def __init__(self, located: LocatedData, base: DataPath, registry: Registry):
        self.located = located
        self.base = tuple(base)
        self.registry = registry
        self.errors: list[Located] = []
        self.subtrees: dict[str, Any] = dict(self._value(self.base).get("subtrees") or {})
        self.count = 0  # nodes parsed, each subtree once per use

    # ------------------------------------------------------------------ entry

    def parse(self) -> NodeSpec | None:
        """The root node; :class:`ConfigError` with every located message if anything is wrong."""
        self._check_subtree_names()
        try:
            root = self.node(self.base + ("root",), stack=())
        except _TooLarge:
            root = None
        if self.errors:
            raise ConfigError(_unique(self.errors))
        return root

    # ------------------------------------------------------------------ helpers

    def error(self, path: DataPath, message: str, *, key: bool = False) -> None:
        self.errors.append(self.located.locate(path, key=key, message=message))

    def _where(self, path: DataPath) -> str:
        if not self.located.value_marks:  # a generated tree (the default) has no file positions
            return ""
        mark = self.located.locate(path, message="")
        return f"{mark.file}:{mark.line}:{mark.column}"

    def _value(self, path: DataPath) -> Any:
        value = self.located.data
        for part in path:
            value = value[part]
        return value

    def _known_types(self) -> list[str]:
        return [*FLOW_NODES, SUBTREE, *self.registry.names("behaviours")]

    def _check_subtree_names(self) -> None:
        known = self._known_types()
        for name in self.subtrees:
            if name in known:
                self.error(self.base + ("subtrees", name),
                           f"subtree name {name!r} is already a node type; choose another name", key=True)

    def _attrs(self, model: type[pydantic.BaseModel], path: DataPath, data: Any) -> Any:
        try:
            return validate(model, located_at(self.located, path, data))
        except ConfigError as exc:
            self.errors.extend(prefixed(exc.messages, path))
            return None

    # ------------------------------------------------------------------ nodes

    def node(self, path: DataPath, stack: tuple[str, ...]) -> NodeSpec | None:
        self.count += 1
        if self.count > MAX_TREE_NODES:
            self.error(path, f"the tree has more than {MAX_TREE_NODES:,} nodes once its subtrees are expanded (each "
                             f"{{Subtree: NAME}} is a copy of the subtree); at most {MAX_TREE_NODES:,}")
            raise _TooLarge
        data = self._value(path)
        if isinstance(data, str):
            kind, attrs, attrs_path = data, None, path
        elif isinstance(data, dict) and len(data) == 1:
            kind = next(iter(data))
            attrs, attrs_path = data[kind], path + (kind,)
            if not isinstance(kind, str):
                self.error(path, f"a node type must be a name (got {kind!r})")
                return None
        elif isinstance(data, dict):
            keys = ", ".join(str(k) for k in data) or "none"
            self.error(path, f"a node is one mapping {{Type: {{...}}}} with a single key; found keys: {keys}")
            return None
        else:
            self.error(path, f"a node must be a node type name or a mapping {{Type: {{...}}}} (got {data!r})")
            return None

        if kind == SUBTREE:
            return self.subtree(path, attrs_path, attrs, stack)
        if kind in FLOW_NODES:
            return self.flow_node(kind, path, attrs_path, attrs, stack)
        return self.leaf(kind, path, attrs_path, attrs)

    def subtree(self, path: DataPath, attrs_path: DataPath, ref: Any, stack: tuple[str, ...]) -> NodeSpec | None:
        if not isinstance(ref, str):
            self.error(attrs_path, f"a subtree reference is {{Subtree: NAME}} (got {ref!r})")
            return None
        if ref not in self.subtrees:
            message = f"unknown subtree {ref!r}"
            close = difflib.get_close_matches(ref, list(self.subtrees), n=1, cutoff=0.6)
            if close:
                message += f"; did you mean {close[0]!r}?"
            message += f"; defined: {', '.join(self.subtrees)}" if self.subtrees else "; no subtrees are defined"
            self.error(attrs_path, message)
            return None
        if ref in stack:
            cycle = " -> ".join((*stack[stack.index(ref):], ref))
            self.error(attrs_path, f"subtree {ref!r} contains itself ({cycle})")
            return None
        spec = self.node(self.base + ("subtrees", ref), stack + (ref,))
        if spec is not None:
            spec.subtree = ref
        return spec

    def flow_node(self, kind: str, path: DataPath, attrs_path: DataPath, attrs: Any,
                  stack: tuple[str, ...]) -> NodeSpec | None:
        attrs_model = FLOW_NODES[kind]
        if attrs is None or isinstance(attrs, str):
            needed = "children: [...]" if is_composite(attrs_model) else "child: {...}"
            self.error(attrs_path, f"{kind} needs its attributes ({needed})")
            return None
        if not isinstance(attrs, dict):
            self.error(attrs_path, f"the attributes of {kind} must be a mapping (got {attrs!r})")
            return None
        model = self._attrs(attrs_model, attrs_path, attrs)
        spec = NodeSpec(kind, (model.name if model else None) or kind, path=path, where=self._where(path))
        if model is None:
            # still look inside for more mistakes, as far as the structure allows
            self._children_of(attrs, attrs_path, stack)
            return None
        spec.params = model.model_dump(exclude={"name", "children", "child", "conditions"})
        spec.children, spec.conditions = self._children_of(attrs, attrs_path, stack)
        if None in spec.children or None in spec.conditions:
            return None
        if kind == "Parallel":
            self._check_selection(spec, attrs_path)
        if kind == "EternalGuard":
            self._check_conditions(spec, attrs_path)
        return spec

    def _children_of(self, attrs: dict[str, Any], attrs_path: DataPath,
                     stack: tuple[str, ...]) -> tuple[list[Any], list[Any]]:
        children: list[Any] = []
        conditions: list[Any] = []
        if isinstance(attrs.get("children"), list):
            children = [self.node(attrs_path + ("children", i), stack) for i in range(len(attrs["children"]))]
        if "child" in attrs and attrs["child"] is not None:
            children = [self.node(attrs_path + ("child",), stack)]
        if isinstance(attrs.get("conditions"), list):
            conditions = [self.node(attrs_path + ("conditions", i), stack) for i in range(len(attrs["conditions"]))]
        return children, conditions

    def _check_selection(self, spec: NodeSpec, attrs_path: DataPath) -> None:
        names = [c.name for c in spec.children]
        for i, name in enumerate(spec.params.get("selected", [])):
            if name not in names:
                close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
                hint = f"; did you mean {close[0]!r}?" if close else f"; children: {', '.join(names)}"
                self.error(attrs_path + ("selected", i), f"{name!r} is not the name of a child of this Parallel{hint}")
            elif names.count(name) > 1:
                self.error(attrs_path + ("selected", i), f"more than one child is named {name!r}; names must be unique")

    def _check_conditions(self, spec: NodeSpec, attrs_path: DataPath) -> None:
        for i, condition in enumerate(spec.conditions):
            if condition.kind in FLOW_NODES or not self._is_condition_leaf(condition.kind):
                self.error(attrs_path + ("conditions", i),
                           f"EternalGuard conditions must be condition leaves (checks such as EstopClear); "
                           f"{condition.kind!r} is not one")

    def _is_condition_leaf(self, kind: str) -> bool:
        try:
            return self.registry.leaf_model(kind).condition
        except (UnknownEntry, LoadFailed, NotALeaf):
            return False

    def leaf(self, kind: str, path: DataPath, attrs_path: DataPath, attrs: Any) -> NodeSpec | None:
        try:
            model = self.registry.leaf_model(kind)
        except UnknownEntry:
            self._unknown_type(kind, attrs_path)
            return None
        except (LoadFailed, NotALeaf) as exc:
            self.error(path, str(exc))
            return None
        if attrs is None:
            attrs = {}
        if not isinstance(attrs, dict):
            self.error(attrs_path, f"the parameters of {kind} must be a mapping (got {attrs!r})")
            return None
        name = attrs.get("name", model.default_name())
        if not isinstance(name, str) or not name:
            self.error(attrs_path + ("name",), f"a node name must be a non-empty string (got {name!r})")
            return None
        ports = self._ports(model, attrs, attrs_path)
        params = {k: v for k, v in attrs.items() if k not in _LEAF_KEYS}
        config = None
        if params or model.needs_parameters:  # else its defaults, when first asked for (NodeSpec.config)
            config = self._config(kind, model, path, attrs_path, params)
            if config is None:
                return None
        if ports is None:
            return None
        return NodeSpec(kind, name, params=params, _config=config, ports=ports, path=path, where=self._where(path),
                        leaf=model)

    def _config(self, kind: str, model: LeafModel, path: DataPath, attrs_path: DataPath,
                params: dict[str, Any]) -> Any:
        """``params`` validated against the leaf's Config (None, the mistakes recorded, where they do not pass)."""
        try:
            config_model = model.config_model()
        except Exception as exc:  # noqa: BLE001 - its module fails to import: said as the registry says it
            self.error(path, str(LoadFailed("behaviours", kind, f"{type(exc).__name__}: {exc}")))
            return None
        return self._attrs(config_model, attrs_path, params)

    def _ports(self, leaf: LeafModel, attrs: dict[str, Any], attrs_path: DataPath) -> dict[str, str] | None:
        ports = attrs.get("ports", {}) or {}
        if not isinstance(ports, dict):
            self.error(attrs_path + ("ports",), f"ports must map port names to blackboard keys (got {ports!r})")
            return None
        ok = True
        known = leaf.port_names()
        for port, key in ports.items():
            if port not in known:
                message = f"{leaf.class_name} has no port {port!r}"
                close = difflib.get_close_matches(str(port), known, n=1, cutoff=0.6)
                message += f"; did you mean {close[0]!r}?" if close else (
                    f"; its ports: {', '.join(known)}" if known else "; it has no ports")
                self.error(attrs_path + ("ports", port), message, key=True)
                ok = False
            elif not isinstance(key, str) or not key.startswith("/"):
                self.error(attrs_path + ("ports", port), f"a port maps to an absolute blackboard key such as "
                                                         f"/mission/x (got {key!r})")
                ok = False
        return dict(ports) if ok else None

    def _unknown_type(self, kind: str, path: DataPath) -> None:
        known = self._known_types()
        message = f"unknown node type {kind!r}"
        close = difflib.get_close_matches(kind, known, n=1, cutoff=0.6)
        if close:
            message += f"; did you mean {close[0]!r}?"
        message += (f" (composites and decorators: {', '.join(FLOW_NODES)}, {SUBTREE}; "
                    f"installed leaves: {', '.join(self.registry.names('behaviours'))})")
        self.error(path, message, key=True)


def parse_tree(located: LocatedData, base: DataPath, registry: Registry) -> NodeSpec:
    """Parse the tree document at ``base`` of ``located`` (e.g. ``("tree",)`` of a mission)."""
    root = TreeParser(located, base, registry).parse()
    assert root is not None
    return root


def _unique(messages: list[Located]) -> list[Located]:
    """A subtree referenced twice reports its mistakes once."""
    seen: set[tuple[int, int, str]] = set()
    out = []
    for m in messages:
        signature = (m.line, m.column, m.message)
        if signature not in seen:
            seen.add(signature)
            out.append(m)
    return out
