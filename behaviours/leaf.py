"""What every leaf of the task tree declares, built or not.

A leaf is a py_trees behaviour registered by name under the ``earthcut.behaviours``
entry-point group. Its class says, for the tree builder and for people:

* ``Config`` — a pydantic model of the parameters a ``tree:`` section may give it
  (a :class:`LeafConfig`; kept in a module of its own where most trees give it
  parameters, so that checking a tree need not import the behaviour),
* ``INPUT_PORTS`` / ``OUTPUT_PORTS`` — its ports, py_trees' typed ports
  (:class:`~py_trees.ports.PortsMixin`): each a :class:`Port` with its data type and its
  default blackboard key, which a tree may remap per leaf,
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
from py_trees.common import Status
from py_trees.ports import NoDataAvailable, PortInformation, PortsMixin

from earthcut.model.messages import Fault, FaultSeverity

from . import keys
from .context import MissionContext
from .leaf_config import LeafConfig
from .plugin_gate import PluginFault, guarded


@dataclass(frozen=True, init=False)
class Port(PortInformation):
    """A blackboard key a leaf reads or writes: py_trees' typed port (:class:`~py_trees.ports.PortInformation`:
    data type, required, description, default value) with ``key``, the default location a tree may remap.

    The data type defaults to the key's (:data:`.keys.TYPES`; ``object``: any value). py_trees checks it on
    every read and write; the tree builder checks that the leaves sharing a key agree on it and that every
    required input has a writer (:mod:`earthcut.executive.tree.wiring`).
    """

    key: str = ""

    def __init__(self, key: str, description: str = "", data_type: Any = None, required: bool = True,
                 default_value: Any = None):
        object.__setattr__(self, "key", key)
        super().__init__(data_type=keys.TYPES.get(key, object) if data_type is None else data_type,
                         required=required, description=description, default_value=default_value)


class Leaf(PortsMixin, py_trees.behaviour.Behaviour):
    """Base class of registered leaves: a py_trees behaviour with typed ports (:class:`~py_trees.ports.PortsMixin`).

    Each port is wired to a shared blackboard key: its :class:`Port`'s ``key`` unless the tree remaps it.
    """

    Config: ClassVar[type[LeafConfig]] = LeafConfig
    INPUT_PORTS: ClassVar[dict[str, Port]] = {}  # type: ignore[misc]
    OUTPUT_PORTS: ClassVar[dict[str, Port]] = {}  # type: ignore[misc]
    requires: ClassVar[tuple[str, ...]] = ()
    #: a check: answers SUCCESS or FAILURE on the tick it starts (shown with a "?")
    condition: ClassVar[bool] = False
    #: for a declared leaf that is not built yet: the issue that will build it
    issue: ClassVar[str | None] = None
    summary: ClassVar[str] = ""

    def __init_subclass__(cls, *, register: bool = False, **kwargs: Any) -> None:
        """Leaves are found by entry point (:mod:`earthcut.executive.registry`), not in py_trees' tag registry."""
        super().__init_subclass__(register=register, **kwargs)

    def __init__(self, name: str | None = None, config: LeafConfig | None = None, *,
                 ports: Mapping[str, str] | None = None, context: MissionContext | None = None,
                 kind: str | None = None):
        super().__init__(name=name or self.default_name(), behaviour_class_name=kind or type(self).__name__)
        self.kind = kind or type(self).__name__
        self.config = config if config is not None else self.Config()
        self.context = context if context is not None else MissionContext()
        #: port -> the blackboard key it is wired to (every port: the full table py_trees' setup_ports takes)
        self.ports = self.port_table(ports)
        self.setup_ports(port_remappings=dict(self.ports))

    @classmethod
    def default_name(cls) -> str:
        return cls.__name__ + ("?" if cls.condition else "")

    @classmethod
    def all_ports(cls) -> dict[str, Port]:
        return {**cls.input_ports(), **cls.output_ports()}  # type: ignore[dict-item]

    @classmethod
    def port_names(cls) -> list[str]:
        return list(cls.all_ports())

    @classmethod
    def port_table(cls, ports: Mapping[str, str] | None = None) -> dict[str, str]:
        """Every port -> its key: the tree's remapping (``ports``) where it gives one, else the port's default key.

        A port py_trees is not told about would get a private key of the node's own; earthcut's leaves meet at
        the shared keys, so the table always names every port.
        """
        ports = dict(ports or {})
        unknown = set(ports) - set(cls.port_names())
        if unknown:
            raise ValueError(f"{cls.__name__} has no port {', '.join(sorted(unknown))}")
        return {port: ports.get(port, spec.key) for port, spec in cls.all_ports().items()}

    @classmethod
    def built(cls) -> bool:
        return cls.issue is None

    def read(self, port: str) -> Any:
        """:meth:`get_input` (type-checked), with a leaf's own "nothing there": KeyError where nothing was written
        and the port declares no default, None where None was (the seeded inspection settings, a cleared result)."""
        try:
            return self.get_input(port)
        except NoDataAvailable as missing:
            raise KeyError(str(missing)) from missing
        except NotImplementedError:  # py_trees does not take a None value (yet)
            if self.blackboard_client.get(port) is None:
                return None
            raise

    def write(self, port: str, value: Any) -> None:
        """:meth:`_set_output` (type-checked)."""
        self._set_output(port, value)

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
