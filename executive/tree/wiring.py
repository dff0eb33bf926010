"""The tree's data flow checked before anything runs: every required input has a writer, shared keys agree.

A leaf's ports (py_trees' typed :class:`~py_trees.ports.PortInformation`, with earthcut's
default key) name blackboard keys: the default or the tree's remapping (``Leaf.port_table``, the
table the built leaf's py_trees ``setup_ports`` takes). Before a backend starts, each key a leaf reads on a
required input must be written by something: another leaf's output, a ForEach's
``target``, a SetBlackboard's ``key``, or the executive's seed (:data:`keys.SEEDED`).
And the leaves that share a key must agree on its data type. Each mistake is located at
the leaf that reads (or whose type differs), in the YAML or XML file it is written in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from earthcut.behaviours import keys
from earthcut.model.yamlfile import Located, LocatedData

from ..registry import Registry
from .spec import NodeSpec


#: a port's data type that takes any value (``object``, a Port's default) and a use with none (ForEach's keys)
UNTYPED = (object, Any)


@dataclass(frozen=True)
class _Use:
    node: NodeSpec
    port: str  # the port's name ("" for a node's attribute, such as ForEach's target)
    data_type: Any
    required: bool

    def label(self) -> str:
        return f"{self.node.name}'s {self.port!r}" if self.port else f"{self.node.name}"


def _type_name(data_type: Any) -> str:
    return getattr(data_type, "__name__", None) if not getattr(data_type, "__args__", None) else \
        str(data_type).replace("typing.", "").replace("earthcut.model.", "")


def _uses(tree: NodeSpec, registry: Registry) -> tuple[dict[str, list[_Use]], dict[str, list[_Use]]]:
    """key -> the uses that read it, and those that write it."""
    readers: dict[str, list[_Use]] = {}
    writers: dict[str, list[_Use]] = {}
    for node in tree.walk():
        if node.kind == "ForEach":
            writers.setdefault(node.params["target"], []).append(_Use(node, "", Any, False))
            readers.setdefault(node.params["source"], []).append(_Use(node, "", Any, True))
            continue
        if node.config is None:  # a composite or decorator
            continue
        cls = registry.load("behaviours", node.kind)
        if node.kind == "SetBlackboard":
            writers.setdefault(node.config.key, []).append(_Use(node, "", Any, False))
        wired = cls.port_table(node.ports)  # the keys py_trees' setup_ports wires the built leaf's ports to
        for table, ports in ((readers, cls.input_ports()), (writers, cls.output_ports())):
            for port, spec in ports.items():
                table.setdefault(wired[port], []).append(_Use(node, port, spec.data_type, spec.required))
    return readers, writers


def check_wiring(tree: NodeSpec, source: LocatedData, registry: Registry,
                 seeded: tuple[str, ...] = keys.SEEDED) -> list[Located]:
    """Located messages for required inputs nobody writes and for leaves that disagree on a key's type."""
    readers, writers = _uses(tree, registry)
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
        typed = [use for use in (*writers.get(key, []), *readers.get(key, [])) if use.data_type not in UNTYPED]
        for use in typed[1:]:
            if use.data_type != typed[0].data_type:
                messages.append(source.locate(use.node.path, message=(
                    f"{use.label()} takes {key} as {_type_name(use.data_type)}, but {typed[0].label()} as "
                    f"{_type_name(typed[0].data_type)}: leaves sharing a key must agree on its type")))
    return messages
