"""What a registered leaf declares, readable without importing it (BehaviorTree.CPP's node manifest).

Checking a tree (``earthcut validate``) needs of each leaf only what its class declares:
its ports (key, data type, required), whether it is a condition, whether it is built yet,
the plugin slots it calls, and where its ``Config`` model lives. Importing the class for
that brings in py_trees and everything its behaviour uses (the plugins' result types, the
model's filters): a fifth of ``validate``'s time. A :class:`LeafModel` holds the
declarations as plain data; :meth:`LeafModel.of` reads them off a class, and
:mod:`.leaf_model_cache` keeps those of earthcut's own leaves between runs.

A port's data type is held as its name (:func:`type_id`): two ports agree on a type when
their names are equal, as the types themselves would be (the tree's wiring check compares
them; tests/test_leaf_model.py checks the names tell every pair of declared types apart).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

#: type names (:func:`type_id`) that take any value: a Port's default ``object``, and ``typing.Any``
UNTYPED = ("builtins.object", "typing.Any")


def _plain_class(data_type: Any) -> bool:
    """A class, not a generic alias such as ``list[BasePose]`` (which passes for a class in Python 3.11)."""
    return isinstance(data_type, type) and not getattr(data_type, "__args__", None)


def type_id(data_type: Any) -> str:
    """The full name of a port's data type: ``module.qualname`` for a class, the repr for the rest
    (``list[earthcut.model.frames.BasePose]``, ``typing.Any``)."""
    return f"{data_type.__module__}.{data_type.__qualname__}" if _plain_class(data_type) else repr(data_type)


def type_label(data_type: Any) -> str:
    """A data type as messages show it: the class name, or the generic without its packages
    (``list[frames.BasePose]``)."""
    if _plain_class(data_type):
        return data_type.__name__
    return str(data_type).replace("typing.", "").replace("earthcut.model.", "")


class NotALeaf(Exception):
    """A name registered as a behaviour whose object is not an earthcut leaf."""

    def __init__(self, kind: str, obj: Any):
        super().__init__(f"behaviour {kind!r} is registered but is not an earthcut leaf ({obj!r})")


@dataclass(frozen=True)
class PortModel:
    """One port: its default blackboard key, its data type (:func:`type_id`, and as messages show it), whether
    an input must have a writer, and what it is."""

    key: str
    data_type: str
    type_label: str
    required: bool = True
    description: str = ""

    @property
    def typed(self) -> bool:
        """Whether the port takes one data type (not any value)."""
        return self.data_type not in UNTYPED


@dataclass(frozen=True)
class LeafModel:
    """A leaf class's declarations (see :class:`earthcut.behaviours.leaf.Leaf`) as plain data.

    The methods answer as the class's own of the same name do.
    """

    class_name: str
    inputs: dict[str, PortModel] = field(default_factory=dict)
    outputs: dict[str, PortModel] = field(default_factory=dict)
    requires: tuple[str, ...] = ()
    condition: bool = False
    issue: str | None = None
    summary: str = ""
    #: ``module:qualname`` of its ``Config`` model
    config: str = "earthcut.behaviours.leaf:LeafConfig"
    #: whether its ``Config`` has a field without a default (a tree must give it parameters)
    needs_parameters: bool = False
    #: the Config class itself where the model was read off a loaded class (a leaf defined in a test may not be
    #: importable by name); a cached model imports it by :attr:`config`
    config_class: Any = field(default=None, compare=False, repr=False)

    @classmethod
    def of(cls, leaf: Any, kind: str | None = None) -> LeafModel:
        """The model of the leaf class ``leaf``; :class:`NotALeaf` if it is not one (``kind``: its registered
        name, for the message)."""
        from earthcut.behaviours.leaf import Leaf  # noqa: PLC0415 - reading a class: it is imported already

        if not (isinstance(leaf, type) and issubclass(leaf, Leaf)):
            raise NotALeaf(kind or getattr(leaf, "__name__", repr(leaf)), leaf)
        config = leaf.Config
        return cls(
            class_name=leaf.__name__,
            inputs={name: _port(port) for name, port in leaf.input_ports().items()},
            outputs={name: _port(port) for name, port in leaf.output_ports().items()},
            requires=tuple(leaf.requires), condition=bool(leaf.condition), issue=leaf.issue, summary=leaf.summary,
            config=f"{config.__module__}:{config.__qualname__}",
            needs_parameters=any(f.is_required() for f in config.model_fields.values()), config_class=config)

    # ---------------------------------------------------------------- the class's questions

    def default_name(self) -> str:
        return self.class_name + ("?" if self.condition else "")

    def built(self) -> bool:
        return self.issue is None

    def all_ports(self) -> dict[str, PortModel]:
        return {**self.inputs, **self.outputs}

    def port_names(self) -> list[str]:
        return list(self.all_ports())

    def port_table(self, ports: Mapping[str, str] | None = None) -> dict[str, str]:
        """Every port -> its key: the tree's remapping where it gives one, else the port's default key
        (:meth:`earthcut.behaviours.leaf.Leaf.port_table`)."""
        ports = dict(ports or {})
        unknown = set(ports) - set(self.port_names())
        if unknown:
            raise ValueError(f"{self.class_name} has no port {', '.join(sorted(unknown))}")
        return {port: ports.get(port, spec.key) for port, spec in self.all_ports().items()}

    def config_model(self) -> Any:
        """The ``Config`` model, imported from its module (the leaf's own, unless the leaf keeps it apart)."""
        if self.config_class is not None:
            return self.config_class
        module, _, qualname = self.config.partition(":")
        obj: Any = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
        return obj

    # ---------------------------------------------------------------- as data

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        del data["config_class"]
        return data

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> LeafModel:
        ports = {side: {name: PortModel(**port) for name, port in data[side].items()} for side in ("inputs", "outputs")}
        return cls(**{**data, **ports, "requires": tuple(data["requires"])})


def _port(port: Any) -> PortModel:
    return PortModel(port.key, type_id(port.data_type), type_label(port.data_type), bool(port.required),
                     port.description or "")


__all__ = ["UNTYPED", "LeafModel", "NotALeaf", "PortModel", "type_id", "type_label"]
