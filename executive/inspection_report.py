"""The report's ``inspection`` section: every inspection's figures, scored against the truth too.

The ``Inspect`` leaf judges its reconstruction against the *target* (that is the
machine's own verdict). How good the reconstruction itself was needs the ground it
looked at: :class:`InspectionScorer`, run after every tick beside the truth recorder,
compares each new reconstruction with the backend's true terrain *at the time it was
made* (later digging changes the ground). Backends without a truth leave that out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from earthcut.backends.base import Backend
from earthcut.behaviours.telemetry import InspectionRecord, MissionLog
from earthcut.model.grid import GridSpec
from earthcut.model.terrain import TerrainSpec, heights
from earthcut.plugins.inspection import plots as inspection_plots
from earthcut.plugins.inspection.evaluation import truth_stats

FloatArray = NDArray[np.float64]


@dataclass
class InspectionScorer:
    """After every tick: score reconstructions that appeared since against the backend's truth."""

    backend: Backend
    log: MissionLog
    tolerance: float = 0.01  # m: the share of cells within 1 cm of the truth is reported (within_1cm_fraction)

    def __post_init__(self) -> None:
        self.truth: dict[int, dict[str, Any]] = {}

    def __call__(self, tick: int, now: float) -> None:
        for record in self.log.inspections:
            if record.reconstruction is None or record.index in self.truth:
                continue
            ground = self.backend.ground_truth()
            if ground is None:
                return
            sample = lambda xy, g=ground: g.grid.sample(g.heights, xy)  # noqa: E731 - the truth at this tick
            stats = truth_stats(record.reconstruction, sample, record.roi, self.tolerance)
            self.truth[record.index] = {"median_abs_m": stats.median_abs, "mean_abs_m": stats.mean_abs,
                                        "std_abs_m": stats.std_abs, "max_abs_m": stats.max_abs,
                                        "within_1cm_fraction": stats.fraction_within, "coverage": stats.coverage,
                                        "cells": stats.cells}


def inspection_section(log: MissionLog, scorer: InspectionScorer | None, target: TerrainSpec,
                       out: Path) -> dict[str, Any] | None:
    """The report's ``inspection`` block and each inspection's plots; ``None`` when none ran.

    Top level: the figures of the latest inspection that reconstructed something
    (``median_abs_m`` against the backend's truth where it has one, ``mean_abs_m`` and
    ``coverage`` against the target over its share, ``compute_s``, ``area_m2``) and
    ``passed`` — whether every base location's latest inspection passed; ``list`` has
    every inspection in full.
    """
    if not log.inspections:
        return None
    entries = []
    for record, plain in zip(log.inspections, log.inspection_dicts()):
        entry = dict(plain)
        truth = scorer.truth.get(record.index) if scorer is not None else None
        entry["against_truth"] = truth
        stats = record.stats or {}
        entry["median_abs_m"] = truth.get("median_abs_m") if truth else None
        entry["mean_abs_m"] = stats.get("mean_abs")
        entry["coverage"] = stats.get("coverage")
        entry["area_m2"] = stats.get("area_m2")
        entry["compute_s"] = record.reconstruction.compute_s if record.reconstruction is not None else None
        if record.reconstruction is not None:
            entry["plots"] = _plots(record, target, out)
        entries.append(entry)
    # the figures of the latest inspection that reconstructed something; passed: every base location's last
    ran = [e for e in entries if e.get("mean_abs_m") is not None]
    last = ran[-1] if ran else entries[-1]
    latest_per_base = {e["base_index"]: e for e in entries}
    summary = {key: last.get(key) for key in ("median_abs_m", "mean_abs_m", "coverage", "compute_s", "area_m2")}
    summary["passed"] = all(e.get("passed") is True for e in latest_per_base.values())
    return summary | {"count": len(entries), "reconstructed": len(ran), "list": entries}  # reconstructed: judged ones


def _plots(record: InspectionRecord, target: TerrainSpec, out: Path) -> list[str]:
    recon = record.reconstruction
    xs, ys = recon.grid.centres()
    error = recon.heights - heights(target, xs, ys)
    stem = f"inspection_{record.index}"
    paths = [inspection_plots.plot_error_map(out / f"{stem}_error.png", recon.grid, error, record.roi)]
    if recon.orthophoto is not None:
        paths.append(inspection_plots.plot_orthophoto(out / f"{stem}_orthophoto.png", recon.grid, recon.orthophoto,
                                                      record.roi))
    return [p.name for p in paths]


def reconstruction_on(grid: GridSpec, log: MissionLog) -> FloatArray | None:
    """The latest reconstruction of every cell of ``grid`` (mean of its fine cells), NaN where none."""
    if not any(r.reconstruction is not None for r in log.inspections):
        return None
    result = np.full(grid.size, np.nan)
    for record in log.inspections:  # later inspections overwrite earlier ones
        recon = record.reconstruction
        if recon is None:
            continue
        xs, ys = recon.grid.centres()
        known = np.isfinite(recon.heights)
        flat, inside = grid.flat_index(np.stack([xs[known], ys[known]], axis=-1))
        flat, z = flat[inside], recon.heights[known][inside]
        count = np.bincount(flat, minlength=grid.size)
        total = np.bincount(flat, weights=z, minlength=grid.size)
        seen = count > 0
        result[seen] = total[seen] / count[seen]
    return result.reshape(grid.shape)
