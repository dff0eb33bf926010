"""The shared domain model of earthcut: the excavator, its frames, grids and terrain.

Imported by every other part of earthcut; imports none of them. Start with
:func:`load_machine`, which returns a :class:`Machine` bundling kinematics
(:mod:`.kinematics`), hydraulics (:mod:`.hydraulics`), body boxes (:mod:`.bodies`)
and sensor mounts.

The names below are imported on first use (PEP 562), so that a light submodule — the
command line's argument types, :mod:`.cli_types` — does not pull in numpy and the machine.
"""

from __future__ import annotations

import importlib
from typing import Any

#: name -> the submodule that defines it
_EXPORTS = {"BasePose": "frames", "Transform": "frames", "GridSpec": "grid", "Machine": "machine",
            "load_machine": "machine"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value
