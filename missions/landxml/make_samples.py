"""Writes the LandXML samples of this folder: slope45's design and a survey of its initial ground, on a real grid.

``python missions/landxml/make_samples.py`` rewrites them; ``tests/test_landxml.py`` checks that the
committed files are what this writes.

The site of ``missions/slope45.yaml`` placed in ETRS89 / UTM zone 32N (EPSG:25832): the site origin at
E 465000, N 5247000 (south Bavaria), site +x pointing 35 deg counter-clockwise from grid east (a grid
bearing of 55 deg), site z = 0 at 312.40 m elevation — :data:`GEOREFERENCE`, the same block as the
mission's ``site.georeference``. Both surfaces are made in the site frame from slope45's own terrains
and written in grid coordinates:

* ``slope45_design.xml`` — the design: surface ``slope45 finished grade`` (slope45's target, a 45 deg
  face from x = 5.5 m to 7.0 m, 1.5 m high) and ``slope45 formation`` (the same 0.2 m lower, as a design
  file carries the layer below the finish). The target is plane pieces, so its TIN has vertices at the
  toe and the crest (the breaklines) and is exact between them.
* ``slope45_survey.xml`` — surface ``existing ground``: slope45's initial ground (a 40 deg bank from
  x = 4.2 m, 2.4 m high, with 5 cm of uneven soil) as a survey would give it, heights to the millimetre at
  nodes 0.25 m apart plus the bank's toe and crest lines (17,808 faces); linear between them, within 3 cm
  of slope45's ground (6 mm rms).

Both cover the site area (x -10..14 m, y -6..13 m) with a metre to spare.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from earthcut.model.georeference import Georeference
from earthcut.model.landxml import TinSurface, grid_tin, write_landxml
from earthcut.model.terrain import SlopeTerrain, UnevenTerrain, heights

HERE = Path(__file__).resolve().parent
GEOREFERENCE = Georeference(crs="EPSG:25832", origin=(465_000.0, 5_247_000.0), rotation=35.0, elevation=312.40)
EPSG, CRS_NAME = 25832, "ETRS89 / UTM zone 32N"
#: the surfaces' extent in the site frame [m]: the site area and a metre round it
X_RANGE, Y_RANGE = (-11.0, 15.0), (-7.0, 14.0)

#: slope45's target and initial ground (missions/slope45.yaml), as terrains
TARGET = SlopeTerrain(kind="slope", angle=45, direction=0, toe=5.5, height=1.5)
GROUND = UnevenTerrain(kind="uneven", amplitude=0.05, wavelength=1.5, seed=7,
                       base=SlopeTerrain(kind="slope", angle=40, direction=0, toe=4.2, height=2.4))
FORMATION_DEPTH = 0.2  # m below the finished grade
SURVEY_SPACING = 0.25  # m between survey nodes


def _in_grid(surface: TinSurface) -> TinSurface:
    """A surface made in the site frame, moved to grid coordinates by :data:`GEOREFERENCE`."""
    x, y, z = surface.points.T
    e, n = GEOREFERENCE.to_grid(x, y)
    return TinSurface(surface.name, np.column_stack([e, n, z + GEOREFERENCE.elevation]), surface.faces)


def design_surfaces() -> list[TinSurface]:
    crest = TARGET.toe + TARGET.height / math.tan(TARGET.angle)
    xs = np.array([X_RANGE[0], -3.0, TARGET.toe, 6.0, 6.5, crest, 11.0, X_RANGE[1]])
    ys = np.linspace(*Y_RANGE, 8)
    xx, yy = np.meshgrid(xs, ys)
    z = heights(TARGET, xx, yy)
    return [_in_grid(grid_tin("slope45 finished grade", xs, ys, z)),
            _in_grid(grid_tin("slope45 formation", xs, ys, z - FORMATION_DEPTH))]


def survey_surface() -> TinSurface:
    base = GROUND.base
    lines = [base.toe, base.toe + base.height / math.tan(base.angle)]  # the bank's toe and crest
    xs = np.unique(np.round(np.concatenate([np.arange(X_RANGE[0], X_RANGE[1] + 1e-9, SURVEY_SPACING), lines]), 6))
    ys = np.arange(Y_RANGE[0], Y_RANGE[1] + 1e-9, SURVEY_SPACING)
    xx, yy = np.meshgrid(xs, ys)
    return _in_grid(grid_tin("existing ground", xs, ys, heights(GROUND, xx, yy)))


def write_samples(folder: Path = HERE) -> list[Path]:
    """Write the two sample files into ``folder``; their paths."""
    design, survey = folder / "slope45_design.xml", folder / "slope45_survey.xml"
    write_landxml(design, design_surfaces(), epsg=EPSG, crs_name=CRS_NAME,
                  description="slope45: 45 deg face, 3.5 m wide and 1.5 m high (earthcut sample)")
    write_landxml(survey, [survey_surface()], epsg=EPSG, crs_name=CRS_NAME, digits=3,
                  description="slope45: existing ground, survey nodes 0.25 m apart (earthcut sample)")
    return [design, survey]


if __name__ == "__main__":
    for path in write_samples():
        print(path)
