"""What a parsed tree's leaves declare, asked without building it: the plugin slots they call, the leaves
not built yet.

``earthcut validate`` says both from the parsed tree (each leaf's
:class:`~earthcut.executive.leaf_model.LeafModel`), so checking a mission imports no
behaviour; :mod:`.build` asks the same of the built leaves' classes.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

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


def plugin_users(leaves: Iterable[tuple[Any, str]]) -> dict[str, list[str]]:
    """Plugin slot -> names of the leaves that call it (each name once), from (leaf class, node name) pairs."""
    users: dict[str, list[str]] = {}
    for cls, name in leaves:
        for family in getattr(cls, "requires", ()):
            names = users.setdefault(family, [])
            if name not in names:
                names.append(name)
    return users


def unbuilt_leaves(spec: NodeSpec) -> list[UnbuiltLeaf]:
    """The leaves of ``spec`` not built yet, in the order :func:`.build.build_tree` lists them, without building
    the tree (``earthcut validate`` says how many; constructing every behaviour is a run's work)."""
    return [unbuilt(node, node.leaf) for node in spec.walk() if node.leaf is not None and not node.leaf.built()]


def unbuilt(spec: NodeSpec, leaf: Any) -> UnbuiltLeaf:
    """The unbuilt leaf ``spec`` (``leaf``: its class or :class:`~earthcut.executive.leaf_model.LeafModel`)."""
    return UnbuiltLeaf(spec.kind, spec.name, leaf.issue or "", spec.where)
