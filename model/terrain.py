"""Terrain surfaces: the site's initial ground and the target landscape.

A terrain is written in a mission file as one of a few parametric kinds or a
height-map file, and evaluated here as heights ``z(x, y)`` in the site frame —
by the simulator (initial ground), the planners (target line in the excavation
plane) and the report (error against the target).

Kinds (``kind:`` key):

* ``plane`` — level ground at ``height``.
* ``slope`` — level at ``base_height`` up to the toe, then rising at ``angle``
  toward ``direction`` until ``height`` above the base, level again beyond (a bank
  or a cut face; an angle of 90 deg is a vertical wall).
* ``slope_crater`` — a slope with a bowl-shaped crater of ``radius`` and ``depth``.
* ``uneven`` — any of the above plus smooth seeded noise of ``amplitude`` at
  ``wavelength`` (reproducible from ``seed``).
* ``heightmap`` — a ``.npy`` or ``.csv`` array of heights [m] on a grid of ``cell``
  metres with its lower-left cell centre at ``origin``; bilinear in between.
* ``landxml`` — a TIN ``surface`` of a LandXML ``file`` (:mod:`.landxml`), a design or a
  survey in grid coordinates, placed in the site frame by a ``georeference``
  (:mod:`.georeference`; a mission fills in ``site.georeference``); linear on each face,
  NaN off the surface. The file is read once per version (:func:`landxml_heights`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from .georeference import IDENTITY, Georeference
from .grid import GridSpec
from .units import degrees

FloatArray = NDArray[np.float64]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


class PlaneTerrain(_Spec):
    kind: Literal["plane"]
    height: float = Field(0.0, description="[m]")


class SlopeTerrain(_Spec):
    kind: Literal["slope"]
    angle: degrees(gt=0, le=90) = Field(description="inclination of the face [deg], 0 < angle <= 90")
    direction: degrees(ge=-360, le=360) = Field(0.0, description="heading the face rises toward [deg] (0 = +x)")
    toe: float = Field(description="distance of the toe from the site origin along the direction [m]")
    height: float = Field(gt=0, description="rise of the face above base_height [m]")
    base_height: float = Field(0.0, description="[m]")


class SlopeCraterTerrain(SlopeTerrain):
    kind: Literal["slope_crater"]  # type: ignore[assignment]
    crater_centre: tuple[float, float] = Field(description="site [x, y] [m]")
    crater_radius: float = Field(gt=0, description="[m]")
    crater_depth: float = Field(gt=0, description="[m]")


class HeightMapTerrain(_Spec):
    kind: Literal["heightmap"]
    file: Path = Field(description=".npy or .csv array of heights [m], rows along y")
    origin: tuple[float, float] = Field(description="site [x, y] of the first cell's centre [m]")
    cell: float = Field(gt=0, description="spacing [m]")


class LandXmlTerrain(_Spec):
    kind: Literal["landxml"]
    file: Path = Field(description="LandXML 1.2 file of TIN surfaces (points 'northing easting elevation')")
    surface: str | None = Field(None, description="name of the <Surface> to read; may be left out when the file "
                                                  "holds one")
    georeference: Georeference | None = Field(
        None, description="where the site frame lies in the file's coordinates; default: the mission's "
                          "site.georeference (without one, the file is in site coordinates)")


BaseTerrain = Annotated[PlaneTerrain | SlopeTerrain | SlopeCraterTerrain | HeightMapTerrain | LandXmlTerrain,
                        Field(discriminator="kind")]


class UnevenTerrain(_Spec):
    kind: Literal["uneven"]
    base: BaseTerrain
    amplitude: float = Field(gt=0, le=5, description="standard deviation of the noise [m]")
    wavelength: float = Field(gt=0, description="typical bump size [m]")
    seed: int = 0


TerrainSpec = Annotated[PlaneTerrain | SlopeTerrain | SlopeCraterTerrain | HeightMapTerrain | LandXmlTerrain
                        | UnevenTerrain, Field(discriminator="kind")]


def _slope(spec: SlopeTerrain, x: FloatArray, y: FloatArray) -> FloatArray:
    along = x * math.cos(spec.direction) + y * math.sin(spec.direction) - spec.toe
    if spec.angle >= math.pi / 2 - 1e-9:
        rise = np.where(along > 0.0, spec.height, 0.0)
    else:
        rise = np.clip(along * math.tan(spec.angle), 0.0, spec.height)
    return spec.base_height + rise


def _noise(spec: UnevenTerrain, x: FloatArray, y: FloatArray) -> FloatArray:
    """Smooth random field: a sum of seeded plane waves (band-limited, reproducible anywhere)."""
    rng = np.random.default_rng(spec.seed)
    waves = 24
    k = 2.0 * np.pi / spec.wavelength * rng.uniform(0.6, 1.6, waves)
    heading = rng.uniform(0.0, 2.0 * np.pi, waves)
    phase = rng.uniform(0.0, 2.0 * np.pi, waves)
    z = np.zeros(np.broadcast(x, y).shape)
    for kw, hw, pw in zip(k, heading, phase):
        z += np.cos(kw * (x * np.cos(hw) + y * np.sin(hw)) + pw)
    return spec.amplitude * z * math.sqrt(2.0 / waves)


def _heightmap(spec: HeightMapTerrain) -> tuple[GridSpec, FloatArray]:
    path = spec.file
    values = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter=",")
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or min(values.shape) < 2:
        raise ValueError(f"{path}: a height map must be a 2D array of at least 2 x 2 heights")
    origin = (spec.origin[0] - spec.cell / 2.0, spec.origin[1] - spec.cell / 2.0)
    return GridSpec(origin, spec.cell, values.shape), values


@functools.lru_cache(maxsize=8)
def _landxml_cached(resolved: str, mtime_ns: int, size: int, surface: str | None, given: str) -> object:
    from .landxml import TinHeights, read_landxml  # noqa: PLC0415 - only where a LandXML terrain is used

    return TinHeights(read_landxml(given, surface))


def landxml_heights(file: str | Path, surface: str | None = None) -> Callable[[ArrayLike, ArrayLike], FloatArray]:
    """The evaluator of a LandXML file's TIN surface, ``z(easting, northing)`` in the file's grid (NaN off it):
    read, checked and triangle-indexed once per file version (path, modification time and size); a mistake is a
    :class:`earthcut.model.landxml.LandXmlError` naming ``file`` as given."""
    path = Path(file)
    try:
        stat = path.stat()
        key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    except OSError:
        key = (str(path), 0, 0)  # read_landxml says what is wrong with it
    return _landxml_cached(*key, surface, str(path))  # type: ignore[return-value]


def landxml_of(spec: object) -> "LandXmlTerrain | None":
    """The LandXML surface a terrain is (or is an uneven terrain on), else None."""
    if isinstance(spec, UnevenTerrain):
        spec = spec.base
    return spec if isinstance(spec, LandXmlTerrain) else None


def heights(spec: TerrainSpec, x: ArrayLike, y: ArrayLike) -> FloatArray:
    """Terrain heights at site points (arrays broadcast)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if isinstance(spec, PlaneTerrain):
        return np.full(np.broadcast(x, y).shape, spec.height)
    if isinstance(spec, SlopeCraterTerrain):
        z = _slope(spec, x, y)
        d2 = ((x - spec.crater_centre[0]) ** 2 + (y - spec.crater_centre[1]) ** 2) / spec.crater_radius**2
        return z - spec.crater_depth * np.clip(1.0 - d2, 0.0, None)
    if isinstance(spec, SlopeTerrain):
        return _slope(spec, x, y)
    if isinstance(spec, UnevenTerrain):
        return heights(spec.base, x, y) + _noise(spec, x, y)
    if isinstance(spec, HeightMapTerrain):
        grid, values = _heightmap(spec)
        # beyond the outermost cell centres the border values extend outward
        xs, ys = grid.x_centres(), grid.y_centres()
        cx, cy = np.clip(x, xs[0], xs[-1]), np.clip(y, ys[0], ys[-1])
        return grid.sample(values, np.stack(np.broadcast_arrays(cx, cy), axis=-1))
    if isinstance(spec, LandXmlTerrain):
        georeference = spec.georeference or IDENTITY
        easting, northing = georeference.to_grid(*np.broadcast_arrays(x, y))
        return landxml_heights(spec.file, spec.surface)(easting, northing) - georeference.elevation
    if callable(spec):  # z(x, y): a target raised over hard ground (model.hard_ground.FlooredTarget), a function
        return np.broadcast_to(np.asarray(spec(x, y), dtype=float), np.broadcast(x, y).shape)
    raise TypeError(f"unknown terrain {spec!r}")


def rasterize(spec: TerrainSpec, grid: GridSpec) -> FloatArray:
    """Heights at the cell centres of a grid, shape ``grid.shape``."""
    xs, ys = grid.centres()
    return heights(spec, xs, ys)
