"""The mission file's ``zones:`` section: where the machine must not go on this site.

Three kinds, each with a ``name`` the messages use (docs/missions.md, "Zones"):

* ``exclusion``: a polygon in the site frame with a height range ``z: [low, high]`` (default: the
  whole column) that no part of the machine enters or swings over;
* ``overhead_lines``: a polyline of 3-D points with a ``clearance`` radius no part comes within;
* ``buried_services``: a polygon with a ``depth`` below the initial ground the bucket stays above.

This module checks each value on its own; what needs the rest of the mission (the ROI, the base
locations, the dump site, the machine) is in :mod:`.zone_checks`. :meth:`Zones.site_zones` turns
the section into the model's :class:`~earthcut.model.zones.SiteZones`.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.terrain import TerrainSpec, rasterize
from earthcut.model.zones import BuriedService, ExclusionZone, OverheadLine, SiteZones

Point2 = tuple[float, float]
Point3 = tuple[float, float, float]

#: most vertices of a zone's polygon or points of a line (as the ROI's polygon)
MAX_POINTS = 200


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


class ExclusionZoneSpec(_Strict):
    """A polygon no part of the machine may enter or swing over, between two heights."""

    name: str = Field(min_length=1, description="what the zone is (named in every message about it)")
    vertices: list[Point2] = Field(min_length=3, max_length=MAX_POINTS,
                                   description=f"site [x, y] of each vertex, in order (either way round) [m], 3 to "
                                               f"{MAX_POINTS}")
    z: tuple[float, float] | None = Field(None, description="[low, high] site heights the zone spans [m]; default: "
                                                            "the whole column")

    @field_validator("z")
    @classmethod
    def _ordered(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        if value is not None and value[0] >= value[1]:
            raise ValueError(f"must be [low, high] with low < high (got [{value[0]:g}, {value[1]:g}])")
        return value


class OverheadLineSpec(_Strict):
    """A line (a power line, a cable) no part of the machine may come within ``clearance`` of."""

    name: str = Field(min_length=1, description="what the line is (named in every message about it)")
    points: list[Point3] = Field(min_length=2, max_length=MAX_POINTS,
                                 description=f"site [x, y, z] of each point along the line [m], 2 to {MAX_POINTS}")
    clearance: float = Field(gt=0, le=50, description="least distance any part keeps from the line [m]")


class BuriedServiceSpec(_Strict):
    """A buried pipe or cable: over its polygon the bucket stays above ``depth`` below the initial ground."""

    name: str = Field(min_length=1, description="what the service is (named in every message about it)")
    vertices: list[Point2] = Field(min_length=3, max_length=MAX_POINTS,
                                   description=f"site [x, y] of each vertex, in order (either way round) [m], 3 to "
                                               f"{MAX_POINTS}")
    depth: float = Field(gt=0, le=50, description="how far below the initial ground the bucket may reach over the "
                                                  "polygon [m] (the service's cover less a safety allowance)")


class Zones(_Strict):
    """Where the machine must not go: exclusion zones, overhead lines, buried services."""

    # ``[]`` rather than ``default_factory=list``: pydantic copies a mutable default for each instance, and reads a
    # factory's signature when the model is built (a C builtin's by tokenizing its text: 8 ms of a first one)
    exclusion: list[ExclusionZoneSpec] = Field([], description="polygons no part enters or swings over")
    overhead_lines: list[OverheadLineSpec] = Field([], description="lines no part comes within clearance of")
    buried_services: list[BuriedServiceSpec] = Field([], description="polygons the bucket stays above a depth over")

    @model_validator(mode="after")
    def _unique_names(self) -> "Zones":
        seen: set[str] = set()
        for zone in (*self.exclusion, *self.overhead_lines, *self.buried_services):
            if zone.name in seen:
                raise ValueError(f"two zones are named '{zone.name}': give each zone its own name (messages name "
                                 f"them)")
            seen.add(zone.name)
        return self

    @property
    def empty(self) -> bool:
        return not (self.exclusion or self.overhead_lines or self.buried_services)

    def site_zones(self, ground: TerrainSpec, cell: float) -> SiteZones:
        """The zones as the model's :class:`SiteZones`; a buried service's ground is the initial ground over it."""
        exclusions = tuple(ExclusionZone(z.name, np.array(z.vertices, dtype=float),
                                         *(z.z if z.z is not None else (-math.inf, math.inf)))
                           for z in self.exclusion)
        lines = tuple(OverheadLine(line.name, np.array(line.points, dtype=float), line.clearance)
                      for line in self.overhead_lines)
        services = []
        for s in self.buried_services:
            v = np.array(s.vertices, dtype=float)
            (x0, y0), (x1, y1) = v.min(axis=0) - cell, v.max(axis=0) + cell
            grid = GridSpec.covering((float(x0), float(x1)), (float(y0), float(y1)), cell)
            services.append(BuriedService(s.name, v, s.depth, HeightMap(grid, rasterize(ground, grid))))
        return SiteZones(exclusions, lines, tuple(services))


__all__ = ["BuriedServiceSpec", "ExclusionZoneSpec", "OverheadLineSpec", "Zones"]
