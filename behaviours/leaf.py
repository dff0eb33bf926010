"""What every leaf of the task tree declares, built or not.

A leaf is a py_trees behaviour registered by name under the ``earthcut.behaviours``
entry-point group. Its class says, for the tree builder and for people:

* ``Config`` — a pydantic model of the parameters a ``tree:`` section may give it,
* ``inputs`` / ``outputs`` — its ports: blackboard keys it reads and writes (each may
  be remapped per leaf),
* ``requires`` — the plugin slots (``mapping``, ``planning``, ...) it calls,
* ``issue`` — for a leaf that is declared but not built yet, the issue that builds it.
  Such a leaf (:class:`Unbuilt`) FAILS on its first tick and says why: a tree that
  needs it can be shown and validated, never run as if it worked.

Leaves call plugins through one gate (:mod:`.plugin_gate`): what goes wrong in a plugin
becomes a FAILURE of the leaf that called it, with the plugin named, never a traceback.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import py_trees
from py_trees.common import Access, Status
from py_trees.ports import PortInformation
from pydantic import BaseModel, ConfigDict

from earthcut.model.messages import Fault, FaultSeverity

from . import keys
from .context import MissionContext
from .plugin_gate import PluginFault, guarded


@dataclass(frozen=True, init=False)
class Port(PortInformation):
    """A blackboard key a leaf reads or writes: py_trees' typed port (:class:`~py_trees.ports.PortInformation`:
    data type, required, description) with ``key``, the default location a tree may remap.

    The data type defaults to the key's (:data:`.keys.TYPES`); the tree builder checks that the leaves sharing
    a key agree on it and that every required input has a writer (:mod:`earthcut.executive.tree.wiring`).
    """

    key: str = ""

    def __init__(self, key: str, description: str = "", data_type: Any = None, required: bool = True):
        object.__setattr__(self, "key", key)
        super().__init__(data_type=keys.TYPES.get(key, Any) if data_type is None else data_type,
                         required=required, description=description)


class LeafConfig(BaseModel):
    """Base of every leaf's parameters: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class Leaf(py_trees.behaviour.Behaviour):
    """Base class of registered leaves."""

    Config: ClassVar[type[LeafConfig]] = LeafConfig
    inputs: ClassVar[Mapping[str, Port]] = {}
    outputs: ClassVar[Mapping[str, Port]] = {}
    requires: ClassVar[tuple[str, ...]] = ()
    #: a check: answers SUCCESS or FAILURE on the tick it starts (shown with a "?")
    condition: ClassVar[bool] = False
    #: for a declared leaf that is not built yet: the issue that will build it
    issue: ClassVar[str | None] = None
    summary: ClassVar[str] = ""

    def __init__(self, name: str | None = None, config: LeafConfig | None = None, *,
                 ports: Mapping[str, str] | None = None, context: MissionContext | None = None,
                 kind: str | None = None):
        super().__init__(name or self.default_name())
        self.kind = kind or type(self).__name__
        self.config = config if config is not None else self.Config()
        self.context = context if context is not None else MissionContext()
        ports = dict(ports or {})
        unknown = set(ports) - set(self.port_names())
        if unknown:
            raise ValueError(f"{self.kind} has no port {', '.join(sorted(unknown))}")
        self.ports = {port: ports.get(port, spec.key) for port, spec in self.all_ports().items()}
        self.blackboard = self.attach_blackboard_client(name=self.name)
        for port in self.inputs:
            self.blackboard.register_key(key=self.ports[port], access=Access.READ)
        for port in self.outputs:
            self.blackboard.register_key(key=self.ports[port], access=Access.WRITE)

    @classmethod
    def default_name(cls) -> str:
        return cls.__name__ + ("?" if cls.condition else "")

    @classmethod
    def all_ports(cls) -> dict[str, Port]:
        return {**cls.inputs, **cls.outputs}

    @classmethod
    def port_names(cls) -> list[str]:
        return list(cls.all_ports())

    @classmethod
    def built(cls) -> bool:
        return cls.issue is None

    def read(self, port: str) -> Any:
        """The value at an input port (KeyError if nothing was written there yet)."""
        return self.blackboard.get(self.ports[port])

    def write(self, port: str, value: Any) -> None:
        self.blackboard.set(self.ports[port], value, overwrite=True)

    # ---------------------------------------------------------------- plugins

    def call_plugin(self, family: str, method: str, *args: Any, **kwargs: Any) -> Any:
        """``plugin.method(*args, **kwargs)`` of the context's ``family`` plugin, through :meth:`guarded`."""
        return self.guarded(family, method)(*args, **kwargs)

    def guarded(self, family: str, method: str, plugin: Any = None,
                passthrough: tuple[type[BaseException], ...] = ()) -> Callable[..., Any]:
        """The ``family`` plugin's ``method`` (or ``plugin``'s) through the gate (:func:`.plugin_gate.guarded`),
        each fault also recorded in the mission log as a stopping fault for the runner."""
        target = self.context.plugins[family] if plugin is None else plugin
        return guarded(target, family, method, passthrough, on_fault=self._record_plugin_fault)

    def fault_time(self) -> float:
        """Machine time to stamp a fault this leaf records with (NaN with no clock bound: still recorded)."""
        try:
            return self.context.now()
        except Exception:  # noqa: BLE001 - no clock (no backend bound)
            return float("nan")

    def _record_plugin_fault(self, fault: PluginFault) -> None:
        self.context.log.faults.append(Fault(int(fault.code), f"{fault.family}:{fault.plugin}",
                                             f"{self.name}: {fault.text}", self.fault_time(), FaultSeverity.STOP))

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """py_trees' tick, with a :class:`PluginFault` that ``initialise`` or ``update`` let through turned into
        FAILURE (its text as the feedback, :meth:`on_plugin_fault` for the leaf's own clean-up)."""
        try:
            yield from super().tick()
            return
        except PluginFault as caught:
            fault = caught
        self.feedback_message = fault.feedback()
        self.on_plugin_fault(fault)
        self.stop(Status.FAILURE)
        self.status = Status.FAILURE
        yield self

    def on_plugin_fault(self, fault: PluginFault) -> None:
        """What the leaf does when a plugin fault reaches :meth:`tick` (nothing by default)."""


class Unbuilt(Leaf):
    """A declared leaf whose behaviour comes with a later issue: it fails, saying so."""

    issue: ClassVar[str | None] = "unassigned"

    def initialise(self) -> None:
        self.feedback_message = self.not_built_message()

    def update(self) -> Status:
        self.feedback_message = self.not_built_message()
        return Status.FAILURE

    @classmethod
    def not_built_message(cls) -> str:
        return f"not built yet: {cls.__name__} (issue: {cls.issue})"
