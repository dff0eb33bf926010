"""The inspection family: what every post-excavation inspection offers the tree.

An inspection plugin turns one *capture* — the stereo pairs of a swing sweep with
the poses the kinematics give for them, the real-time elevation map at the time
and the LiDAR scans taken during the sweep — into a *reconstruction*: a fine
elevation grid of the ground with per-cell statistics and the camera poses it
settled on. The ``Inspect`` leaf judges the reconstruction against the target
(:mod:`.evaluation`) and fuses it into the map, the better measurement of the two.

Implementations provide :meth:`InspectionPlugin.reconstruct`; they may read
everything in the capture but nothing else of the world (no ground truth).
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.messages import LidarScan, StereoPair
from earthcut.plugins.base import Plugin, PluginConfig

from .config import InspectionConfig  # re-exported: the settings live apart (config.py)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PoseSigma:
    """1-sigma uncertainty of a kinematic camera pose prior, in the camera's optical frame."""

    rotation: float = np.radians(0.5)  # rad, about each axis
    translation: float = 0.03  # m, along each axis


@dataclass(frozen=True)
class InspectionCapture:
    """Everything one inspection sweep recorded.

    ``pairs`` are in capture order; each carries the kinematic pose prior of its left
    camera. ``roi`` is the polygon (N, 2) to reconstruct (the base location's share of
    the mission's ROI). ``prior`` is the real-time map when the sweep began: a plugin
    may use it to predict where features go, never as the answer.
    """

    pairs: Sequence[StereoPair]
    roi: FloatArray
    prior: HeightMap | None = None
    scans: Sequence[LidarScan] = ()
    pose_sigma: PoseSigma = PoseSigma()


@dataclass
class Reconstruction:
    """A fine elevation grid of the inspected ground and how it was obtained.

    ``heights`` is NaN where no point fell; ``std`` is the spread of the points in a
    cell and ``counts`` their number; ``variance`` the variance of the cell's height
    estimate (what fusion into the map weighs it by). ``poses`` are the left camera
    poses the plugin settled on (refined, or the priors for a plugin that does not
    refine). ``timings`` holds wall seconds per stage and ``info`` counts (tracks,
    points, costs) for the report.
    """

    grid: GridSpec
    heights: FloatArray
    variance: FloatArray
    std: FloatArray
    counts: NDArray[np.int64]
    poses: list[Transform]
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, float] = field(default_factory=dict)
    orthophoto: NDArray[np.uint8] | None = None  # top-down grey levels (rows along y), plots.ORTHO_SCALE per cell side

    def height_map(self) -> HeightMap:
        """The reconstruction as a height map (variance inf where nothing was reconstructed)."""
        variance = np.where(np.isfinite(self.heights), self.variance, np.inf)
        return HeightMap(self.grid, self.heights, variance)

    @property
    def compute_s(self) -> float:
        """Wall seconds of the whole reconstruction."""
        return float(self.timings.get("total_s", sum(self.timings.values())))


class InspectionPlugin(Plugin, abc.ABC):
    """A post-excavation inspection (plugin family ``inspection``)."""

    family: ClassVar[str] = "inspection"
    Config: ClassVar[type[PluginConfig]] = InspectionConfig

    @abc.abstractmethod
    def reconstruct(self, capture: InspectionCapture) -> Reconstruction:
        """The ground over the capture's ROI, from the capture alone."""


def roi_grid(roi: FloatArray, cell: float, margin: float) -> GridSpec:
    """The grid of ``cell`` covering the ROI polygon's bounding box plus ``margin``."""
    roi = np.asarray(roi, dtype=float)
    lo, hi = roi.min(axis=0) - margin, roi.max(axis=0) + margin
    return GridSpec.covering((float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])), cell)


__all__ = ["InspectionCapture", "InspectionConfig", "InspectionPlugin", "PoseSigma", "Reconstruction", "roi_grid"]
