"""Pictures of an inspection: the error heat map and a top-down orthophoto (the paper's Fig. 10d and 8c).

* :func:`orthophoto` gives each sample of a lattice ``ORTHO_SCALE`` times finer than
  the reconstruction's cells the grey level its point ``(x, y, height)`` has in the
  image that sees it most frontally (the smallest angle off the optical axis),
  bilinear; one pass per image over all samples, no loop over samples or pixels.
  :func:`fill_orthophoto` stores it in the reconstruction.
* :func:`plot_error_map` draws reconstruction minus target over the ROI in cm with a
  diverging colour map symmetric about zero, the ROI outlined.
* :func:`plot_orthophoto` draws the orthophoto with the ROI.

Figures are drawn on matplotlib's Agg canvas (no display, no global pyplot state)
and written as PNGs.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.frames import Transform
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.lazy import lazy_module
from earthcut.model.messages import StereoPair

from .base import Reconstruction
from .evaluation import roi_cells

# imported on first use: a mission check never loads them (model/lazy.py)
cv2 = lazy_module("cv2")
matplotlib = lazy_module("matplotlib")
mpl_figure = lazy_module("matplotlib.figure")
mpl_agg = lazy_module("matplotlib.backends.backend_agg")

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FloatArray = NDArray[np.float64]

DPI = 110
UNKNOWN = "0.3"  # cells without a value: dark grey
ORTHO_SCALE = 4  # orthophoto samples per side of a reconstruction cell (1 cm for 4 cm cells)


def orthophoto_grid(grid: GridSpec, scale: int) -> GridSpec:
    """The grid of an orthophoto taken at ``scale`` samples per side of ``grid``'s cells."""
    return GridSpec(grid.origin, grid.cell / scale, (grid.shape[0] * scale, grid.shape[1] * scale))


def orthophoto(surface: Reconstruction | HeightMap, pairs: Sequence[StereoPair],
               poses: Sequence[Transform] | None = None, scale: int = ORTHO_SCALE) -> NDArray[np.uint8]:
    """Grey levels seen top-down (rows along y), ``scale`` samples per side of each cell of ``surface``.

    Each sample is the point ``(x, y, height)`` — the height bilinear in the surface, its
    own cell's next to an unknown one —
    in the left image that sees it most frontally; 0 where unknown or unseen. ``poses``
    are the left cameras' (one per pair; default: the pairs' priors).
    """
    grid = orthophoto_grid(surface.grid, scale)
    xs, ys = grid.centres()
    xy = np.stack([xs, ys], axis=-1)
    heights = surface.grid.sample(surface.heights, xy)
    iy, ix, _ = surface.grid.cell_of(xy)  # beside an unknown cell: the height of the sample's own cell
    heights = np.where(np.isfinite(heights), heights, surface.heights[iy, ix])
    if poses is not None and len(poses) != len(pairs):
        raise ValueError(f"{len(poses)} poses for {len(pairs)} pairs")
    poses = list(poses) if poses is not None else [p.pose_prior for p in pairs]
    known = np.isfinite(heights)
    points = np.column_stack([xs[known], ys[known], heights[known]])
    best = np.full(points.shape[0], np.inf)
    grey = np.zeros(points.shape[0], dtype=np.float32)
    for pair, pose in zip(pairs, poses):
        local = (points - pose.translation) @ np.asarray(pose.rotation)  # optical frame
        k = pair.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = local[:, 0] / local[:, 2], local[:, 1] / local[:, 2]
        u, v = k.fx * x + k.cx, k.fy * y + k.cy
        off_axis = np.where((local[:, 2] > 0) & (u >= 0) & (u <= k.width - 1) & (v >= 0) & (v <= k.height - 1),
                            x * x + y * y, np.inf)
        better = off_axis < best
        if not better.any():
            continue
        best[better] = off_axis[better]
        # average over about a cell's footprint in the image, not one pixel of the texture
        sigma = 0.4 * k.fx * grid.cell / float(np.median(local[better, 2]))
        source = pair.left.astype(np.float32)
        if sigma > 0.5:
            source = cv2.GaussianBlur(source, (0, 0), sigma)
        grey[better] = _sample(source, u[better], v[better])
    image = np.zeros(grid.shape, dtype=np.uint8)
    image[known] = np.where(np.isfinite(best), np.clip(grey + 0.5, 0, 255), 0).astype(np.uint8)
    return image


def _sample(image: NDArray[np.float32], u: FloatArray, v: FloatArray, width: int = 4096) -> NDArray[np.float32]:
    """Bilinear grey levels at pixels ``(u, v)``; cv2.remap wants maps under 32767 wide, so rows of ``width``."""
    n = u.shape[0]
    rows = -(-n // width)
    maps = []
    for c in (u, v):
        padded = np.zeros(rows * width, dtype=np.float32)
        padded[:n] = c
        maps.append(padded.reshape(rows, width))
    return cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR).ravel()[:n]


def fill_orthophoto(reconstruction: Reconstruction, pairs: Sequence[StereoPair],
                    poses: Sequence[Transform] | None = None) -> Reconstruction:
    """Set ``reconstruction.orthophoto`` from the pairs seen from ``poses``; returns the reconstruction.

    ``poses`` default to the reconstruction's own when there is one per pair, else the pairs' priors.
    """
    if poses is None and len(reconstruction.poses) == len(pairs):
        poses = reconstruction.poses
    reconstruction.orthophoto = orthophoto(reconstruction, pairs, poses)
    return reconstruction


def _figure(grid: GridSpec) -> Figure:
    """A figure shaped for the grid's extent (plus room for a colour bar)."""
    x0, x1, y0, y1 = grid.extent
    width = float(np.clip(5.5 * (x1 - x0) / max(y1 - y0, 1e-9) + 2.5, 5.0, 12.0))
    return mpl_figure.Figure(figsize=(width, 6.0), constrained_layout=True)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mpl_agg.FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path


def _finish(ax: Any, title: str, roi: ArrayLike | None) -> None:
    """ROI outline, title, site axes at equal scale."""
    if roi is not None:
        poly = np.asarray(roi, dtype=float)[:, :2]
        closed = np.vstack([poly, poly[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="black", lw=1.2, label="ROI")
    ax.set_title(title, fontsize=10)
    ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal")


def _summary(error: FloatArray) -> str:
    """A title line on the reconstructed cells' errors [m]."""
    if not error.size:
        return "no reconstructed cell"
    magnitude = 100.0 * np.abs(error)
    return (f"mean |e| {magnitude.mean():.2f} cm, median {np.median(magnitude):.2f} cm,\n"
            f"max {magnitude.max():.1f} cm, {error.size} cells")


def plot_error_map(path: str | Path, grid: GridSpec, error: ArrayLike, roi: ArrayLike | None = None,
                   title: str = "", limit: float | None = None) -> Path:
    """Heat map of ``error`` [m] (reconstruction - target, NaN unknown) in cm; ROI outlined; returns the PNG."""
    error = np.asarray(error, dtype=float)
    if roi is not None:
        error = np.where(roi_cells(grid, roi), error, np.nan)
    finite = error[np.isfinite(error)]
    span = limit if limit is not None else (float(np.percentile(np.abs(finite), 99)) if finite.size else 0.01)
    span_cm = max(100.0 * span, 0.1)
    fig = _figure(grid)
    ax = fig.add_subplot()
    cmap = matplotlib.colormaps["RdBu_r"].with_extremes(bad=UNKNOWN)
    image = ax.imshow(100.0 * error, origin="lower", extent=grid.extent, cmap=cmap, vmin=-span_cm, vmax=span_cm,
                      interpolation="nearest")
    fig.colorbar(image, ax=ax, label="reconstruction - target [cm]")
    _finish(ax, f"{title or 'Inspection: elevation error'}\n{_summary(finite)}", roi)
    return _save(fig, path)


def plot_orthophoto(path: str | Path, grid: GridSpec, image: NDArray[np.uint8], roi: ArrayLike | None = None,
                    title: str = "") -> Path:
    """The top-down grey image per cell (0 = unseen, drawn dark grey) with the ROI; returns the PNG."""
    values = np.where(np.asarray(image) > 0, np.asarray(image, dtype=float), np.nan)
    fig = _figure(grid)
    ax = fig.add_subplot()
    cmap = matplotlib.colormaps["gray"].with_extremes(bad=UNKNOWN)
    ax.imshow(values, origin="lower", extent=grid.extent, cmap=cmap, vmin=0, vmax=255, interpolation="nearest")
    _finish(ax, title or "Inspection: orthophoto", roi)
    return _save(fig, path)


__all__ = ["fill_orthophoto", "orthophoto", "plot_error_map", "plot_orthophoto"]
