"""The figures of a run's report, drawn headless (matplotlib's Agg backend) into PNG files.

One function per figure, each taking plain arrays (what ``grids.npz`` and the report
hold) and returning the PNG's path: elevation before and after, the final error over
the ROI, the hydraulic demand against its limits (the paper's Fig. 10c) and the
mission's timeline of phases per base location. Empty inputs still give a figure
that says so, because a run that stopped early still gets a report. Each ``plot_*``
saves the matplotlib figure its ``*_figure`` twin builds (tests read what it shows there).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402 - after the backend is chosen
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from numpy.typing import ArrayLike  # noqa: E402

from earthcut.model.grid import GridSpec  # noqa: E402

from .evaluation import roi_mask  # noqa: E402

DPI = 110
#: colour of each mission phase on the timeline; other names get the spare colours in turn
PHASE_COLOURS = {
    "approach": "tab:blue", "cut": "tab:brown", "lift": "tab:orange", "convey": "tab:olive",
    "dump": "tab:purple", "tip_grading": "tab:cyan", "inspect": "tab:green", "move": "tab:gray",
}
SPARE_COLOURS = ("tab:pink", "gold", "navy", "teal", "salmon", "lime")
FAILED_COLOUR = "red"
UNKNOWN_COLOUR = "0.3"  # cells never seen: dark grey, apart from every colour map used here


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _closed(polygon: ArrayLike) -> np.ndarray:
    poly = np.asarray(polygon, dtype=float)[:, :2]
    return np.vstack([poly, poly[:1]])


def _xy(base: Any) -> tuple[float, float]:
    """(x, y) of a base location: a ``BasePose``-like object or a sequence starting with x, y."""
    if hasattr(base, "x") and hasattr(base, "y"):
        return float(base.x), float(base.y)
    values = np.asarray(base, dtype=float).ravel()
    return float(values[0]), float(values[1])


def _cmap(name: str, bad: Any = UNKNOWN_COLOUR) -> Any:
    """A named colour map drawing NaN and masked cells in ``bad``."""
    return matplotlib.colormaps[name].with_extremes(bad=bad)


def plot_elevation(path: str | Path, grid: GridSpec, before: ArrayLike, after: ArrayLike, roi_polygon: ArrayLike,
                   base_xy_list: Sequence[Any] = ()) -> Path:
    """Ground before and after the run side by side on one colour scale, with the ROI and the base locations."""
    return _save(elevation_figure(grid, before, after, roi_polygon, base_xy_list), path)


def elevation_figure(grid: GridSpec, before: ArrayLike, after: ArrayLike, roi_polygon: ArrayLike,
                     base_xy_list: Sequence[Any] = ()) -> Figure:
    """The figure :func:`plot_elevation` saves."""
    before, after = np.asarray(before, dtype=float), np.asarray(after, dtype=float)
    both = np.concatenate([before.ravel(), after.ravel()])
    finite = both[np.isfinite(both)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if high <= low:
        low, high = low - 0.5, high + 0.5
    roi = _closed(roi_polygon)
    bases = np.array([_xy(b) for b in base_xy_list]).reshape(-1, 2)
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 5.4), sharex=True, sharey=True, constrained_layout=True)
    for ax, values, title in zip(axes, (before, after), ("before", "after")):
        image = ax.imshow(values, origin="lower", extent=grid.extent, cmap=_cmap("terrain"), vmin=low, vmax=high,
                          interpolation="nearest")
        ax.plot(roi[:, 0], roi[:, 1], color="red", lw=1.5, label="ROI")
        if len(bases):
            ax.plot(bases[:, 0], bases[:, 1], "k^", ms=8, mfc="white", label="base locations")
            for i, (x, y) in enumerate(bases, start=1):
                ax.annotate(f"{i}", (x, y), textcoords="offset points", xytext=(6, 6), fontsize=9)
        ax.set_title(f"elevation {title}")
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y [m]")
    handles, _ = axes[0].get_legend_handles_labels()
    if not np.all(np.isfinite(both)):
        handles.append(Patch(facecolor=UNKNOWN_COLOUR, label="unknown"))
    axes[0].legend(handles=handles, loc="upper left", fontsize=8)
    fig.colorbar(image, ax=list(axes), label="elevation [m]", shrink=0.9)
    return fig


def plot_error(path: str | Path, grid: GridSpec, error: ArrayLike, roi_polygon: ArrayLike, tolerance: float,
               margin: float = 1.0) -> Path:
    """Heat map of ``error`` = surface - target over the ROI's bounding box (plus ``margin`` m), outside masked.

    Diverging colours symmetric about 0 (red: soil left above the target, blue: cut
    too deep), the ± tolerance marked on the colour bar, unknown cells dark grey.
    """
    return _save(error_figure(grid, error, roi_polygon, tolerance, margin), path)


def error_figure(grid: GridSpec, error: ArrayLike, roi_polygon: ArrayLike, tolerance: float,
                 margin: float = 1.0) -> Figure:
    """The figure :func:`plot_error` saves."""
    error = np.asarray(error, dtype=float)
    poly = np.asarray(roi_polygon, dtype=float)[:, :2]
    (x0, y0), (x1, y1) = poly.min(axis=0), poly.max(axis=0)
    sub, (rows, cols) = grid.crop((x0 - margin, x1 + margin), (y0 - margin, y1 + margin))
    in_roi = roi_mask(sub, poly)
    values = np.where(in_roi, error[rows, cols], np.nan)
    finite = values[np.isfinite(values)]
    span = max(float(np.abs(finite).max()) if finite.size else 0.0, 2.0 * tolerance, 1e-3)
    roi = _closed(poly)
    fig, ax = plt.subplots(figsize=(7.5, 6.0), constrained_layout=True)
    cmap = _cmap("RdBu_r", bad=(0.0, 0.0, 0.0, 0.0))  # masked: the grey "unknown" layer or the white axes show
    if sub.size:
        unknown = np.ma.masked_array(np.zeros(sub.shape), mask=~(in_roi & ~np.isfinite(values)))
        ax.imshow(unknown, origin="lower", extent=sub.extent, cmap=matplotlib.colors.ListedColormap([UNKNOWN_COLOUR]),
                  interpolation="nearest")
        image = ax.imshow(np.ma.masked_invalid(values), origin="lower", extent=sub.extent, cmap=cmap, vmin=-span,
                          vmax=span, interpolation="nearest")
        bar = fig.colorbar(image, ax=ax, label="surface - target [m]")
        for level in (-tolerance, tolerance):
            bar.ax.axhline(level, color="black", lw=1.2)
    ax.plot(roi[:, 0], roi[:, 1], color="black", lw=1.2, label="ROI")
    if finite.size:
        share = float(np.mean(np.abs(finite) <= tolerance))
        stats = f"mean |e| {np.mean(np.abs(finite)):.3f} m, max |e| {np.max(np.abs(finite)):.3f} m, " \
                f"{100 * share:.0f}% within"
    else:
        stats = "no known cell in the ROI"
    ax.set_title(f"Elevation error, tolerance ±{tolerance:.2f} m\n{stats}", fontsize=10)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.legend(handles=[Patch(facecolor=UNKNOWN_COLOUR, label="unknown"), ax.lines[0]], loc="upper right", fontsize=8)
    return fig


def plot_limits(path: str | Path, times: ArrayLike, flow_ratio: ArrayLike, power_ratio: ArrayLike,
                ceiling: float = 2.5) -> Path:
    """Power and pump flow the commands demanded over time, as multiples of their limits (1.0 = the limit).

    The axis stops at ``ceiling`` times the limit (values above are drawn at the top);
    the legend gives each peak.
    """
    return _save(limits_figure(times, flow_ratio, power_ratio, ceiling), path)


def limits_figure(times: ArrayLike, flow_ratio: ArrayLike, power_ratio: ArrayLike, ceiling: float = 2.5) -> Figure:
    """The figure :func:`plot_limits` saves: a power panel above a pump-flow panel."""
    t = np.asarray(times, dtype=float).ravel()
    panels = (("power", np.asarray(power_ratio, dtype=float).ravel(), "tab:blue"),
              ("pump flow", np.asarray(flow_ratio, dtype=float).ravel(), "tab:orange"))
    fig, axes = plt.subplots(2, 1, figsize=(11.0, 5.8), sharex=True, constrained_layout=True)
    for ax, (name, ratio, colour) in zip(axes, panels):
        finite = ratio[np.isfinite(ratio)]
        peak = float(finite.max()) if finite.size else float("nan")
        top = min(max(1.2, 1.05 * peak if finite.size else 1.2), ceiling)
        ax.plot(t, np.minimum(ratio, top), color=colour, lw=1.0, label=f"{name} demanded (peak {peak:.2f} x limit)")
        ax.fill_between(t, 1.0, np.minimum(ratio, top), where=ratio > 1.0, color="red", alpha=0.3, lw=0,
                        label="over the limit")
        ax.axhline(1.0, color="black", ls="--", lw=1.0, label="limit")
        ax.set_ylim(0.0, top * 1.02)
        ax.set_ylabel(f"{name} / limit [-]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
        if not t.size:
            ax.text(0.5, 0.5, "no samples", transform=ax.transAxes, ha="center", va="center")
    axes[-1].set_xlabel("machine time [s]")
    axes[0].set_title("Power and pump flow demanded by the commands, against their limits")
    return fig


def _phase_colours(labels: Sequence[str]) -> dict[str, str]:
    colours, spare = {}, iter(SPARE_COLOURS * (1 + len(labels) // len(SPARE_COLOURS)))
    for label in labels:
        colours[label] = PHASE_COLOURS.get(label) or next(spare)
    return colours


def plot_timeline(path: str | Path, spans: Sequence[Mapping[str, Any]]) -> Path:
    """The mission's timeline: one row per lane (e.g. "base 1"), a bar per span coloured by its phase.

    ``spans`` are ``{"start", "end", "lane", "label", "ok"}``; failed spans are hatched
    with a red edge. Lanes are drawn top-down in the order they first appear.
    """
    return _save(timeline_figure(spans), path)


def timeline_figure(spans: Sequence[Mapping[str, Any]]) -> Figure:
    """The figure :func:`plot_timeline` saves: one bar collection per (lane, phase, ok) group."""
    lanes = list(dict.fromkeys(str(s["lane"]) for s in spans))
    labels = list(dict.fromkeys(str(s["label"]) for s in spans))
    ordered = [p for p in PHASE_COLOURS if p in labels] + [p for p in labels if p not in PHASE_COLOURS]
    colours = _phase_colours(ordered)
    row = {lane: i for i, lane in enumerate(lanes)}
    groups: dict[tuple[str, str, bool], list[tuple[float, float]]] = {}
    for s in spans:  # grouped, so each (lane, phase, ok) is one call however many spans there are
        start, end = float(s["start"]), float(s["end"])
        groups.setdefault((str(s["lane"]), str(s["label"]), bool(s.get("ok", True))), []).append(
            (start, max(end - start, 0.0)))
    fig, ax = plt.subplots(figsize=(11.0, 1.6 + 0.55 * max(len(lanes), 1)), constrained_layout=True)
    for (lane, label, ok), bars in groups.items():
        y = row[lane] - 0.35
        if ok:
            ax.broken_barh(bars, (y, 0.7), facecolors=colours[label], edgecolor="none")
        else:
            ax.broken_barh(bars, (y, 0.7), facecolors=colours[label], edgecolor=FAILED_COLOUR, hatch="///", lw=1.5)
    ax.set_yticks(range(len(lanes)), lanes)
    ax.set_ylim(len(lanes) - 0.5 if lanes else 0.5, -0.5)  # first lane on top
    ax.set_xlabel("machine time [s]")
    ax.grid(axis="x", alpha=0.3)
    ax.set_title("Mission timeline")
    handles = [Patch(facecolor=colours[p], label=p) for p in ordered]
    if any(not ok for (_, _, ok) in groups):
        handles.append(Patch(facecolor="white", edgecolor=FAILED_COLOUR, hatch="///", label="failed"))
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    else:
        ax.text(0.5, 0.5, "no spans", transform=ax.transAxes, ha="center", va="center")
    return fig
