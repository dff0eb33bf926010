"""Plugins, backends and behaviours, found by name through entry points.

Each family is an entry-point group; a third-party package adds a member by
installing itself. Members are loaded lazily — listing them imports nothing — and a
member whose module fails to import is reported plainly ("... is installed but failed
to load: ..."), never as a traceback. Tests (and embedding programs) add members in
code with :meth:`Registry.add`, or swap the whole registry with :func:`using`.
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

    def try_load(self) -> Any | None:
        try:
            return self.load()
        except LoadFailed:
            return None


class Registry:
    """The members of every family by name (entry points, plus any added in code)."""

    def __init__(self, *, entry_points: bool = True):
        self._entries: dict[str, dict[str, Entry]] = {family: {} for family in GROUPS}
        if entry_points:
            self._discover()

    def _discover(self) -> None:
        installed = metadata.entry_points()  # one scan of the installed distributions, not one per group
        for family, group in GROUPS.items():
            for point in installed.select(group=group):
                if point.name in self._entries[family]:
                    continue  # first installed wins; a duplicate would be ambiguous anyway
                dist = getattr(point, "dist", None)
                self._entries[family][point.name] = Entry(
                    family, point.name, point.value, dist.name if dist else None, point.load)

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
