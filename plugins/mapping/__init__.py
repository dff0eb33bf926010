"""earthcut.plugins.mapping — real-time landscape estimation (plugin family ``mapping``).

``MappingPlugin`` is the family's protocol (:mod:`.base`); ``KalmanGridMapper``
(entry point ``kalman_grid``) is the paper's section-V estimator. See docs/mapping.md.

Each name is imported from its submodule when first read (PEP 562): checking a mission
reads the plugin's config (:mod:`.config`) without the protocol's query and result types.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: exported name -> the submodule that defines it
_MODULE_OF = {"MappingPlugin": "base", "KalmanGridConfig": "config", "ErrorStats": "results", "Profile": "results",
              "UpdateStats": "results"}

__all__ = ["ErrorStats", "KalmanGridConfig", "MappingPlugin", "Profile", "UpdateStats"]


def __getattr__(name: str) -> Any:
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_MODULE_OF[name]}", __name__), name)
    globals()[name] = value  # read from the module from now on
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:
    from .base import MappingPlugin
    from .config import KalmanGridConfig
    from .results import ErrorStats, Profile, UpdateStats
