"""Where the site frame lies in a projected coordinate system (a design or survey file's grid).

A mission's ``site.georeference`` ties the site frame (x forward from the first base
location, y to the left, z up; :mod:`earthcut.model.terrain`) to the grid coordinates a
LandXML file (:mod:`earthcut.model.landxml`) is written in — easting, northing and
elevation of a projected CRS such as EPSG:25832 (ETRS89 / UTM zone 32N):

* ``origin`` — grid easting and northing of the site origin [m];
* ``rotation`` — the direction of site +x, counter-clockwise from grid east [deg]
  (as the site's own headings are measured from site +x): 0 puts site +x on grid east and
  site +y on grid north, 90 puts site +x on grid north and site +y on grid west. A
  surveyor's *grid bearing* of site +x (clockwise from grid north) is ``90 - rotation``;
* ``elevation`` — the grid elevation of site z = 0 [m] (site z = elevation - this);
* ``crs`` — the coordinate system's name or EPSG code: informative (no projection is
  computed), but when a LandXML file names its own EPSG code the two must agree.

So ``E = E0 + x cos(r) - y sin(r)``, ``N = N0 + x sin(r) + y cos(r)``, ``Z = z + elevation``:
a rotation and a translation, no scale. Site distances are *grid* distances; a projection's
scale factor (0.9996 on a UTM central meridian, 0.4 mm over a 1 m cut) is not applied.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from .units import degrees

FloatArray = NDArray[np.float64]


class Georeference(BaseModel):
    """The site frame's place in a projected coordinate system (see the module's docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)

    crs: str = Field("", description="the projected coordinate system, e.g. 'EPSG:25832' (informative; a LandXML "
                                     "file that names another EPSG code is refused)")
    origin: tuple[float, float] = Field(description="grid [easting, northing] of the site origin [m]")
    rotation: degrees(ge=-360, le=360) = Field(0.0, description="direction of site +x, counter-clockwise from grid "
                                                                "east [deg] (0: site +x east, +y north; grid bearing "
                                                                "of site +x = 90 - rotation)")
    elevation: float = Field(0.0, description="grid elevation of site z = 0 [m]")

    def to_grid(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Site ``(x, y)`` -> grid ``(easting, northing)`` (arrays broadcast)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        return self.origin[0] + c * x - s * y, self.origin[1] + s * x + c * y

    def to_site(self, easting: ArrayLike, northing: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Grid ``(easting, northing)`` -> site ``(x, y)`` (the inverse of :meth:`to_grid`)."""
        de = np.asarray(easting, dtype=float) - self.origin[0]
        dn = np.asarray(northing, dtype=float) - self.origin[1]
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        return c * de + s * dn, -s * de + c * dn

    def epsg(self) -> int | None:
        """The EPSG code ``crs`` names (``EPSG:25832``, ``epsg 25832``, ``25832``), None when it names none."""
        text = self.crs.strip().upper().replace("EPSG", "").lstrip(": ")
        return int(text) if text.isdigit() else None


#: the georeference of a file written in site coordinates: grid easting = site x, northing = site y
IDENTITY = Georeference(origin=(0.0, 0.0))

__all__ = ["Georeference", "IDENTITY"]
