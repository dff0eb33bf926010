"""The mapping family: what every landscape estimator offers the rest of earthcut.

A mapping plugin turns LiDAR scans (and the arm's motion) into a 2.5D elevation
estimate of the site. The planners read the *current landscape line* from it
(:meth:`MappingPlugin.profile`) and check the arm against it; the behaviour tree
asks whether the ROI is seen (:meth:`MappingPlugin.coverage`) and how far it is
from the target (:meth:`MappingPlugin.error_against`) to choose between normal
digging and tip grading and to decide whether the tolerance is met.

An implementation provides :meth:`update`, :meth:`estimate` and :meth:`reset`; the queries here
are written once on top of :meth:`estimate` (a :class:`HeightMap`), so every
estimator answers them the same way. After a crawler move, :meth:`relocalise` says how far
odometry is off (:mod:`.relocalisation`).
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.frames import BasePose
from earthcut.model.grid import HeightMap
from earthcut.model.messages import LidarScan
from earthcut.plugins.base import Plugin

from . import queries
from .queries import Target
from .results import ErrorStats, Profile, UpdateStats

if TYPE_CHECKING:  # importing KISS-ICP takes a quarter of a second: only when relocalising
    from .relocalisation import Relocalisation

FloatArray = NDArray[np.float64]

class MappingPlugin(Plugin, abc.ABC):
    """A real-time landscape estimator (plugin family ``mapping``)."""

    family: ClassVar[str] = "mapping"

    @abc.abstractmethod
    def update(self, scans: Sequence[LidarScan], swept_q: ArrayLike | None = None, time: float | None = None,
               base: BasePose | None = None) -> UpdateStats:
        """One filter step over the scans of a time window.

        ``swept_q`` are the configurations ``(K, 4)`` the arm went through since the last
        update (in order, on crawler pose ``base``); ``time`` is the window's end
        (default: the latest scan's time).
        """

    @abc.abstractmethod
    def estimate(self) -> HeightMap:
        """The current estimate: heights (NaN where never observed) and variances (inf there)."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget everything: every cell back to never observed."""

    def fuse(self, measurement: HeightMap) -> int:
        """Fuse another estimate of the ground (an inspection's reconstruction) into the map.

        Returns the number of map cells it updated. An estimator that cannot take one says so.
        """
        raise NotImplementedError(f"the {self.name or type(self).__name__} mapping plugin cannot fuse height maps")

    def relocalise(self, before: Sequence[LidarScan], after: Sequence[LidarScan]) -> Relocalisation:
        """How far odometry is off after a crawler move: the correction to compose on top of the prior.

        ``before``: the cabin LiDAR's scans just before the move (posed correctly); ``after``:
        those after it (posed from odometry with the prior applied). Registers them with
        :func:`.relocalisation.relocalise`, the machine's body boxes rejecting its self-hits and
        this map's estimate an extra target, with the config's ``relocalisation`` section if it
        has one. Call it before the after-scans go into :meth:`update`: scans posed from
        drifted odometry would smear the map.
        """
        from .config import RelocalisationConfig
        from .relocalisation import relocalise

        config = getattr(self.config, "relocalisation", None)
        if not isinstance(config, RelocalisationConfig):
            config = RelocalisationConfig()
        return relocalise(before, after, self.machine, self.estimate(), config)

    # ---------------------------------------------------------------- queries on the estimate

    def elevation_at(self, xy: ArrayLike) -> FloatArray:
        """Bilinear elevation at site points ``(..., 2)``; NaN where a neighbouring cell is unknown."""
        return self.estimate().at(xy)

    def variance_at(self, xy: ArrayLike) -> FloatArray:
        """Variance of the cell holding each site point ``(..., 2)`` (inf if never observed or off the map)."""
        return queries.variance_at(self.estimate(), xy)

    def profile(self, base: BasePose, swing: float, radii: ArrayLike, width: float = 0.0,
                reduce: Literal["max", "mean", "min"] = "max") -> Profile:
        """The landscape line in the excavation plane at ``swing`` from crawler pose ``base``.

        With ``width > 0`` the map is sampled across that width (e.g. the bucket's) and
        reduced with ``reduce`` — ``max`` is the conservative choice for collision checks.
        """
        return queries.profile(self.estimate(), self.machine.kinematics, base, swing, radii, width, reduce)

    def coverage(self, roi: ArrayLike, max_variance: float | None = None) -> float:
        """Share of the ROI polygon's cells observed (and, if given, with variance <= ``max_variance``)."""
        return queries.coverage(self.estimate(), roi, max_variance)

    def error_against(self, target: Target, roi: ArrayLike, tolerance: float | tuple[float, float]) -> ErrorStats:
        """Error of the estimate against a target landscape inside an ROI polygon (site xy, (m, 2))."""
        return queries.error_stats(self.estimate(), target, roi, tolerance)

    def render(self, path: str | Path, roi: ArrayLike | None = None, title: str | None = None,
               base: BasePose | None = None) -> Path:
        """Write elevation and confidence maps side by side to a PNG (like the paper's Fig. 4)."""
        from .render import render_map

        return render_map(self.estimate(), path, roi=roi, title=title, base=base)
