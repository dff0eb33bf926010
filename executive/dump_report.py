"""The dump area in the run report: the pile against its limits, and where each load really landed.

Two sources, neither the task's own belief:

* the pile: the final ground (the simulator's truth) less the initial ground, over the dump
  area and :data:`NEAR` around it — its volume, peak height above the original ground, how much
  of it lies outside the area, and its nearest distance to each base location's tail-swing
  envelope;
* the landing of each load (:class:`DumpRecorder`): the true ground over the area is snapshot when a
  cycle's dump phase starts and again :data:`SETTLE_S` after it ends (the soil in the air has
  landed by then) or when the next cycle cuts; the centroid of what rose in between, against the
  landing point the planner chose for that cycle (``CycleRecord.landing``).

``offset_m`` keeps its meaning — how far the dumped soil's centroid lies from where it was meant
to go — with the target now the chosen landing points (their centroid, weighted by each load's
planned volume), or the area's centre where no cycle chose one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from earthcut.backends.base import Backend
from earthcut.behaviours.telemetry import CycleRecord, MissionLog
from earthcut.model.dump_area import SWING_CLEARANCE, DumpArea, envelope_clearance
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec

from .mission import polygon

FloatArray = NDArray[np.float64]

#: how far around the dump area raised ground counts as the pile [m]
NEAR = 1.5
#: ground raised by more than this counts as pile (for its extent) [m]
PILE_MIN = 0.05
#: after a dump phase ends, the poured soil has landed and slid within this much machine time [s]
SETTLE_S = 2.0
#: a measured landing needs at least this much soil to have risen [m^3]
MIN_LANDED = 0.01


def near_mask(area: DumpArea, xs: FloatArray, ys: FloatArray, margin: float = NEAR) -> NDArray[np.bool_]:
    """Cells in the dump area or within ``margin`` of it."""
    x0, x1, y0, y1 = area.bounds
    box = (xs >= x0 - margin) & (xs <= x1 + margin) & (ys >= y0 - margin) & (ys <= y1 + margin)
    out = np.zeros(xs.shape, dtype=bool)
    points = np.column_stack([xs[box], ys[box]])
    out[box] = polygon.distances_to_polygon(points, np.asarray(area.outline, dtype=float)) <= margin
    return out


def centroid(xs: FloatArray, ys: FloatArray, weight: FloatArray) -> tuple[float, float]:
    total = float(weight.sum())
    return float((xs * weight).sum() / total), float((ys * weight).sum() / total)


@dataclass
class DumpRecorder:
    """Per-dump landings measured on the backend's true ground (nothing on a backend without one)."""

    backend: Backend
    log: MissionLog
    area: DumpArea
    landings: list[dict[str, Any]] = field(default_factory=list)
    _window: tuple[slice, slice] | None = None
    _grid: GridSpec | None = None
    _pending: tuple[CycleRecord, FloatArray] | None = None
    _seen: set[int] = field(default_factory=set)

    def _snapshot(self) -> FloatArray | None:
        truth = self.backend.ground_truth()
        if truth is None:
            return None
        if self._window is None:
            x0, x1, y0, y1 = self.area.bounds
            self._grid, self._window = truth.grid.crop((x0 - NEAR, x1 + NEAR), (y0 - NEAR, y1 + NEAR))
        return np.array(truth.heights[self._window], dtype=float)

    def __call__(self, tick: int, now: float) -> None:
        cycle = self.log.current_cycle
        if self._pending is not None:
            pending, _ = self._pending
            dump = pending.phases[-1] if pending.phases else None
            settled = dump is not None and np.isfinite(dump.end) and now >= dump.end + SETTLE_S
            cutting = cycle is not pending and cycle is not None and any(p.phase == "cut" for p in cycle.phases)
            if settled or cutting or pending.status == "stopped":
                self._measure()
        if cycle is None or cycle.index in self._seen or not cycle.phases or cycle.phases[-1].phase != "dump":
            return
        self._seen.add(cycle.index)
        before = self._snapshot()
        if before is not None:
            self._pending = (cycle, before)

    def finish(self) -> None:
        """Measure a dump still waiting to settle (at the end of the run)."""
        if self._pending is not None:
            self._measure()

    def _measure(self) -> None:
        assert self._pending is not None
        cycle, before = self._pending
        self._pending = None
        after = self._snapshot()
        if after is None or self._grid is None:
            return
        xs, ys = self._grid.centres()
        rise = np.clip(after - before, 0.0, None) * near_mask(self.area, xs, ys)
        volume = float(rise.sum()) * self._grid.cell**2
        entry: dict[str, Any] = {"cycle": cycle.index, "base_location": cycle.base_index + 1, "landed_m3": volume,
                                 "target": None if cycle.landing is None else [cycle.landing["x"], cycle.landing["y"]],
                                 "planned_m3": None if cycle.landing is None else cycle.landing["volume"],
                                 "landed": None, "error_m": None}
        if volume >= MIN_LANDED:
            cx, cy = centroid(xs, ys, rise)
            entry["landed"] = [cx, cy]
            if cycle.landing is not None:
                entry["error_m"] = float(np.hypot(cx - cycle.landing["x"], cy - cycle.landing["y"]))
        self.landings.append(entry)


def landing_summary(recorder: DumpRecorder | None) -> dict[str, Any]:
    """Mean and largest distance between chosen and true landing points, and every dump's record."""
    if recorder is None:
        return {"method": None, "count": 0, "mean_m": None, "max_m": None, "dumps": []}
    errors = [d["error_m"] for d in recorder.landings if d["error_m"] is not None]
    return {"method": "per_dump_truth", "count": len(errors),
            "mean_m": float(np.mean(errors)) if errors else None,
            "max_m": float(np.max(errors)) if errors else None, "dumps": recorder.landings}


def planned_target(area: DumpArea, log: MissionLog) -> tuple[float, float]:
    """Where the loads were meant to go: the chosen landing points' centroid weighted by their planned volume
    (cycles that reached their dump), or the area's centre."""
    chosen = [c.landing for c in log.cycles if c.landing is not None and any(p.phase == "dump" for p in c.phases)]
    if not chosen:
        return area.centre
    w = np.array([max(c["volume"], 1e-6) for c in chosen])
    return centroid(np.array([c["x"] for c in chosen]), np.array([c["y"] for c in chosen]), w)


def dump_section(area: DumpArea, bases: list[BasePose], tail_swing_radius: float, grid: GridSpec,
                 initial: FloatArray, final: FloatArray, log: MissionLog,
                 recorder: DumpRecorder | None) -> dict[str, Any]:
    """The report's ``dump`` block: the pile (on ``final``, the true ground) and the landings."""
    xs, ys = grid.centres()
    raised = np.clip(np.nan_to_num(final - initial), 0.0, None)
    near = near_mask(area, xs, ys)
    inside = area.contains(xs, ys)
    cell2 = grid.cell**2
    volume = float(raised[near].sum() * cell2)
    section: dict[str, Any] = {
        "area": {"outline": np.round(np.asarray(area.outline, dtype=float), 3).tolist(), "centre": list(area.centre),
                 "release_height_m": area.release_height, "max_pile_height_m": area.max_pile_height},
        "volume_m3": volume, "raised_total_m3": float(raised.sum() * cell2),
        "outside_area_m3": float(raised[near & ~inside].sum() * cell2),
        "landing": landing_summary(recorder),
    }
    target = planned_target(area, log)
    section["target"] = list(target)
    if volume < 1e-3:
        section.update(offset_m=None, peak_height_m=0.0, swing_envelope=None)
        return section
    cx, cy = centroid(xs[near], ys[near], raised[near])
    pile = near & (raised > PILE_MIN)
    clearance = envelope_clearance(np.column_stack([xs[pile], ys[pile]]), bases, tail_swing_radius)
    section.update(
        offset_m=float(np.hypot(cx - target[0], cy - target[1])), centroid=[cx, cy],
        peak_height_m=float(raised[near].max()),
        below_max_pile_height=bool(raised[near].max() <= area.max_pile_height),
        swing_envelope={"tail_swing_radius_m": tail_swing_radius, "clearance_wanted_m": SWING_CLEARANCE,
                        "per_base_location": [{"index": i + 1, "clearance_m": float(clearance[:, i].min())
                                               if len(clearance) else None} for i in range(len(bases))]})
    return section


__all__ = ["DumpRecorder", "dump_section", "landing_summary", "near_mask", "planned_target"]
