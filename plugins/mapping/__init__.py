"""earthcut.plugins.mapping — real-time landscape estimation (plugin family ``mapping``).

``MappingPlugin`` is the family's protocol (:mod:`.base`); ``KalmanGridMapper``
(entry point ``kalman_grid``) is the paper's section-V estimator. See docs/mapping.md.

Each name is imported from its submodule when first read (PEP 562): checking a mission
reads the plugin's config (:mod:`.config`) without the protocol's query and result types.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from earthcut.model.lazy import lazy_exports

#: exported name -> the submodule that defines it
_MODULE_OF = {"MappingPlugin": "base", "KalmanGridConfig": "config", "ErrorStats": "results", "Profile": "results",
              "UpdateStats": "results"}

__all__ = ["ErrorStats", "KalmanGridConfig", "MappingPlugin", "Profile", "UpdateStats"]


__getattr__, __dir__ = lazy_exports(__name__, _MODULE_OF)

if TYPE_CHECKING:
    from .base import MappingPlugin
    from .config import KalmanGridConfig
    from .results import ErrorStats, Profile, UpdateStats
