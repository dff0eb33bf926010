"""The numbers of a run's report: final elevation error over the ROI and the hydraulic demand against limits.

Pure functions over arrays, so the report, the tests and any later analysis compute
the same figures from the same data (e.g. from a written ``grids.npz``). Every result
is plain Python (floats, ints, ``None``) ready for JSON; statistics ignore NaN and an
empty input gives ``None`` rather than an error, because a run that stopped early
still gets a report.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.grid import GridSpec
from earthcut.model.hydraulics import HydraulicModel

from .mission.polygon import contains

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: values of ``final_error(..., source=...)``: what the surface was
SOURCES = ("true_terrain", "map")


def roi_mask(grid: GridSpec, polygon: ArrayLike) -> BoolArray:
    """Cells of ``grid`` whose centre lies inside the ROI ``polygon`` (N, 2), as a (ny, nx) mask."""
    poly = np.asarray(polygon, dtype=float)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
        raise ValueError(f"ROI polygon must be (N>=3, 2) vertices, got shape {poly.shape}")
    x, y = grid.centres()
    return contains(poly, np.column_stack([x.ravel(), y.ravel()])).reshape(grid.shape)


def final_error(surface: ArrayLike, target: ArrayLike, mask: ArrayLike, tolerance: float,
                source: str) -> dict[str, Any]:
    """Elevation error ``surface - target`` over the ROI cells of ``mask``.

    ``cells`` is the number of ROI cells; ``unknown_cells`` those among them where the
    surface is NaN (never seen on a map), left out of every statistic; ``no_target_cells``
    those where the target is not finite (also left out). Statistics are over the rest:
    ``mean/median/p95/max_abs_m`` of ``|error|`` (p95 by linear interpolation),
    ``mean_signed_m`` (positive: soil left above the target), ``within_tolerance_fraction``
    (share with ``|error| <= tolerance``). ``None`` where no cell is left.
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    surface, target = np.asarray(surface, dtype=float), np.asarray(target, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if not surface.shape == target.shape == mask.shape:
        raise ValueError(f"shapes differ: surface {surface.shape}, target {target.shape}, mask {mask.shape}")
    unknown = mask & ~np.isfinite(surface)
    no_target = mask & np.isfinite(surface) & ~np.isfinite(target)
    err = (surface - target)[mask & np.isfinite(surface) & np.isfinite(target)]
    result: dict[str, Any] = {
        "mean_abs_m": None, "median_abs_m": None, "p95_abs_m": None, "max_abs_m": None,
        "within_tolerance_fraction": None, "mean_signed_m": None,
        "cells": int(mask.sum()), "unknown_cells": int(unknown.sum()), "no_target_cells": int(no_target.sum()),
        "tolerance_m": float(tolerance), "source": source,
    }
    if err.size:
        abs_err = np.abs(err)
        result.update(
            mean_abs_m=float(abs_err.mean()), median_abs_m=float(np.median(abs_err)),
            p95_abs_m=float(np.percentile(abs_err, 95.0)), max_abs_m=float(abs_err.max()),
            within_tolerance_fraction=float(np.mean(abs_err <= tolerance)), mean_signed_m=float(err.mean()))
    return result


def _hold_weights(times: FloatArray) -> FloatArray:
    """Duration each sample stands for: until the next sample; the last one as long as the one before it."""
    if times.size == 0:
        return times
    if times.size == 1:
        return np.ones(1)
    dt = np.diff(times)
    if np.any(dt < 0):
        raise ValueError("times must not decrease")
    return np.append(dt, dt[-1])


def _peak(values: FloatArray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else None


def limits_summary(times: ArrayLike, flow_ratio: ArrayLike, power_ratio: ArrayLike,
                   saturated: ArrayLike) -> dict[str, Any]:
    """Peak flow and power demand (as multiples of their limits) and the share of time the pump saturated.

    One sample per tick: ``flow_ratio``/``power_ratio`` are what the commands asked of
    the pumps over the limits, ``saturated`` whether the pump had to scale them down.
    A sample holds until the next one (the last one for as long as the interval before
    it), so ``saturated_fraction`` is time-weighted; with one sample it is that sample.
    """
    t = np.asarray(times, dtype=float).ravel()
    flow, power = np.asarray(flow_ratio, dtype=float).ravel(), np.asarray(power_ratio, dtype=float).ravel()
    sat = np.asarray(saturated, dtype=bool).ravel()
    if not t.size == flow.size == power.size == sat.size:
        raise ValueError(f"lengths differ: times {t.size}, flow {flow.size}, power {power.size}, saturated {sat.size}")
    weights = _hold_weights(t)
    total = float(weights.sum())
    fraction = float(np.dot(weights, sat) / total) if total > 0 else (float(sat.mean()) if sat.size else None)
    return {"max_power_ratio": _peak(power), "max_flow_ratio": _peak(flow),
            "saturated_fraction": fraction, "samples": int(t.size)}


def demand_ratios(hydraulics: HydraulicModel, velocities: ArrayLike,
                  pressures: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """What commanded velocities (T, 4) ask at measured pressures (T, 4, 2), over the machine's limits.

    Returns ``(flow_ratio, power_ratio, velocity_ratio)``, each (T,): pump flow over
    ``pump_flow_max``, hydraulic power over ``power_max`` (supplied-side pressure, as the
    pump sees it) and the largest ``|v_i| / velocity_max_i`` over the actuators.
    """
    u = np.asarray(velocities, dtype=float)
    p = np.asarray(pressures, dtype=float)
    if u.ndim != 2 or u.shape[1] != 4 or p.shape != (u.shape[0], 4, 2):
        raise ValueError(f"expected velocities (T, 4) and pressures (T, 4, 2), got {u.shape} and {p.shape}")
    flow = hydraulics.pump_flow(u) / hydraulics.pump_flow_max
    power = hydraulics.power(u, p) / hydraulics.power_max
    speed = np.max(np.abs(u) / hydraulics.velocity_max, axis=-1)
    return flow, power, speed
