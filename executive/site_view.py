"""``earthcut show``: a picture of a mission before it runs (the RViz map of the site).

Two panels, drawn headless (matplotlib's Agg backend, imported only by this command):

* **site** — the initial ground over the site area (colour and 0.5 m contours), the ROI,
  each base location with the crawler's footprint (the machine file's undercarriage
  length and width, turned to its yaw), its heading, its reach rings (the nearest and
  farthest tip radius at the target's mean height in the ROI, :mod:`earthcut.model.reach`)
  and its tail-swing circle (``upper.tail_swing_radius``), the dump area (disc or
  polygon), and the part of the ROI each base location can finish, in its colour;
* **ROI** — the soil to remove (initial ground minus target) over the ROI, with the same
  per-base parts outlined and the points no base location can finish crossed out.

"Can finish" is what ``earthcut validate`` reports: the planner's answer per ROI point
(:mod:`.mission.achievable`); where the planner cannot tell, the reach check of
:mod:`.mission.checks` (both the ground and the target within the tip's reach) stands in.
An author sees a base location too close, a dump area in the swing envelope or a lane left
unfinished before spending an hour of simulation on it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402 - after the backend is chosen
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch, Polygon  # noqa: E402

from earthcut.model.grid import GridSpec  # noqa: E402
from earthcut.model.reach import reach  # noqa: E402
from earthcut.model.terrain import heights, rasterize  # noqa: E402

from .mission.achievable import SPACING  # noqa: E402
from .mission.loader import LoadedMission, dump_outline  # noqa: E402
from .mission.polygon import contains, grid_inside  # noqa: E402
from .mission.runtime import cut_volume  # noqa: E402
from .plots import DPI, _closed, _cmap  # noqa: E402

#: most cells along the longer side of the drawn ground (a 500 m site is not drawn at 0.1 m)
MAX_PIXELS = 600
#: colours of the base locations, in order (then again)
BASE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:cyan", "tab:pink", "tab:olive", "tab:red")
DUMP_COLOUR = "saddlebrown"
ROI_COLOUR = "red"
CONTOUR_STEP = 0.5  #: [m] between ground contours


def base_colour(index: int) -> str:
    return BASE_COLOURS[index % len(BASE_COLOURS)]


def finishable_parts(mission: LoadedMission) -> tuple[np.ndarray, np.ndarray, str]:
    """ROI points (N, 2), per base location which of them it can finish (B, N), and how that was decided."""
    if mission.finishable is not None:
        return mission.finishable.points, mission.finishable.by_base, "the planner"
    points = grid_inside(mission.roi_polygon(), SPACING)
    spec = mission.spec
    if not len(points):
        return points.reshape(0, 2), np.zeros((len(spec.base_locations), 0), dtype=bool), "reach"
    z = np.stack([heights(spec.site.ground, points[:, 0], points[:, 1]),
                  heights(spec.target, points[:, 0], points[:, 1])], axis=-1)
    ok = reach(mission.machine.reach_table, mission.base_poses(), points, z).ok  # (P, B)
    return points, ok.T, "reach"


def _mask_image(points: np.ndarray, inside: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A regular-grid image (X, Y, mask) of points on a square lattice, padded by one cell (for contours)."""
    xs, ys = np.unique(np.round(points[:, 0], 6)), np.unique(np.round(points[:, 1], 6))
    step = SPACING
    gx = np.concatenate([[xs[0] - step], xs, [xs[-1] + step]])
    gy = np.concatenate([[ys[0] - step], ys, [ys[-1] + step]])
    mask = np.zeros((len(gy), len(gx)))
    ix = np.searchsorted(gx, np.round(points[:, 0], 6))
    iy = np.searchsorted(gy, np.round(points[:, 1], 6))
    mask[iy, ix] = inside.astype(float)
    X, Y = np.meshgrid(gx, gy)
    return X, Y, mask


def _footprint(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    corners = [(-length / 2, -width / 2), (length / 2, -width / 2), (length / 2, width / 2), (-length / 2, width / 2)]
    return np.array([(x + c * u - s * v, y + s * u + c * v) for u, v in corners])


def _reach_rings(mission: LoadedMission, points: np.ndarray) -> list[tuple[float, float]]:
    """Per base location (nearest, farthest) tip radius at the target's mean height over the ROI (NaN: none)."""
    spec = mission.spec
    sample = points if len(points) else mission.roi_polygon()
    level = float(np.nanmean(heights(spec.target, sample[:, 0], sample[:, 1])))
    table = mission.machine.reach_table
    rings = []
    for pose in mission.base_poses():
        near, far = table.limits(np.array([level - pose.z]))
        rings.append((float(near[0]), float(far[0])))
    return rings


def _draw_parts(ax: Any, points: np.ndarray, by_base: np.ndarray, labels: bool, fill: bool = True) -> list[Patch]:
    handles = []
    if not len(points):
        return handles
    for i, row in enumerate(by_base):
        colour = base_colour(i)
        if row.any():
            X, Y, mask = _mask_image(points, row)
            if fill:
                ax.contourf(X, Y, mask, levels=[0.5, 1.5], colors=[colour], alpha=0.22)
            ax.contour(X, Y, mask, levels=[0.5], colors=[colour], linewidths=1.4)
        if labels:
            handles.append(Patch(facecolor=colour, edgecolor=colour, alpha=0.5,
                                 label=f"base {i + 1} can finish {100 * row.mean():.0f} % of the ROI"))
    return handles


def draw_site(mission: LoadedMission) -> Figure:
    """The figure of ``earthcut show`` (the caller saves or closes it)."""
    spec, machine = mission.spec, mission.machine
    area = spec.site.area
    extent = max(area.x[1] - area.x[0], area.y[1] - area.y[0])
    grid = GridSpec.covering(area.x, area.y, max(spec.site.cell, extent / MAX_PIXELS))
    ground = rasterize(spec.site.ground, grid)
    roi = mission.roi_polygon()
    points, by_base, decided_by = finishable_parts(mission)
    poses = mission.base_poses()
    under, tail = machine.spec.undercarriage, machine.spec.upper.tail_swing_radius

    fig, (site_ax, roi_ax) = plt.subplots(1, 2, figsize=(15.0, 7.2), constrained_layout=True,
                                          gridspec_kw={"width_ratios": [1.35, 1.0]})
    # ---- site
    low, high = float(np.nanmin(ground)), float(np.nanmax(ground))
    rise = max(high - low, 0.1)
    # the colour map's sea blues below the lowest ground and its snow white above the highest: land colours only
    image = site_ax.imshow(ground, origin="lower", extent=grid.extent, cmap=_cmap("terrain"), vmin=low - 0.3 * rise,
                           vmax=high + 0.15 * rise, interpolation="nearest")
    # contours half-way between round heights, where level ground with a little roughness has none
    levels = (np.arange(math.floor(low / CONTOUR_STEP), math.ceil(high / CONTOUR_STEP)) + 0.5) * CONTOUR_STEP
    levels = levels[(levels > low) & (levels < high)]
    if len(levels):
        xs, ys = grid.centres()
        site_ax.contour(xs, ys, ground, levels=levels, colors="black", linewidths=0.4, alpha=0.45)
    fig.colorbar(image, ax=site_ax, label="initial ground [m]", shrink=0.85)
    dump = dump_outline(spec)
    site_ax.add_patch(Polygon(dump, closed=True, facecolor=DUMP_COLOUR, alpha=0.35, edgecolor=DUMP_COLOUR, lw=1.5,
                              hatch="//", label=f"dump area (release {spec.dump_site.release_height:g} m, "
                                                f"pile <= {spec.dump_site.pile_limit:g} m)"))
    parts = _draw_parts(site_ax, points, by_base, labels=True)
    closed = _closed(roi)
    site_ax.plot(closed[:, 0], closed[:, 1], color=ROI_COLOUR, lw=2.0, label="ROI")
    rings = _reach_rings(mission, points)
    for i, (pose, (near, far)) in enumerate(zip(poses, rings)):
        colour = base_colour(i)
        first = i == 0
        site_ax.add_patch(Polygon(_footprint(pose.x, pose.y, pose.yaw, under.length, under.width), closed=True,
                                  facecolor=colour, alpha=0.35, edgecolor="black", lw=0.8,
                                  label=f"crawler footprint ({under.length:g} x {under.width:g} m)" if first else None))
        site_ax.add_patch(Circle((pose.x, pose.y), tail, fill=False, edgecolor="black", ls=":", lw=1.0,
                                 label=f"tail swing (r {tail:g} m)" if first else None))
        if np.isfinite(far):
            for radius in (near, far):
                site_ax.add_patch(Circle((pose.x, pose.y), radius, fill=False, edgecolor=colour, ls="--", lw=1.0,
                                         label="reach at the target's height" if first and radius == far else None))
        arrow = under.length / 2 + 0.8
        site_ax.annotate("", xy=(pose.x + arrow * math.cos(pose.yaw), pose.y + arrow * math.sin(pose.yaw)),
                         xytext=(pose.x, pose.y), arrowprops={"arrowstyle": "->", "color": "black", "lw": 1.2})
        site_ax.plot([pose.x], [pose.y], marker="^", ms=9, mfc=colour, mec="black", ls="none",
                     label=f"base location {i + 1} ({pose.x:g}, {pose.y:g}, {math.degrees(pose.yaw):g} deg)")
        site_ax.annotate(f"{i + 1}", (pose.x, pose.y), textcoords="offset points", xytext=(-12, 6), fontsize=9,
                         fontweight="bold")
    site_ax.set_xlim(*area.x)
    site_ax.set_ylim(*area.y)
    site_ax.set_aspect("equal")
    site_ax.set_xlabel("site x [m]")
    site_ax.set_ylabel("site y [m]")
    site_ax.set_title(f"{spec.name}: site, base locations and dump area")
    handles, _ = site_ax.get_legend_handles_labels()
    site_ax.legend(handles=handles + parts, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=7,
                   frameon=False)

    # ---- ROI: the soil to remove
    margin = 0.5
    (x0, y0), (x1, y1) = roi.min(axis=0) - margin, roi.max(axis=0) + margin
    fine = GridSpec.covering((x0, x1), (y0, y1), min(spec.site.cell, 0.05))
    xs, ys = fine.centres()
    depth = heights(spec.site.ground, xs, ys) - heights(spec.target, xs, ys)
    mask = contains(roi, np.column_stack([xs.ravel(), ys.ravel()])).reshape(fine.shape)
    shown = np.ma.masked_array(depth, mask=~mask)
    span = max(float(np.abs(shown).max()) if mask.any() else 0.0, 0.05)
    cut = roi_ax.imshow(shown, origin="lower", extent=fine.extent, cmap=_cmap("RdYlBu_r", bad=(0, 0, 0, 0)),
                        vmin=-span, vmax=span, interpolation="nearest")
    fig.colorbar(cut, ax=roi_ax, label="initial ground - target [m] (soil to remove)", shrink=0.85)
    _draw_parts(roi_ax, points, by_base, labels=False, fill=False)
    roi_ax.plot(closed[:, 0], closed[:, 1], color=ROI_COLOUR, lw=2.0, label="ROI")
    if len(points):
        missing = ~by_base.any(axis=0)
        if missing.any():
            roi_ax.plot(points[missing, 0], points[missing, 1], "x", color="black", ms=4, ls="none",
                        label="no base location can finish")
    roi_ax.set_xlim(x0, x1)
    roi_ax.set_ylim(y0, y1)
    roi_ax.set_aspect("equal")
    roi_ax.set_xlabel("site x [m]")
    roi_ax.set_title(f"ROI: {cut_volume(mission):.1f} m^3 to cut, tolerance {spec.tolerances.final:g} m; "
                     f"can finish: by {decided_by}", fontsize=10)
    roi_ax.legend(handles=[*roi_ax.get_legend_handles_labels()[0],
                           Line2D([], [], color="0.3", lw=1.4, label="part each base location can finish")],
                  loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=7, frameon=False)
    return fig


def save_site_view(mission: LoadedMission, path: str | Path) -> Path:
    """Draw the mission and save the PNG at ``path`` (its folder made if needed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = draw_site(mission)
    try:
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return path
