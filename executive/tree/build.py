"""Turn a :class:`NodeSpec` tree into py_trees behaviours.

Every leaf gets the same :class:`MissionContext` (bound to a backend by the runner).
Built nodes carry ``earthcut_subtree`` (the subtree they expand, if any) so that the
tree can be written back to YAML.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from py_trees.behaviour import Behaviour

from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.leaf import Leaf

from ..registry import Registry, default_registry
from .nodes import NODE_TYPES
from .spec import NodeSpec


@dataclass(frozen=True)
class UnbuiltLeaf:
    """A leaf in the tree whose behaviour is not built yet."""

    kind: str
    name: str
    issue: str
    where: str  # FILE:LINE:COL of the node ("" in a generated tree)

    def __str__(self) -> str:
        kind = f" ({self.kind})" if self.kind != self.name.rstrip("?") else ""
        where = f"{self.where}: " if self.where else ""
        return f"{where}{self.name}{kind}: not built yet (issue: {self.issue})"


@dataclass
class BuiltTree:
    root: Behaviour
    context: MissionContext
    leaves: list[Leaf] = field(default_factory=list)
    unbuilt: list[UnbuiltLeaf] = field(default_factory=list)

    def required_plugins(self) -> set[str]:
        """Plugin slots the tree's leaves call."""
        return set(plugin_users((type(leaf), leaf.name) for leaf in self.leaves))


def plugin_users(leaves: Iterable[tuple[Any, str]]) -> dict[str, list[str]]:
    """Plugin slot -> names of the leaves that call it (each name once), from (leaf class, node name) pairs."""
    users: dict[str, list[str]] = {}
    for cls, name in leaves:
        for family in getattr(cls, "requires", ()):
            names = users.setdefault(family, [])
            if name not in names:
                names.append(name)
    return users


def build_tree(spec: NodeSpec, context: MissionContext | None = None, registry: Registry | None = None) -> BuiltTree:
    """py_trees behaviours for ``spec``; leaves are looked up by name in the registry."""
    registry = registry or default_registry()
    context = context if context is not None else MissionContext()
    built = BuiltTree(root=None, context=context)  # type: ignore[arg-type]
    built.root = _build(spec, context, registry, built)
    return built


def unbuilt_leaves(spec: NodeSpec, registry: Registry | None = None) -> list[UnbuiltLeaf]:
    """The leaves of ``spec`` not built yet, in the order :func:`build_tree` lists them, without building the tree
    (``earthcut validate`` says how many; constructing every behaviour is a run's work)."""
    registry = registry or default_registry()
    leaves = ((node, registry.load("behaviours", node.kind)) for node in spec.walk() if node.kind not in NODE_TYPES)
    return [_unbuilt(node, cls) for node, cls in leaves if not cls.built()]


def _unbuilt(spec: NodeSpec, cls: type[Leaf]) -> UnbuiltLeaf:
    return UnbuiltLeaf(spec.kind, spec.name, cls.issue or "", spec.where)


def _build(spec: NodeSpec, context: MissionContext, registry: Registry, built: BuiltTree) -> Behaviour:
    if spec.kind in NODE_TYPES:
        conditions = [_build(c, context, registry, built) for c in spec.conditions]
        children = [_build(c, context, registry, built) for c in spec.children]
        node = NODE_TYPES[spec.kind].build(spec.name, spec.params, children, conditions, context)
    else:
        cls = registry.load("behaviours", spec.kind)
        # every port -> its key (py_trees would give an unnamed port a private key): the shared default or the remap
        node = cls(name=spec.name, config=spec.config, ports=cls.port_table(spec.ports), context=context,
                   kind=spec.kind)
        built.leaves.append(node)
        if not cls.built():
            built.unbuilt.append(_unbuilt(spec, cls))
    node.earthcut_subtree = spec.subtree
    return node
