"""Landscape-estimator benchmark: one ``kalman_grid`` update, body-box rejection included.

Scene: the paper's slope-cutting case — level ground with a 45 deg, 4 m bank 7 m
ahead — on the default 10 cm grid over 40 x 40 m (160k cells). Scans are cast
from the cabin and boom LiDAR mounts (64 beams x 1024 columns) and brought to
exactly 65k points each. Figures:

* ``mapping.update_130k_ms`` / ``_p99_ms``: two 65k-point scans (one 10 Hz window
  of both LiDARs) — goal 10 ms on one core;
* ``mapping.update_1300k_ms``: twenty such scans (1.3 M points, 1 s of data);
* ``mapping.update_130k_sweep_ms``: the 130k update plus a bucket sweep along 20
  configurations;
* ``mapping.update_130k_min_ms``: the fastest 130k update (the least disturbed by
  other work on a shared machine);
* ``mapping.untouched_<mission>_*``: the map's own error on an untouched site — the sim
  backend on ``missions/<mission>.yaml`` (measured scan poses, the default), the arm at
  rest, ``UNTOUCHED_S`` of scans at 5 Hz into ``kalman_grid`` over the site area, then
  ``|map - truth|`` over the mission's ROI cells the map has seen, against the sim's
  true terrain at the cell centres: ``mean_m``, ``bias_m`` (signed mean), ``p95_m``,
  ``max_m``, ``within_5cm``, ``within_10cm`` (shares of the seen ROI cells) and
  ``coverage`` (share of ROI cells seen). This is the floor under any "share of ROI
  cells within tolerance" stopping rule.
* ``mapping.relocalise_ms`` / ``_p99_ms``: :func:`~earthcut.plugins.mapping.relocalisation.relocalise`
  after a move on slope45's site (the simulator's LiDAR model: a 40 deg bank, 5 cm bumps,
  self-hits included): 3 cabin-LiDAR revolutions at base location 1, 3 at location 2
  (1.1 m sideways) posed from odometry that is off by ``RELOCALISE_ERROR`` (0.3 m along,
  0.15 m across, 2 deg); ``mapping.relocalise_error_m`` / ``_deg``: its ``pose_error``
  against the true pose (``mapping.relocalise_odometry_error_m``: odometry's).
  ``mapping.relocalise_kissicp_*``: the peer reference in the same run, plain
  ``KissICP.register_frame`` (6 DOF, adaptive threshold) on the same cleaned clouds.
"""

from __future__ import annotations

import numpy as np

from pathlib import Path

import math

import yaml
from pydantic import TypeAdapter

from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.lidar import LidarSensor, TerrainBlocks
from earthcut.backends.sim.terrain import Terrain
from earthcut.bench import timed
from earthcut.executive.mission import load_mission
from earthcut.executive.mission.runtime import site_setup
from earthcut.model import load_machine
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.localisation import pose_error
from earthcut.model.messages import LidarScan
from earthcut.model.terrain import TerrainSpec, rasterize
from earthcut.plugins.mapping import queries, synthetic
from earthcut.plugins.mapping.config import RelocalisationConfig
from earthcut.plugins.mapping.kalman_grid import KalmanGridMapper
from earthcut.plugins.mapping.relocalisation import correction_of, ground_points, relocalise

POINTS_PER_SCAN = 65_000
MISSIONS = Path(__file__).resolve().parents[1] / "missions"
UNTOUCHED_S = 5.0  # seconds of scans with the arm at rest
UNTOUCHED_MISSIONS = ("quick", "slope45")
RELOCALISE_ERROR = (0.3, 0.15, 2.0)  # odometry's error after the move: along [m], across [m], heading [deg]


def _scan(machine, sensor: str, q: np.ndarray, terrain, rng: np.random.Generator, stamp: float) -> LidarScan:
    scan = synthetic.lidar_scan(machine, sensor, q, terrain, rng, time=stamp, beams=64, columns=1024)
    points = np.resize(scan.points, (POINTS_PER_SCAN, 3))  # repeats returns if fewer hit
    return LidarScan(scan.sensor, scan.time, points, scan.pose, scan.q, scan.base)


def _digging_pose(machine) -> np.ndarray:
    """A configuration with the bucket near the toe of the bank, swung a little."""
    return machine.kinematics.ik_one(7.5, 0.8, np.radians(-60.0), swing=np.radians(10.0))


def untouched_errors(machine, path: Path, seconds: float = UNTOUCHED_S, seed: int = 0) -> dict[str, float]:
    """The map's error over the mission's ROI after ``seconds`` of scans of the untouched site, arm at rest."""
    mission = load_mission(path)
    backend = SimBackend(machine, site_setup(mission), None, seed=seed)
    mapper = KalmanGridMapper(machine, mission.plugins["mapping"].config)  # the site's extent, filled by the loader
    backend.start()
    try:
        state = backend.state()
        scans, swept, next_update = [], [state.q], state.time + 0.2
        while backend.now() < seconds - 1e-9:
            backend.advance(0.1)
            state = backend.state()
            swept.append(state.q)
            scans.extend(backend.lidar_scans())
            if state.time >= next_update - 1e-9:
                mapper.update(scans, swept_q=np.array(swept), time=state.time, base=state.base)
                scans, swept, next_update = [], [state.q], next_update + 0.2
        truth = backend.ground_truth()
    finally:
        backend.close()
    estimate = mapper.estimate()
    xs, ys = estimate.grid.centres()
    true_heights = HeightMap(truth.grid, truth.heights).at(np.stack([xs, ys], axis=-1))
    roi = queries.roi_mask(estimate.grid, mission.roi_polygon())
    seen = roi & estimate.known()
    error = (estimate.heights - true_heights)[seen]
    size = max(error.size, 1)
    return {"mean_m": float(np.abs(error).mean()), "bias_m": float(error.mean()),
            "p95_m": float(np.percentile(np.abs(error), 95)), "max_m": float(np.abs(error).max()),
            "within_5cm": float(np.count_nonzero(np.abs(error) <= 0.05) / size),
            "within_10cm": float(np.count_nonzero(np.abs(error) <= 0.10) / size),
            "coverage": float(seen.sum() / max(roi.sum(), 1))}


def _move_scans(machine, seed: int = 0) -> tuple[list[LidarScan], list[LidarScan], BasePose, BasePose]:
    """Cabin-LiDAR revolutions before and after slope45's first move (sim LiDAR model), the odometry and true pose."""
    section = yaml.safe_load((MISSIONS / "slope45.yaml").read_text())["site"]
    grid = GridSpec.covering(tuple(section["area"]["x"]), tuple(section["area"]["y"]), float(section["cell"]))
    terrain = Terrain(grid, rasterize(TypeAdapter(TerrainSpec).validate_python(section["ground"]), grid))
    blocks = TerrainBlocks(terrain)
    lidar = LidarSensor("cabin_lidar", machine.spec.sensors.cabin_lidar)
    rigid = tuple(i for i, link in enumerate(machine.bodies.links) if link == machine.spec.sensors.cabin_lidar.link)
    q = machine.kinematics.ik_one(3.0, 2.5, math.radians(-90.0), swing=0.0)  # travel pose: bucket pulled in
    rng = np.random.default_rng(seed)

    def scans(true: BasePose, posed: BasePose) -> list[LidarScan]:
        pose, boxes = machine.sensor_transform("cabin_lidar", q, true), machine.body_boxes(q, true)
        return [LidarScan("cabin_lidar", 0.1 * k, lidar.scan(terrain, blocks, pose, boxes, rng, 1.0, (), rigid),
                          machine.sensor_transform("cabin_lidar", q, posed), q, posed) for k in range(3)]

    start = BasePose(-1.0, 2.4, terrain.height_at(-1.0, 2.4))
    truth = BasePose(-1.0, 3.5, terrain.height_at(-1.0, 3.5))
    along, across, heading = RELOCALISE_ERROR
    odometry = BasePose(truth.x + across, truth.y + along, truth.z, math.radians(heading))
    return scans(start, start), scans(truth, odometry), odometry, truth


def relocalisation_figures(machine, repeats: int) -> dict[str, float]:
    """``mapping.relocalise_*``: relocalisation after a drifted move, and plain KISS-ICP on the same clouds."""
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    before, after, odometry, truth = _move_scans(machine)
    med, p99, _ = timed(lambda: relocalise(before, after, machine), repeats, warmup=1)
    result = relocalise(before, after, machine)
    distance, heading = pose_error(result.correction.pose(odometry), truth)

    # peer reference: KISS-ICP's own pipeline, the before-cloud as first frame, the after-cloud as second
    config = RelocalisationConfig()
    target, source = ground_points(before, machine, config), ground_points(after, machine, config)
    pivot = np.array([odometry.x, odometry.y, odometry.z])  # KISS-ICP works about the origin: centre the clouds
    kiss = KISSConfig()
    kiss.data.deskew, kiss.data.min_range, kiss.data.max_range = False, 0.0, 100.0
    kiss.mapping.voxel_size, kiss.registration.max_num_threads = config.voxel, 1
    poses: list[np.ndarray] = []

    def plain() -> None:
        icp = KissICP(kiss)
        icp.register_frame(target - pivot, np.zeros(len(target)))
        icp.register_frame(source - pivot, np.zeros(len(source)))
        poses.append(icp.last_pose)

    kiss_med, kiss_p99, _ = timed(plain, repeats, warmup=1)
    pose = poses[-1]
    fitted = correction_of(np.array([pose[0, 3], pose[1, 3], pose[2, 3], math.atan2(pose[1, 0], pose[0, 0])]), pivot)
    kiss_distance, kiss_heading = pose_error(fitted.pose(odometry), truth)
    return {
        "mapping.relocalise_ms": med,
        "mapping.relocalise_p99_ms": p99,
        "mapping.relocalise_error_m": distance,
        "mapping.relocalise_error_deg": math.degrees(heading),
        "mapping.relocalise_accepted": float(result.accepted),
        "mapping.relocalise_points": float(result.points),
        "mapping.relocalise_odometry_error_m": pose_error(odometry, truth)[0],
        "mapping.relocalise_kissicp_ms": kiss_med,
        "mapping.relocalise_kissicp_p99_ms": kiss_p99,
        "mapping.relocalise_kissicp_error_m": kiss_distance,
        "mapping.relocalise_kissicp_error_deg": math.degrees(kiss_heading),
    }


def run(quick: bool = False) -> dict[str, float]:
    machine = load_machine()
    rng = np.random.default_rng(0)
    terrain = synthetic.slope(45.0, toe=7.0, height=4.0)
    q = _digging_pose(machine)
    sensors = ("cabin_lidar", "boom_lidar")
    scans = [_scan(machine, sensor, q, terrain, rng, 0.1) for sensor in sensors]
    mapper = KalmanGridMapper(machine)
    clock = iter(np.arange(1, 100_000) * 0.1)

    def update_130k() -> None:
        mapper.update(scans, time=next(clock))

    repeats = 10 if quick else 60
    med, p99, samples = timed(update_130k, repeats, warmup=5)

    many = [_scan(machine, sensors[i % 2], q + np.array([0.02 * i, 0, 0, 0]), terrain, rng, 0.1) for i in range(20)]
    med_1300k, _, _ = timed(lambda: mapper.update(many, time=next(clock)), 3 if quick else 10, warmup=1)

    path = q + np.linspace(0.0, 1.0, 20)[:, None] * np.array([0.0, -0.05, 0.15, 0.1])
    sweep_med, _, _ = timed(lambda: mapper.update(scans, swept_q=path, time=next(clock)), repeats, warmup=2)

    untouched = {f"mapping.untouched_{name}_{key}": value for name in UNTOUCHED_MISSIONS
                 for key, value in untouched_errors(machine, MISSIONS / f"{name}.yaml").items()}
    relocalisation = relocalisation_figures(machine, 10 if quick else 30)
    return untouched | relocalisation | {
        "mapping.update_130k_ms": med,
        "mapping.update_130k_p99_ms": p99,
        "mapping.update_1300k_ms": med_1300k,
        "mapping.update_130k_sweep_ms": sweep_med,
        "mapping.update_130k_min_ms": float(min(samples)),
        "mapping.cells": float(mapper.grid.size),
    }
