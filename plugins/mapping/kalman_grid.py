"""``kalman_grid``: the paper's real-time landscape estimator (section V).

A 2.5D elevation grid whose cells follow the stochastic landscape dynamics of
eq. (1) — a random walk (Q_w per second), or, where the bucket's cutting edge
swept below the estimate, the edge's height with variance Q_u — and are updated
with the LiDAR points of each time window by MAP fusion under the measurement
model of eq. (2), ``y ~ N(x, (1 + C d^2) v)``.

One :meth:`KalmanGridMapper.update`:

1. predict: random walk of every observed cell over the time since the last update;
2. bucket sweep (case A) along ``swept_q``;
3. points: range check and sensor -> site per scan;
4. body-box rejection per scan at its configuration (Fig. 4c); cell index and offset from the cell centre;
5. slope correction (:mod:`.slope`), air band, gate and change detection (:mod:`.gating`);
6. MAP fusion per cell from per-cell sums (:mod:`.fusion`).

Everything per point or per cell is vectorised; loops run over scans and boxes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.bodies import BoxSet
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.machine import Machine
from earthcut.model.messages import LidarScan

from .base import MappingPlugin
from .cells import locate, transform_rows
from .config import KalmanGridConfig
from .fusion import ElevationState, accumulate, coarsen, count_points, fuse
from .gating import ChangeDetector, drop_air, gate
from .rejection import TurnedBoxes, boxes_at, footprint_cells, range_mask, swing_turned
from .results import UpdateStats
from .scratch import Scratch
from .slope import cell_gradients
from .sweep import swept_cells

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]

#: a cell's slope is recomputed once it or a neighbour has moved by more than this [m]
#: (the correction is then off by at most a quarter of it at the cell's edge)
SLOPE_REFRESH = 0.005

#: the point counts of an update without scans
_NO_POINTS = {f.name: 0 for f in fields(UpdateStats) if f.name not in ("time", "cells_swept")}


class KalmanGridMapper(MappingPlugin):
    """Grid-based 2.5D elevation map with a Kalman-like MAP update per cell."""

    name = "kalman_grid"
    Config = KalmanGridConfig
    #: the cells, the change candidates and what the slope correction and the freezing learnt
    resume_fields = ("state", "changes", "_frozen", "_gradient", "_gradient_fresh", "_last_q", "_last_base",
                     "_version", "last_stats")
    config: KalmanGridConfig

    def __init__(self, machine: Machine, config: KalmanGridConfig | None = None):
        super().__init__(machine, config)
        cfg = self.config
        self.grid = GridSpec.covering(cfg.x_range, cfg.y_range, cfg.cell)
        self.state = ElevationState.empty(self.grid)
        self.changes = ChangeDetector(self.grid.size, cfg.change_sigma, cfg.change_min, cfg.change_min_points,
                                      cfg.change_confirm)
        self._freeze_select = np.array([link in cfg.freeze_links for link in machine.bodies.links], dtype=bool)
        self._fixed = np.array([link == "base" for link in machine.bodies.links], dtype=bool)  # boxes that do not swing
        self._turned: tuple[tuple[BasePose, float], TurnedBoxes | None] | None = None
        self._frozen = np.zeros(self.grid.size + 1, dtype=bool)
        self._gradient = np.zeros((2, self.grid.size + 1))  # rise per cell along x and y (slope correction)
        self._gradient_fresh = np.zeros(self.grid.size + 1, dtype=bool)
        self._scratch = Scratch()
        self._last_q: NDArray[np.float64] | None = None
        self._last_base: BasePose | None = None
        self._version = 0
        self._cached: tuple[int, HeightMap] | None = None
        #: statistics of the latest update
        self.last_stats: UpdateStats | None = None

    # ---------------------------------------------------------------- family protocol

    def reset(self) -> None:
        self.state = ElevationState.empty(self.grid)
        self.changes.reset()
        self._gradient_fresh.fill(False)
        self._last_q = None
        self._last_base = None
        self._version += 1

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._cached = None  # the estimate of the map before

    def estimate(self) -> HeightMap:
        if self._cached is None or self._cached[0] != self._version:
            self._cached = (self._version, HeightMap(self.grid, self.state.heights(), self.state.variance()))
        return self._cached[1]

    def fuse(self, measurement: HeightMap) -> int:
        """Fuse a finer height map (the inspection's reconstruction) cell by cell, in information form.

        Each map cell it fills becomes one measurement (:func:`.fusion.coarsen`); the cell's
        estimate moves toward it by the ratio of their information, as a scan's points do.
        """
        cells, heights, information = coarsen(measurement, self.grid)
        if cells.size == 0:
            return 0
        state = self.state
        residual = heights - state.mean[cells]
        fuse(state, cells, state.info[cells].copy(), information, information * residual)
        self._moved(cells)
        self._version += 1
        return int(cells.size)

    def due(self, time: float) -> bool:
        """Whether a window of ``time_window`` has passed since the last update."""
        return self.state.time is None or time - self.state.time >= self.config.time_window - 1e-9

    def range_variance(self, sensor: str) -> float:
        """v of eq. (2) for a sensor [m^2]: the config's, else the LiDAR's range noise squared."""
        if self.config.range_variance is not None:
            return self.config.range_variance
        try:
            return float(self.machine.mount(sensor).range_noise) ** 2  # type: ignore[union-attr]
        except (AttributeError, KeyError):
            lidars = (self.machine.spec.sensors.cabin_lidar, self.machine.spec.sensors.boom_lidar)
            return max(float(lidar.range_noise) for lidar in lidars) ** 2

    def swing_tolerance(self, sensor: str) -> float:
        """Swing offset [rad] through which the crawler's boxes are turned for this sensor's points.

        ``swing_sigmas`` times the swing's noise (the config's, else the machine file's
        encoder noise) for a sensor on a link that swings; 0 for one on the crawler. A
        sensor the machine file does not name is taken to swing.
        """
        cfg = self.config
        sigma = (np.radians(cfg.swing_noise_deg) if cfg.swing_noise_deg is not None
                 else self.machine.spec.sensors.swing_encoder.sigma)
        try:
            link = self.machine.mount(sensor).link  # type: ignore[union-attr]
        except (AttributeError, KeyError):
            link = "cabin"
        return 0.0 if link == "base" else cfg.swing_sigmas * sigma

    def update(self, scans: Sequence[LidarScan], swept_q: ArrayLike | None = None, time: float | None = None,
               base: BasePose | None = None) -> UpdateStats:
        cfg = self.config
        state = self.state
        scans = list(scans)
        if time is None:
            time = max((s.time for s in scans), default=state.time if state.time is not None else 0.0)
        if state.time is not None:
            state.predict(time - state.time, cfg.q_walk, self._scratch.get("grid.work", self.grid.size + 1))
        state.time = time if state.time is None else max(state.time, time)
        self._version += 1

        frozen_parts: list[IndexArray] = []
        cells_swept = self._sweep(swept_q, base if base is not None else (scans[-1].base if scans else None),
                                  frozen_parts)
        counts = self._fuse_points(scans, frozen_parts) if scans else _NO_POINTS
        state.clear_spare()
        self.last_stats = UpdateStats(time=float(time), cells_swept=cells_swept, **counts)
        return self.last_stats

    # ---------------------------------------------------------------- steps

    def _sweep(self, swept_q: ArrayLike | None, base: BasePose | None, frozen_parts: list[IndexArray]) -> int:
        """Eq. (1) case (A): cells the cutting edge passed below the estimate take its height, variance Q_u."""
        if swept_q is None:
            return 0
        q = np.asarray(swept_q, dtype=float).reshape(-1, 4)
        if q.size == 0:
            return 0
        base = base or BasePose()
        if self._last_q is not None and self._last_base == base:
            q = np.vstack([self._last_q, q])  # continue the path from where the last update left it
        self._last_q, self._last_base = q[-1].copy(), base
        step = self.config.sweep_step or self.grid.cell / 2.0
        cells, edge_z = swept_cells(self.machine.kinematics, q, base, self.machine.spec.bucket.width, step, self.grid,
                                    np.tan(np.radians(self.config.max_slope_deg)))
        state = self.state
        below = (state.info[cells] > 0.0) & (edge_z < state.mean[cells])
        state.mean[cells[below]] = edge_z[below]
        state.info[cells[below]] = 1.0 / self.config.q_bucket
        frozen_parts.append(cells)
        self._moved(cells[below])
        return int(np.count_nonzero(below))

    def _collect(self, scans: list[LidarScan], frozen_parts: list[IndexArray],
                 counts: dict[str, int]) -> tuple[IndexArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """The points that may be ground: cell index, height, offset from the cell centre (cell units) and v
        of each (compact scratch views).

        Drops points out of range (per sensor, before any other work) and inside the
        body boxes (the crawler's turned through the swing's uncertainty,
        :func:`.swing_turned`); points off the grid or beyond the z limits get the spare cell. Adds
        the footprints of the ``freeze_links`` boxes to ``frozen_parts``.
        """
        cfg, grid, scratch = self.config, self.grid, self._scratch
        spare = grid.size
        received = int(sum(len(s.points) for s in scans))
        x, y, z = scratch.get("x", received), scratch.get("y", received), scratch.get("z", received)
        v = scratch.get("v", received)
        slices: list[slice] = []
        n = 0
        for scan in scans:
            points = np.asarray(scan.points, dtype=float).reshape(-1, 3)
            m = len(points)
            in_range = scratch.get("in_range", m, np.bool_)
            range_mask(points, cfg.min_range, cfg.max_range, in_range, scratch.get("tmp", m), scratch.get("tmp2", m))
            rows = np.flatnonzero(in_range)
            sl = slice(n, n + rows.size)
            transform_rows(scan.pose.rotation, scan.pose.translation, points, rows, x[sl], y[sl], z[sl], scratch)
            v[sl] = self.range_variance(scan.sensor)
            slices.append(sl)
            n += rows.size
        x, y, z, v = x[:n], y[:n], z[:n], v[:n]
        counts["points"] = received
        counts["rejected_range"] = received - n

        # the machine seeing itself (Fig. 4c), and where dust and falling dirt come from
        machine_point = scratch.get("on_machine", n, np.bool_)  # every point is in one scan's slice
        all_boxes = boxes_at(self.machine, [np.asarray(s.q, dtype=float) for s in scans], [s.base for s in scans])
        for scan, boxes, sl in zip(scans, all_boxes, slices):
            machine_point[sl] = boxes.contains_xyz(x[sl], y[sl], z[sl], cfg.body_margin)
            turned = self._turned_crawler(boxes, scan)
            if turned is not None:  # the crawler seen through the swing's error
                machine_point[sl] = turned.contains_xyz(x[sl], y[sl], z[sl], machine_point[sl])
            if self._freeze_select.any():
                frozen_parts.append(footprint_cells(boxes, self._freeze_select, cfg.freeze_margin, grid))
        keep = np.flatnonzero(~machine_point)
        k = keep.size
        counts["rejected_body"] = n - k
        x, y = np.take(x, keep, out=scratch.get("k.x", k)), np.take(y, keep, out=scratch.get("k.y", k))
        z, v = np.take(z, keep, out=scratch.get("k.z", k)), np.take(v, keep, out=scratch.get("k.v", k))

        # off the grid (and beyond the z limits): the spare cell
        cell, dx, dy, counts["off_grid"] = locate(grid, x, y, scratch)
        if cfg.z_limits is not None:
            outside = (z < cfg.z_limits[0]) | (z > cfg.z_limits[1])
            outside &= cell != spare
            counts["rejected_range"] += int(np.count_nonzero(outside))
            np.copyto(cell, spare, where=outside)
        return cell, z, dx, dy, v

    def _turned_crawler(self, boxes: BoxSet, scan: LidarScan) -> TurnedBoxes | None:
        """:func:`.swing_turned` copies of the crawler's boxes for this scan (kept while the base and angle hold:
        boxes that do not swing do not depend on the configuration)."""
        key = (scan.base, self.swing_tolerance(scan.sensor))
        if self._turned is None or self._turned[0] != key:
            self._turned = (key, swing_turned(boxes, self._fixed, key[0], key[1], self.config.body_margin))
        return self._turned[1]

    def _correct_slope(self, cell: IndexArray, z: FloatArray, dx: FloatArray, dy: FloatArray,
                       count: NDArray[np.float64]) -> None:
        """Move each point's height along the local gradient to its cell centre (:mod:`.slope`).

        Gradients are kept per cell and recomputed only where the cell or a neighbour
        has moved by more than ``SLOPE_REFRESH`` since (see :meth:`_moved`).
        """
        scratch, size = self._scratch, self.grid.size
        cells = np.flatnonzero(count[:size] > 0.0)
        todo = cells[~self._gradient_fresh[cells]]
        if todo.size:
            max_rise = np.tan(np.radians(self.config.max_slope_deg)) * self.grid.cell
            gx, gy = cell_gradients(self.state.mean, self.state.info, todo, self.grid.shape, max_rise)
            self._gradient[0, todo] = gx
            self._gradient[1, todo] = gy
            self._gradient_fresh[todo] = True
        n = cell.shape[0]
        rise = np.take(self._gradient[0], cell, out=scratch.get("slope.rise", n))
        rise *= dx
        other = np.take(self._gradient[1], cell, out=scratch.get("slope.other", n))
        other *= dy
        rise += other
        z -= rise

    def _moved(self, cells: IndexArray) -> None:
        """Cells whose estimate moved: their and their neighbours' gradients are out of date."""
        if cells.size == 0:
            return
        nx = self.grid.shape[1]
        around = np.concatenate([cells, cells - 1, cells + 1, cells - nx, cells + nx])
        np.clip(around, 0, self.grid.size - 1, out=around)  # a wrapped row neighbour is only refreshed early
        self._gradient_fresh[around] = False

    def _fuse_points(self, scans: list[LidarScan], frozen_parts: list[IndexArray]) -> dict[str, int]:
        cfg, state, grid, scratch = self.config, self.state, self.grid, self._scratch
        size = grid.size
        counts: dict[str, int] = {}
        cell, z, dx, dy, v = self._collect(scans, frozen_parts, counts)
        n = cell.shape[0]
        count = count_points(cell, size, scratch)
        if cfg.slope_correction:
            self._correct_slope(cell, z, dx, dy, count)
        d2 = np.multiply(dx, dx, out=scratch.get("d2", n))
        d2 += np.multiply(dy, dy, out=dx)  # dx is not needed any more
        d2 *= grid.cell**2
        if cfg.air_band:
            air = drop_air(cell, z, cfg.air_band, size, scratch)
            np.subtract.at(count, air, 1.0)
            counts["rejected_air"] = int(air.size)
        else:
            counts["rejected_air"] = 0

        # -- residuals against the prediction, measurement variances (eq. 2), gate
        prior_mean = np.take(state.mean, cell, out=scratch.get("prior_mean", n))
        prior_info = np.take(state.info, cell, out=scratch.get("prior_info", n))
        residual = np.subtract(z, prior_mean, out=scratch.get("residual", n))
        variance = np.multiply(d2, cfg.slope_c, out=scratch.get("variance", n))
        variance += 1.0
        variance *= v
        weight = np.divide(1.0, variance, out=scratch.get("weight", n))
        weighted = np.multiply(weight, residual, out=scratch.get("weighted", n))
        outlier = gate(residual, prior_info, variance, cfg.gate_sigma, scratch.get("outlier", n, np.bool_), scratch)

        # -- per-cell sums over every point of the window (change detection) ...
        sums = accumulate(cell, weight, weighted, residual, count, scratch)
        observed = np.flatnonzero(sums.count[:size] > 0.0)  # nonzero() is 10x faster on bools than floats
        count_o, weight_o = sums.count[observed], sums.weight[observed]
        weighted_o, weighted2_o = sums.weighted[observed], sums.weighted2[observed]

        # ... and over the points in the gate (fusion): the outliers' sums taken off again
        out_index = np.flatnonzero(outlier)
        if out_index.size:
            out_cell = cell[out_index]
            np.subtract.at(sums.weight, out_cell, weight[out_index])
            np.subtract.at(sums.weighted, out_cell, weighted[out_index])
            np.subtract.at(sums.count, out_cell, 1.0)
        in_count = sums.count[observed]
        in_weight = np.where(in_count > 0.0, sums.weight[observed], 0.0)
        in_weighted = np.where(in_count > 0.0, sums.weighted[observed], 0.0)

        # -- change detection, frozen under the bucket and where the edge swept
        frozen = np.concatenate(frozen_parts) if frozen_parts else np.zeros(0, dtype=np.intp)
        self._frozen[frozen] = True
        prior_m, prior_i = state.mean[observed], state.info[observed]
        accept, change_mean, change_info = self.changes.decide(observed, count_o, weight_o, weighted_o, weighted2_o,
                                                               prior_m, prior_i, self._frozen[observed])
        self._frozen[frozen] = False

        # -- MAP fusion of the in-gate points; changed cells restart from their candidate
        step = fuse(state, observed, prior_i, in_weight, in_weighted)
        changed = observed[accept]
        state.mean[changed] = change_mean
        state.info[changed] = change_info
        self._moved(observed[(np.abs(step) > SLOPE_REFRESH) | (prior_i == 0.0) | accept])

        unplaced = int(np.count_nonzero(cell == size))  # off the grid, beyond z limits, in the air
        fused_inliers = n - unplaced - int(out_index.size)
        fused_outliers = int(np.rint((count_o - in_count)[accept].sum()))  # held by the accepted candidates
        return counts | {
            "gated": int(out_index.size) - fused_outliers,
            "fused": fused_inliers + fused_outliers,
            "cells_observed": int(observed.size),
            "cells_changed": int(changed.size),
        }
