"""Plugins, backends and behaviours, found by name through entry points.

Each family is an entry-point group; a third-party package adds a member by
installing itself. Members are loaded lazily — listing them imports nothing — and a
member whose module fails to import is reported plainly ("... is installed but failed
to load: ..."), never as a traceback. Tests (and embedding programs) add members in
code with :meth:`Registry.add`, or swap the whole registry with :func:`using`.

A plugin or backend may also name its pydantic ``Config`` model in the family's config
group (``earthcut.mpc.config``: ``osqp = "earthcut.plugins.mpc.config:OsqpMpcConfig"``,
see :data:`CONFIG_GROUPS`), in a module that imports none of the member's solvers:
checking a mission (``earthcut validate``, ``tree``, ``schema``) then loads the configs
only (:meth:`Entry.config_model`), and the member itself when something uses it. A member
without one has its config read off the loaded class (``cls.Config``), as before.
"""

from __future__ import annotations

import difflib
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

from .leaf_model import LeafModel
from .leaf_model_cache import LeafModelCache

#: family -> entry-point group
GROUPS: dict[str, str] = {
    "mapping": "earthcut.mapping",
    "planning": "earthcut.planning",
    "mpc": "earthcut.mpc",
    "inspection": "earthcut.inspection",
    "backends": "earthcut.backends",
    "behaviours": "earthcut.behaviours",
}
PLUGIN_FAMILIES = ("mapping", "planning", "mpc", "inspection")
#: family -> entry-point group naming a member's Config model (member name -> "module:Class"), for the families
#: whose members have one; the class must be the member's ``Config`` (tests/test_executive_registry.py checks)
CONFIG_GROUPS: dict[str, str] = {family: f"{GROUPS[family]}.config" for family in (*PLUGIN_FAMILIES, "backends")}

_LABELS = {"backends": "backend", "behaviours": "behaviour"}


def label(family: str) -> str:
    """``mapping`` -> ``mapping plugin``, ``backends`` -> ``backend``."""
    return _LABELS.get(family, f"{family} plugin")


class RegistryError(Exception):
    """A name could not be resolved to a loaded member."""


class UnknownEntry(RegistryError):
    def __init__(self, family: str, name: str, installed: list[str]):
        self.family, self.name, self.installed = family, name, installed
        message = f"unknown {label(family)} {name!r}"
        close = difflib.get_close_matches(name, installed, n=1, cutoff=0.6)
        if close:
            message += f"; did you mean {close[0]!r}?"
        message += f"; installed: {', '.join(installed)}" if installed else f"; no {label(family)} is installed"
        super().__init__(message)


class LoadFailed(RegistryError):
    def __init__(self, family: str, name: str, reason: str):
        self.family, self.name, self.reason = family, name, reason
        super().__init__(f"{label(family)} {name!r} is installed but failed to load: {reason}")


_UNLOADED = object()


@contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Send what an import prints to stdout (PyBullet prints its build time from C) to stderr instead.

    Commands such as ``earthcut tree --format yaml`` write machine-readable stdout; loading
    a plugin or backend on the way must not add to it.
    """
    try:
        stdout_fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real stdout (captured in memory): nothing to guard
        yield
        return
    sys.stdout.flush()
    saved = os.dup(stdout_fd)
    try:
        os.dup2(sys.stderr.fileno(), stdout_fd)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, stdout_fd)
        os.close(saved)


@dataclass
class Entry:
    """One member of a family: where it comes from and, once loaded, the object."""

    family: str
    name: str
    source: str  # "module:attribute", or where it was added in code
    distribution: str | None
    loader: Callable[[], Any] = field(repr=False)
    _object: Any = field(default=_UNLOADED, repr=False)
    error: str | None = None
    #: loads the member's Config model alone (its config entry point); None: read it off the loaded member
    config_loader: Callable[[], Any] | None = field(default=None, repr=False)
    config_source: str | None = None  # "module:attribute" of the config entry point
    _config: Any = field(default=_UNLOADED, repr=False)
    _leaf_model: LeafModel | None = field(default=None, repr=False)  # a behaviour's declarations, once read

    def load(self) -> Any:
        """The member (class or object); :class:`LoadFailed` if importing it fails."""
        if self._object is _UNLOADED and self.error is None:
            try:
                with _stdout_to_stderr():
                    self._object = self.loader()
            except Exception as exc:  # noqa: BLE001 - any import-time failure is reported, not raised
                self.error = f"{type(exc).__name__}: {exc}"
        if self.error is not None:
            raise LoadFailed(self.family, self.name, self.error)
        return self._object

    @property
    def builtin(self) -> bool:
        """Whether this is one of earthcut's own entry points (its sources are earthcut's: its leaf model is
        cached, its Config's defaults are tested to validate)."""
        return self.distribution == "earthcut" and self.source.startswith("earthcut.")

    @property
    def loaded(self) -> bool:
        """Whether the member itself has been imported (or tried)."""
        return self._object is not _UNLOADED or self.error is not None

    def config_model(self) -> Any:
        """The member's ``Config`` (None if it has none), importing only its config module where it names one.

        :class:`LoadFailed` if the config module, or (without one) the member, fails to import.
        """
        if self._config is _UNLOADED:
            if self.config_loader is None:
                self._config = getattr(self.load(), "Config", None)
            else:
                try:
                    with _stdout_to_stderr():
                        self._config = self.config_loader()
                except Exception as exc:  # noqa: BLE001 - reported like a member that fails to import
                    raise LoadFailed(self.family, self.name, f"its config {self.config_source}: "
                                                             f"{type(exc).__name__}: {exc}") from None
        return self._config

    def try_load(self) -> Any | None:
        try:
            return self.load()
        except LoadFailed:
            return None


class _DistributionNames:
    """The name of each entry point's distribution, read once per distribution.

    ``Distribution.name`` parses the distribution's METADATA file on every call (the standard
    library caches nothing); one distribution holds all of earthcut's entry points, so reading
    it per entry point took a third of the registry's start-up (``earthcut validate``).
    """

    def __init__(self) -> None:
        self._names: dict[int, tuple[Any, str | None]] = {}  # id(dist) -> (dist, its name): the dist kept alive

    def of(self, point: metadata.EntryPoint) -> str | None:
        dist = getattr(point, "dist", None)
        if dist is None:
            return None
        known = self._names.get(id(dist))
        if known is None or known[0] is not dist:
            known = self._names[id(dist)] = (dist, dist.name)
        return known[1]


def _installed(groups: set[str]) -> dict[str, list[metadata.EntryPoint]]:
    """The installed distributions' entry points in ``groups``, by group, in ``sys.path`` order (a name installed
    twice: the first wins, below). One pass over them: one ``select`` per group matched every installed entry point
    twelve times over, a third of the registry's start-up."""
    found: dict[str, list[metadata.EntryPoint]] = {}
    for dist in metadata.distributions():
        for point in dist.entry_points:
            if point.group in groups:
                found.setdefault(point.group, []).append(point)
    return found


class Registry:
    """The members of every family by name (entry points, plus any added in code)."""

    def __init__(self, *, entry_points: bool = True):
        self._entries: dict[str, dict[str, Entry]] = {family: {} for family in GROUPS}
        self._leaf_cache: LeafModelCache | None = None
        if entry_points:
            self._discover()

    def _discover(self) -> None:
        installed = _installed({*GROUPS.values(), *CONFIG_GROUPS.values()})
        names = _DistributionNames()
        for family, group in GROUPS.items():
            for point in installed.get(group, ()):
                if point.name in self._entries[family]:
                    continue  # first installed wins; a duplicate would be ambiguous anyway
                self._entries[family][point.name] = Entry(
                    family, point.name, point.value, names.of(point), point.load)
        for family, group in CONFIG_GROUPS.items():
            for point in installed.get(group, ()):
                entry = self._entries[family].get(point.name)
                if entry is None or entry.config_loader is not None:
                    continue  # a config without its member names nothing; the first installed wins
                dist = getattr(point, "dist", None)
                if entry.distribution is not None and dist is not None and names.of(point) != entry.distribution:
                    continue  # only the member's own distribution says where its config is
                entry.config_loader, entry.config_source = point.load, point.value

    def add(self, family: str, name: str, obj: Any = None, *, loader: Callable[[], Any] | None = None,
            source: str = "added in code") -> Entry:
        """Register ``obj`` (or what ``loader`` returns when first asked) under ``name``.

        Replaces an entry point of that name, so tests can stand in for real members.
        """
        if family not in GROUPS:
            raise ValueError(f"unknown family {family!r}; families: {', '.join(GROUPS)}")
        entry = Entry(family, name, source, None, loader if loader is not None else (lambda: obj))
        self._entries[family][name] = entry
        return entry

    def remove(self, family: str, name: str) -> None:
        self._entries[family].pop(name, None)

    def names(self, family: str) -> list[str]:
        return sorted(self._entries[family])

    def entries(self, family: str) -> list[Entry]:
        return [self._entries[family][n] for n in self.names(family)]

    def entry(self, family: str, name: str) -> Entry:
        try:
            return self._entries[family][name]
        except KeyError:
            raise UnknownEntry(family, name, self.names(family)) from None

    def load(self, family: str, name: str) -> Any:
        """The member ``name`` of ``family``; :class:`UnknownEntry` or :class:`LoadFailed` if not to be had."""
        return self.entry(family, name).load()

    def config_model(self, family: str, name: str) -> Any:
        """The ``Config`` model of member ``name`` (see :meth:`Entry.config_model`), without its solvers if it can."""
        return self.entry(family, name).config_model()

    def leaf_model(self, name: str) -> LeafModel:
        """What the leaf ``name`` declares (:class:`.leaf_model.LeafModel`): for earthcut's own leaves from the
        cache (:mod:`.leaf_model_cache`) without importing them, for the rest read off the loaded class.

        :class:`UnknownEntry` or :class:`LoadFailed` as :meth:`load`; :class:`.leaf_model.NotALeaf` for a
        behaviour that is not an earthcut leaf.
        """
        entry = self.entry("behaviours", name)
        if entry._leaf_model is None:
            cached = self._own_leaves().get(name) if entry.builtin else None
            entry._leaf_model = cached if cached is not None else LeafModel.of(entry.load(), name)
        return entry._leaf_model

    def _own_leaves(self) -> LeafModelCache:
        if self._leaf_cache is None:
            own = {entry.name: entry.source for entry in self.entries("behaviours") if entry.builtin}
            self._leaf_cache = LeafModelCache(own, lambda name: LeafModel.of(self.load("behaviours", name), name))
        return self._leaf_cache


_default: Registry | None = None


def default_registry() -> Registry:
    """The process-wide registry (entry points of the installed distributions)."""
    global _default
    if _default is None:
        _default = Registry()
    return _default


@contextmanager
def using(registry: Registry) -> Iterator[Registry]:
    """Make ``registry`` the default for the duration (tests inject members this way)."""
    global _default
    previous = _default
    _default = registry
    try:
        yield registry
    finally:
        _default = previous
