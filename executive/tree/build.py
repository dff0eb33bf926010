"""Turn a :class:`NodeSpec` tree into py_trees behaviours.

Every leaf gets the same :class:`MissionContext` (bound to a backend by the runner).
Built nodes carry ``earthcut_subtree`` (the subtree they expand, if any) so that the
tree can be written back to YAML.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from py_trees.behaviour import Behaviour

from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.leaf import Leaf

from ..registry import Registry, default_registry
from .declared import UnbuiltLeaf, plugin_users, unbuilt
from .nodes import NODE_TYPES
from .spec import NodeSpec


@dataclass
class BuiltTree:
    root: Behaviour
    context: MissionContext
    leaves: list[Leaf] = field(default_factory=list)
    unbuilt: list[UnbuiltLeaf] = field(default_factory=list)

    def required_plugins(self) -> set[str]:
        """Plugin slots the tree's leaves call."""
        return set(plugin_users((type(leaf), leaf.name) for leaf in self.leaves))


def build_tree(spec: NodeSpec, context: MissionContext | None = None, registry: Registry | None = None) -> BuiltTree:
    """py_trees behaviours for ``spec``; leaves are looked up by name in the registry."""
    registry = registry or default_registry()
    context = context if context is not None else MissionContext()
    built = BuiltTree(root=None, context=context)  # type: ignore[arg-type]
    built.root = _build(spec, context, registry, built)
    return built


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
            built.unbuilt.append(unbuilt(spec, cls))
    node.earthcut_subtree = spec.subtree
    return node
