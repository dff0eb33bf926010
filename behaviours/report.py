"""``Report``: the last leaf of a mission — the map's final error over the ROI, for the run report.

The run report itself (``report.json``, ``grids.npz``, plots) is written by the
executive *whatever* ends the run, from the mission log and — in simulation — the
true terrain; this leaf marks that the task reached its end and records the map's
own view of the result at that moment (``final_map_error``).
"""

from __future__ import annotations

from py_trees.common import Status
from pydantic import Field

from earthcut.plugins.mapping.base import MappingPlugin

from . import keys
from .leaf import Leaf, LeafConfig, Port


class Report(Leaf):
    """Evaluate the final map against the target over the ROI (the executive writes the report)."""

    summary = "final map error against the target over the ROI"
    requires = ("mapping",)
    INPUT_PORTS = {
        "target": Port(keys.TARGET, "target landscape"),
        "roi": Port(keys.ROI, "region of interest polygon"),
        "tolerances": Port(keys.TOLERANCES, "the mission's tolerances"),
    }
    OUTPUT_PORTS = {"final_map_error": Port(keys.FINAL_MAP_ERROR, "the map's error statistics over the ROI")}

    class Config(LeafConfig):
        tolerance: float | None = Field(None, gt=0, description="[m]; default: the mission's tolerances.final")

    def update(self) -> Status:
        mapper: MappingPlugin = self.context.plugins["mapping"]  # type: ignore[assignment]
        tolerance = self.config.tolerance or float(self.read("tolerances").final)
        stats = mapper.error_against(self.read("target"), self.read("roi"), tolerance)
        self.write("final_map_error", stats)
        self.feedback_message = (f"map: {stats.fraction_within:.0%} of the ROI within {tolerance * 100:.0f} cm, "
                                 f"rms {stats.rms * 100:.1f} cm")
        return Status.SUCCESS
