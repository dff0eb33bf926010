"""The mission's results for the run report: final error, limits, cycles, tracking, arrays and plots.

Computed by the executive after *every* run, whatever ended it (the tree's ``Report``
leaf may never have been reached), from three sources that do not depend on the task's
own beliefs:

* the backend's truth where it has one (the simulator's terrain and true joint states,
  sampled after every tick by :class:`TruthRecorder`), else the map — the report says
  which (``final_error.source``);
* what the commands *demanded* of the machine (commanded velocities at the measured
  pressures, :func:`evaluation.demand_ratios`): the simulated pump saturates whatever
  it is asked, so a ratio of what it delivered would prove nothing;
* the mission log the leaves wrote (cycles, phases, references).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from earthcut.backends.base import Backend
from earthcut.behaviours.telemetry import MissionLog
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.hard_ground import floor_at
from earthcut.model.localisation import pose_error
from earthcut.model.machine import Machine
from earthcut.model.terrain import rasterize

from . import evaluation, grids, plots
from .dump_report import DumpRecorder, dump_section
from .inspection_report import InspectionScorer, inspection_section, reconstruction_on
from .mission import LoadedMission
from .mission.runtime import site_grid

FloatArray = NDArray[np.float64]

#: demand above the limit by more than this counts as the pump cutting the motion
SATURATION_EPS = 1e-3


@dataclass
class TruthRecorder:
    """After every tick: the backend's true joint state (where it has one), for tracking errors, and the
    truth under each new inspection's reconstruction (``inspections``)."""

    backend: Backend
    times: list[float] = field(default_factory=list)
    q: list[FloatArray] = field(default_factory=list)
    base: list[BasePose] = field(default_factory=list)
    inspections: InspectionScorer | None = None
    dumps: DumpRecorder | None = None  #: where each load landed (the dump report)

    def __call__(self, tick: int, now: float) -> None:
        if self.inspections is not None:
            self.inspections(tick, now)
        if self.dumps is not None:
            self.dumps(tick, now)
        state = self.backend.true_state()
        if state is not None:
            self.times.append(now)
            self.q.append(np.array(state.q, dtype=float))
            self.base.append(state.base)

    def base_at(self, time: float) -> BasePose | None:
        """The true crawler pose at a recorded tick (None without truth)."""
        if not self.times:
            return None
        i = min(int(np.searchsorted(self.times, time - 1e-9)), len(self.times) - 1)
        return self.base[i]

    def arrays(self) -> tuple[FloatArray, FloatArray]:
        if not self.times:
            return np.zeros(0), np.zeros((0, 4))
        return np.array(self.times), np.stack(self.q)


def _on_grid(grid: GridSpec, source: GridSpec, heights: FloatArray) -> FloatArray:
    if source == grid:
        return np.array(heights, dtype=float)
    xs, ys = grid.centres()
    return source.sample(heights, np.stack([xs, ys], axis=-1))


def tracking(log: MissionLog, truth: TruthRecorder, machine: Machine) -> dict[str, Any]:
    """Tip error of the true state against each phase's reference at the same ticks (metres, RMS).

    ``task.cut_rmse_m`` is over all cut ticks, ``phase_rmse_max_m`` the worst phase of any
    kind over the mission; per phase name the RMS over all its ticks.
    """
    samples = log.sample_arrays()
    t_true, q_true = truth.arrays()
    if not len(samples["time"]) or not len(t_true):
        return {"cut_rmse_m": None, "phase_rmse_max_m": None, "per_phase_rmse_m": {}, "source": None}
    index = np.searchsorted(t_true, samples["time"] - 1e-9)
    index = np.clip(index, 0, len(t_true) - 1)
    matched = np.abs(t_true[index] - samples["time"]) < 1e-6
    kin = machine.kinematics
    phase = samples["phase"][matched]
    ref_tip = kin.tip_position(samples["reference"][matched])
    true_tip = kin.tip_position(q_true[index[matched]])
    error = np.linalg.norm(ref_tip - true_tip, axis=-1)
    per_phase = {name: float(np.sqrt(np.mean(error[phase == name] ** 2)))
                 for name in ("approach", "cut", "lift", "convey", "dump") if np.any(phase == name)}
    # the worst single phase of any cycle
    worst = 0.0
    times = samples["time"][matched]
    for cycle in log.cycles:
        for p in cycle.phases:
            end = p.end if np.isfinite(p.end) else np.inf
            inside = (times >= p.start - 1e-9) & (times <= end + 1e-9) & (phase == p.phase)
            if inside.any():
                worst = max(worst, float(np.sqrt(np.mean(error[inside] ** 2))))
    return {"cut_rmse_m": per_phase.get("cut"), "phase_rmse_max_m": worst if per_phase else None,
            "per_phase_rmse_m": per_phase, "source": "true_state"}


def valve_openings(times: FloatArray, commands: FloatArray, time_constant: float, hold: float) -> FloatArray:
    """Each tick's mean valve opening (as a velocity) under the commands, through the valves' first-order lag.

    What the valves ask of the pump over a tick is not the command itself but the spool
    moving toward it with the machine's valve time constant; an MPC that commands ahead
    of the lag (to reach a velocity by the tick's end) would otherwise be charged for a
    flow the pump is never asked for. A gap longer than ``hold`` between samples (the
    arm holding between cycles) lets the spool close.
    """
    out = np.zeros_like(commands)
    spool = np.zeros(commands.shape[1:])
    for k in range(len(times)):  # once per run, over ticks: not a hot path
        dt = float(times[k + 1] - times[k]) if k + 1 < len(times) else hold
        if k > 0 and times[k] - times[k - 1] > hold + 1e-9:
            spool = np.zeros_like(spool)
        tick = max(min(dt, hold), 1e-6)
        decay = np.exp(-tick / time_constant)
        out[k] = commands[k] + (spool - commands[k]) * (time_constant / tick) * (1.0 - decay)
        spool = commands[k] + (spool - commands[k]) * decay
    return out


def limits(log: MissionLog, machine: Machine) -> tuple[dict[str, Any], dict[str, FloatArray]]:
    """Demanded power and flow against the machine's limits, and the per-tick series behind them.

    Demanded: the valve openings the commands ask for (:func:`valve_openings`), each
    tick's mean, at the pressures measured that tick.
    """
    samples = log.sample_arrays()
    # a tick in which one phase ended and the next began sent two commands: the later one is in force
    last = np.append(np.diff(samples["time"]) > 1e-9, True) if len(samples["time"]) else np.zeros(0, bool)
    samples = {name: values[last] for name, values in samples.items()}
    hyd = machine.hydraulics
    openings = valve_openings(samples["time"], samples["command"], hyd.time_constant, 0.1)
    flow, power, velocity = evaluation.demand_ratios(hyd, openings, samples["pressures"])
    saturated = np.maximum(np.maximum(flow, power), velocity) > 1.0 + SATURATION_EPS
    summary = evaluation.limits_summary(samples["time"], flow, power, saturated)
    return summary, {"time": samples["time"], "flow": flow, "power": power}


def mission_results(mission: LoadedMission, backend: Backend, estimate: HeightMap | None, log: MissionLog,
                    truth: TruthRecorder, out: Path, calibration_source: str | None) -> dict[str, Any]:
    """Every section of the report that comes from the mission's work, plus ``grids.npz`` and the plots."""
    spec = mission.spec
    machine = mission.machine
    grid = site_grid(mission)  # every array of the report is on the site's grid
    roi = mission.roi_polygon()
    mask = evaluation.roi_mask(grid, roi)
    target = rasterize(spec.target, grid)
    initial = rasterize(spec.site.ground, grid)
    map_heights = (_on_grid(grid, estimate.grid, estimate.heights) if estimate is not None
                   else np.full(grid.shape, np.nan))
    ground_truth = backend.ground_truth()
    true_terrain = None if ground_truth is None else _on_grid(grid, ground_truth.grid, ground_truth.heights)
    tolerance = float(spec.tolerances.final)
    surface, source = (true_terrain, "true_terrain") if true_terrain is not None else (map_heights, "map")
    final_error = evaluation.final_error(surface, target, mask, tolerance, source)
    map_error = evaluation.final_error(map_heights, target, mask, tolerance, "map")
    limit_summary, series = limits(log, machine)
    out.mkdir(parents=True, exist_ok=True)
    grids_path = grids.write_grids(out / "grids.npz", grid, mask, target, initial, map_heights,
                                   true_terrain=true_terrain, reconstruction=reconstruction_on(grid, log))
    after = surface if np.isfinite(surface).any() else initial
    plot_paths = [
        plots.plot_elevation(out / "elevation.png", grid, initial, after, roi, mission.base_poses()),
        plots.plot_error(out / "error.png", grid, surface - target, roi, tolerance),
        plots.plot_limits(out / "limits.png", series["time"], series["flow"], series["power"]),
        plots.plot_timeline(out / "timeline.png", log.timeline()),
    ]
    if truth.dumps is not None:
        truth.dumps.finish()
    results: dict[str, Any] = {
        "final_error": final_error,
        "map_final_error": map_error,
        "limits": limit_summary,
        "cycles": cycle_summary(log),
        "tracking": tracking(log, truth, machine),
        "dump": (dump_section(mission.dump_area(), mission.base_poses(), machine.spec.upper.tail_swing_radius, grid,
                              initial, true_terrain, log, truth.dumps) if true_terrain is not None else None),
        "base_locations": base_summary(mission, backend, log, truth),
        "calibration": calibration_source,
        "inspection": inspection_section(log, truth.inspections, spec.target, out),
        "hard_ground": hard_ground_section(log, grid, mask, target, surface, tolerance, source),
        "intrusions": [dict(record) for record in log.intrusions],  # AreaClear?'s holds (behaviours/intrusion.py)
        "files": {"grids": grids_path.name, "plots": [p.name for p in plot_paths]},
    }
    return results


def hard_ground_section(log: MissionLog, grid: GridSpec, mask: NDArray[np.bool_], target: FloatArray,
                        surface: FloatArray, tolerance: float, source: str) -> dict[str, Any] | None:
    """Where cuts met ground the bucket could not cut: the spots, the part of the ROI left above the target
    because of them, and the final error against what could be reached there (null when none was met)."""
    if not log.hard_spots:
        return None
    xs, ys = grid.centres()
    floor = floor_at(log.hard_spots, xs, ys)
    raised = mask & (floor > target + tolerance)
    reachable = np.maximum(target, floor)
    return {
        "spots": [asdict(spot) for spot in log.hard_spots],
        "undiggable_area_m2": float(raised.sum() * grid.cell**2),
        "undiggable_roi_fraction": float(raised.sum() / max(int(mask.sum()), 1)),
        "max_above_target_m": float((floor - target)[raised].max()) if raised.any() else 0.0,
        #: the same figures as final_error, against the target raised over the hard ground
        "final_error_reachable": evaluation.final_error(surface, reachable, mask, tolerance, source),
    }


def cycle_summary(log: MissionLog) -> dict[str, Any]:
    """Counts per base location and kind, and every cycle's record."""
    counts: dict[str, dict[str, int]] = {}
    for cycle in log.cycles:
        per_base = counts.setdefault(str(cycle.base_index + 1), {})
        kind = cycle.planned_kind or cycle.kind
        key = f"{kind}_{cycle.status}" if cycle.status != "success" else kind
        per_base[key] = per_base.get(key, 0) + 1
    return {"count": len(log.cycles), "completed": sum(c.status == "success" for c in log.cycles),
            "per_base_location": counts, "list": log.cycle_dicts()}


def base_summary(mission: LoadedMission, backend: Backend, log: MissionLog,
                 truth: TruthRecorder | None = None) -> list[dict[str, Any]]:
    """Each base location: its planned pose, whether it was worked, and each arrival there — the pose the
    machine estimated (odometry corrected by relocalisation), the method, and the relocalisation's error
    against the simulator's true pose where the backend has one."""
    reached = {c.base_index for c in log.cycles}
    out = []
    for i, pose in enumerate(mission.base_poses()):
        arrivals = []
        for arrival in (a for a in log.arrivals if a.base_index == i):
            entry = arrival.as_dict()
            entry["true_pose"] = entry["relocalisation_error_m"] = entry["relocalisation_error_deg"] = None
            entry["odometry_error_m"] = None
            true = truth.base_at(arrival.time) if truth is not None else None
            if true is not None:
                distance, heading = pose_error(arrival.pose, true)
                entry["true_pose"] = [true.x, true.y, true.z, float(np.degrees(true.yaw))]
                entry["relocalisation_error_m"], entry["relocalisation_error_deg"] = distance, float(np.degrees(heading))
                entry["odometry_error_m"] = pose_error(arrival.odometry, true)[0]
            arrivals.append(entry)
        last = arrivals[-1] if arrivals else None
        out.append({"index": i + 1, "planned": [pose.x, pose.y, pose.z, float(np.degrees(pose.yaw))],
                    "worked": i in reached, "arrivals": arrivals,
                    "reached_pose": last["pose"] if last else None,
                    "method": last["method"] if last else ("start" if i == 0 else None),
                    "relocalisation_error_m": last["relocalisation_error_m"] if last else None})
    return out