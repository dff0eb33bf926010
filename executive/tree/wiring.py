"""The tree's data flow checked before anything runs: every required input has a writer, shared keys agree.

A leaf's ports (py_trees' typed :class:`~py_trees.ports.PortInformation`, with earthcut's
default key, as its :class:`~earthcut.executive.leaf_model.LeafModel` declares them) name
blackboard keys: the default or the tree's remapping (``Leaf.port_table``, the table the built
leaf's py_trees ``setup_ports`` takes). Before a backend starts, each key a leaf reads on a
required input must be written by something: another leaf's output, a ForEach's
``target``, a SetBlackboard's ``key``, or the executive's seed (:data:`keys.SEEDED`).
And the leaves that share a key must agree on its data type. Each mistake is located at
the leaf that reads (or whose type differs), in the YAML or XML file it is written in.
"""

from __future__ import annotations

from dataclasses import dataclass

from earthcut.behaviours.keys import SEEDED
from earthcut.model.yamlfile import Located, LocatedData

from ..leaf_model import UNTYPED, PortModel
from .spec import NodeSpec

#: a use of a key by a node's attribute rather than a port (ForEach's source and target, SetBlackboard's key)
_ANY = PortModel("", UNTYPED[1], "Any", required=False)


@dataclass(frozen=True)
class _Use:
    node: NodeSpec
    port: str  # the port's name ("" for a node's attribute, such as ForEach's target)
    spec: PortModel
    required: bool

    def label(self) -> str:
        return f"{self.node.name}'s {self.port!r}" if self.port else f"{self.node.name}"


def _uses(tree: NodeSpec) -> tuple[dict[str, list[_Use]], dict[str, list[_Use]]]:
    """key -> the uses that read it, and those that write it."""
    readers: dict[str, list[_Use]] = {}
    writers: dict[str, list[_Use]] = {}
    for node in tree.walk():
        if node.kind == "ForEach":
            writers.setdefault(node.params["target"], []).append(_Use(node, "", _ANY, False))
            readers.setdefault(node.params["source"], []).append(_Use(node, "", _ANY, True))
            continue
        leaf = node.leaf
        if leaf is None:  # a composite or decorator
            continue
        if node.kind == "SetBlackboard":
            writers.setdefault(node.config.key, []).append(_Use(node, "", _ANY, False))
        wired = leaf.port_table(node.ports)  # the keys py_trees' setup_ports wires the built leaf's ports to
        for table, ports in ((readers, leaf.inputs), (writers, leaf.outputs)):
            for port, spec in ports.items():
                table.setdefault(wired[port], []).append(_Use(node, port, spec, spec.required))
    return readers, writers


def check_wiring(tree: NodeSpec, source: LocatedData, seeded: tuple[str, ...] = SEEDED) -> list[Located]:
    """Located messages for required inputs nobody writes and for leaves that disagree on a key's type (each
    leaf's ports are those its parsed node declares, :attr:`NodeSpec.leaf`)."""
    readers, writers = _uses(tree)
    messages: list[Located] = []
    for key, uses in readers.items():
        if key in writers or key in seeded:
            continue
        for use in uses:
            if use.required:
                messages.append(source.locate(use.node.path, message=(
                    f"{use.label()} reads {key}, which nothing in the tree writes (no leaf's output, ForEach target "
                    f"or SetBlackboard) and the executive does not seed; remap the port to a key that is written, "
                    f"or add the leaf that writes it")))
    for key in sorted(set(readers) | set(writers)):
        typed = [use for use in (*writers.get(key, []), *readers.get(key, [])) if use.spec.typed]
        for use in typed[1:]:
            if use.spec.data_type != typed[0].spec.data_type:
                messages.append(source.locate(use.node.path, message=(
                    f"{use.label()} takes {key} as {use.spec.type_label}, but {typed[0].label()} as "
                    f"{typed[0].spec.type_label}: leaves sharing a key must agree on its type")))
    return messages
