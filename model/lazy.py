"""Modules imported on first use: the heavy libraries of plugins and backends (OpenCV, OSQP, KISS-ICP,
matplotlib, PyBullet) stay out of commands that only read a mission.

``earthcut validate`` and ``earthcut tree`` load the chosen plugins and the backend for their
``Config`` models, which live in the same modules as the code that solves and renders. Those
modules name their heavy libraries through :class:`LazyModule` instead of a plain ``import``:
the library is imported when the module first reads one of its attributes — in a run, not in
a check of a file. :func:`lazy_exports` does the same for a package's own names
(``executive/tree``, ``plugins/mapping``): each comes from its submodule when first read.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from types import ModuleType
from typing import Any


class LazyModule:
    """Stands for module ``name`` and imports it (with ``importer``) when an attribute is first read."""

    def __init__(self, name: str, importer: Callable[[str], ModuleType] = importlib.import_module):
        self._name = name
        self._importer = importer
        self._module: ModuleType | None = None

    def __getattr__(self, attribute: str) -> Any:
        if attribute.startswith("__") and attribute.endswith("__"):  # copy, pickle and inspect probe these
            raise AttributeError(attribute)
        if self._module is None:
            self._module = self._importer(self._name)
        value = getattr(self._module, attribute)
        setattr(self, attribute, value)  # found on the proxy from now on: __getattr__ runs once per name
        return value

    def __repr__(self) -> str:
        state = "imported" if self._module is not None else "not imported yet"
        return f"<lazy module {self._name!r} ({state})>"


def lazy_module(name: str) -> Any:
    """Module ``name``, imported when first used (typed ``Any``, as a module's attributes are)."""
    return LazyModule(name)


def lazy_exports(package: str, module_of: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """A package's ``__getattr__`` and ``__dir__`` (PEP 562) for names its submodules define, each imported when
    first read (``module_of``: name -> submodule): importing the package then imports none of them.

    A name read once is kept in the package (later reads do not come here).
    """
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str) -> Any:
        if name not in module_of:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{module_of[name]}", package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *namespace.get("__all__", ())})

    return __getattr__, __dir__
