"""The run's height grids on disk: ``grids.npz`` beside ``report.json``.

So that every figure of the report can be recomputed (and re-plotted) from the run's
output alone: the grid's placement (``origin`` (x0, y0), ``cell``), the ROI mask, the
target, the initial ground, the final map estimate and — when there are — the
simulator's true terrain and the inspection's reconstruction. Written atomically, like
the report, so a reader never sees half a file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from earthcut.model.grid import GridSpec

FILENAME = "grids.npz"
#: arrays every file has; ``true_terrain`` and ``reconstruction`` are optional
REQUIRED = ("origin", "cell", "roi_mask", "target", "initial", "map")
OPTIONAL = ("true_terrain", "reconstruction")


def write_grids(path: str | Path, grid: GridSpec, roi_mask: ArrayLike, target: ArrayLike, initial: ArrayLike,
                map: ArrayLike, true_terrain: ArrayLike | None = None,  # noqa: A002 - the array's name in the file
                reconstruction: ArrayLike | None = None) -> Path:
    """Write the grids to ``path`` (a file, or an existing folder to hold ``grids.npz``); returns the file."""
    path = Path(path)
    if path.is_dir():
        path = path / FILENAME
    layers: dict[str, Any] = {"roi_mask": np.asarray(roi_mask, dtype=bool), "target": target, "initial": initial,
                              "map": map, "true_terrain": true_terrain, "reconstruction": reconstruction}
    arrays: dict[str, np.ndarray] = {"origin": np.asarray(grid.origin, dtype=float),
                                     "cell": np.asarray(grid.cell, dtype=float)}
    for name, value in layers.items():
        if value is None:
            continue
        array = value if name == "roi_mask" else np.asarray(value, dtype=float)
        if array.shape != grid.shape:
            raise ValueError(f"{name} has shape {array.shape}, the grid {grid.shape}")
        arrays[name] = array
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as handle:  # a file object: numpy would append ".npz" to a name
        np.savez_compressed(handle, **arrays)
    os.replace(tmp, path)
    return path


def read_grids(path: str | Path) -> dict[str, Any]:
    """The arrays of a ``grids.npz`` (a file, or the folder holding it) and ``grid``, their :class:`GridSpec`."""
    path = Path(path)
    if path.is_dir():
        path = path / FILENAME
    with np.load(path, allow_pickle=False) as data:
        arrays: dict[str, Any] = {name: data[name] for name in data.files}
    missing = [name for name in REQUIRED if name not in arrays]
    if missing:
        raise ValueError(f"{path}: not a grids file, missing {', '.join(missing)}")
    origin = arrays["origin"]
    arrays["grid"] = GridSpec((float(origin[0]), float(origin[1])), float(arrays["cell"]), arrays["target"].shape)
    return arrays
