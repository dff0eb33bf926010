"""A task tree as data: what the YAML tree format parses into and the builder turns into py_trees.

Subtree references are expanded at parse time; the root node of an expanded subtree
remembers the subtree's name so that serialisation can write the reference back.

A leaf carries what its class declares (:class:`~earthcut.executive.leaf_model.LeafModel`)
and its parameters validated against its ``Config`` where the tree gives any; a leaf the
tree gives none gets its defaults when ``config`` is first read, so checking a tree never
imports a leaf that takes its defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from earthcut.model.yamlfile import DataPath

if TYPE_CHECKING:
    from ..leaf_model import LeafModel


@dataclass
class NodeSpec:
    """One node: its type (a composite, a decorator or a registered leaf), name and parameters."""

    kind: str
    name: str
    params: dict[str, Any] = field(default_factory=dict)  # composite/decorator attributes; leaf: config fields
    children: list["NodeSpec"] = field(default_factory=list)  # composites: children; decorators: [child]
    conditions: list["NodeSpec"] = field(default_factory=list)  # EternalGuard only
    _config: Any = field(default=None, compare=False, repr=False)  # leaves: the validated Config, once there is one
    ports: dict[str, str] = field(default_factory=dict)  # leaves: port -> blackboard key, where remapped
    path: DataPath = ()  # where the node is written (for located errors)
    where: str = ""  # FILE:LINE:COL of the node
    subtree: str | None = None  # name of the subtree this node is the expanded root of
    leaf: LeafModel | None = field(default=None, compare=False, repr=False)  # leaves: what the leaf declares

    @property
    def config(self) -> Any:
        """Leaves: the validated ``Config`` instance (its defaults where the tree gives no parameters, made when
        first read); composites and decorators: None."""
        if self._config is None and self.leaf is not None:
            self._config = self.leaf.config_model()()
        return self._config

    def walk(self):
        """This node and all below it, depth first (conditions before children)."""
        yield self
        for node in (*self.conditions, *self.children):
            yield from node.walk()
