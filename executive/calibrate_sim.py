"""The simulated calibration capture: the board placed, images rendered, LiDARs scanned, joint angles "measured".

What a person and the machine do on site, done by the simulator so that the result can be
compared with its truth: the arm is held at the mission's inspection pose swung toward the ROI,
the board is placed at the guided capture plan's poses (one raw pair each, and with ``lidar_scans``
that many revolutions of each truly mounted LiDAR, :mod:`earthcut.backends.sim.true_lidars`), then
the three sweeps of :mod:`earthcut.model.calibration.sweep_plan` (the board on its stand while the
boom and the cabin move, then strapped to the bucket while the stick moves). The machine "measures"
its joint angles as the real one would: the boom's with the simulator's zero error
(``BOOM_ANGLE_BIAS_DEG``). The result is a :class:`~earthcut.model.calibration.capture.Capture` with a
``truth`` section; nothing here solves anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from earthcut.backends.sim.board import PlacedBoard
from earthcut.backends.sim.camera import StereoRenderer
from earthcut.backends.sim.config import CameraSettings
from earthcut.backends.sim.lidar import LidarSensor, TerrainBlocks
from earthcut.backends.sim.raw_camera import true_rig
from earthcut.backends.sim.terrain import Terrain
from earthcut.backends.sim.true_lidars import BOOM_ANGLE_BIAS_DEG, nominal_mount, true_lidar_mounts
from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.capture import Capture, Epoch
from earthcut.model.calibration.lens import StereoRig, nominal_rig
from earthcut.model.calibration.pipeline import LIDARS
from earthcut.model.calibration.plan import PlannedView, instructions, plan_captures
from earthcut.model.calibration.sweep_plan import SweepPlan, plan_sweeps, sweep_instructions
from earthcut.model.calibration.truth import truth_document
from earthcut.model.frames import Transform
from earthcut.model.inspection_pose import camera_pose, inspection_configuration


@dataclass
class SimCapture:
    """The capture and how it was planned (the instructions a person would have followed)."""

    capture: Capture
    plan: list[PlannedView]
    sweeps: SweepPlan | None
    instructions: list[str]
    truth_rig: StereoRig


def calibration_pose(mission: Any) -> tuple[np.ndarray, Transform, Transform]:
    """The arm's configuration, the left camera's pose and the cabin frame (-> site) for the capture: the mission's
    inspection boom angle, swung toward the ROI's centre from the first base location."""
    machine = mission.machine
    base = mission.base_poses()[0]
    roi = np.asarray(mission.roi_polygon(), dtype=float)
    centre = roi.mean(axis=0)
    swing = math.atan2(centre[1] - base.y, centre[0] - base.x) - base.yaw
    q = inspection_configuration(machine, swing, float(mission.spec.inspection.boom_angle))
    frames = machine.link_transforms(q, base)
    return q, camera_pose(machine, q, base), frames["cabin"]


def sim_terrain(mission: Any, flat: bool) -> Terrain:
    """The mission's initial ground (or flat ground at the base's height) for the capture."""
    from .mission.runtime import site_setup  # noqa: PLC0415

    setup = site_setup(mission)
    heights = np.full(setup.grid.shape, float(setup.start.z)) if flat else setup.initial_heights
    return Terrain(setup.grid, heights)


class _Scene:
    """The simulated site and machine for one capture: renders pairs and scans at joint angles (true)."""

    def __init__(self, mission: Any, renderer: StereoRenderer, terrain: Terrain, board: BoardSpec,
                 noise_scale: float):
        self.machine = mission.machine
        self.base = mission.base_poses()[0]
        self.renderer = renderer
        self.terrain = terrain
        self.blocks = TerrainBlocks(terrain)
        self.board = board
        self.noise_scale = noise_scale
        self.mounts = true_lidar_mounts(self.machine)
        self.sensors = {name: LidarSensor(name, getattr(self.machine.spec.sensors, name)) for name in LIDARS}
        self.bias = np.array([0.0, math.radians(BOOM_ANGLE_BIAS_DEG), 0.0, 0.0])

    def q(self, theta: np.ndarray) -> np.ndarray:
        return self.machine.kinematics.cylinder_lengths(np.asarray(theta, dtype=float))

    def lidar_pose(self, name: str, q: np.ndarray) -> Transform:
        link = getattr(self.machine.spec.sensors, name).link
        return self.machine.link_transforms(q, self.base)[link] @ self.mounts[name]

    def pair(self, q: np.ndarray, board: Transform, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        camera = camera_pose(self.machine, q, self.base)
        boxes = self.machine.body_boxes(q, self.base)
        return self.renderer.render(self.terrain, camera, rng, boxes, self.noise_scale, PlacedBoard(self.board, board))

    def scans(self, name: str, q: np.ndarray, board: Transform, revolutions: int,
              rng: np.random.Generator) -> np.ndarray:
        boxes = self.machine.body_boxes(q, self.base)
        pose = self.lidar_pose(name, q)
        placed = PlacedBoard(self.board, board)
        points = [self.sensors[name].scan(self.terrain, self.blocks, pose, boxes, rng, self.noise_scale, board=placed)
                  for _ in range(revolutions)]
        return np.concatenate(points).astype(np.float32)  # what a LiDAR's driver gives: float32 coordinates

    def measured(self, theta: np.ndarray) -> np.ndarray:
        """What the machine's joint sensors read at true joint angles ``theta``."""
        return np.asarray(theta, dtype=float) + self.bias


def _sweep_epochs(scene: _Scene, plan: SweepPlan, lidar_scans: int, seed: int) -> dict[str, list[Epoch]]:
    """Every sweep's epochs: the stand's board for boom and swing, the bucket's for the stick; scans in the boom
    sweep (the cabin LiDAR checks that the board stood still)."""
    out: dict[str, list[Epoch]] = {}
    for index, (name, thetas) in enumerate(plan.sweeps().items()):
        rng = np.random.default_rng([seed, 16, index])
        lidar_rngs = {lidar: np.random.default_rng([seed, 17, k]) for k, lidar in enumerate(LIDARS)}
        epochs = []
        for theta in thetas:
            q = scene.q(theta)
            board = (scene.machine.link_transforms(q, scene.base)["bucket"] @ plan.bucket_board if name == "stick"
                     else plan.stand.pose)
            left, right = scene.pair(q, board, rng)
            scans = ({lidar: scene.scans(lidar, q, board, lidar_scans, lidar_rngs[lidar]) for lidar in LIDARS}
                     if name == "boom" else {})
            epochs.append(Epoch(left, right, scene.measured(theta), scans))
        out[name] = epochs
    return out


def _truth(scene: _Scene, q: np.ndarray, rig: StereoRig) -> dict[str, Any]:
    machine = scene.machine
    camera = camera_pose(machine, q, scene.base)
    return truth_document(rig, {name: camera.inverse() @ scene.lidar_pose(name, q) for name in LIDARS},
                          {**scene.mounts, "stereo_camera": nominal_mount(machine, "stereo_camera")},
                          BOOM_ANGLE_BIAS_DEG)


def capture_sim(mission_path: str | Path, *, seed: int = 0, views: int = 15, flat: bool = False,
                width: int | None = None, height: int | None = None, noise_scale: float = 1.0,
                board: BoardSpec | None = None, lidar_scans: int = 0, sweeps: bool = True) -> SimCapture:
    """The simulated capture of a mission's machine: the plan's board views (rendered pairs; with ``lidar_scans``
    > 0 that many revolutions of each LiDAR per view) and, with scans and ``sweeps``, the three sweeps."""
    from .mission import load_mission  # noqa: PLC0415

    mission = load_mission(mission_path)
    machine = mission.machine
    spec = machine.spec.sensors.stereo_camera
    board = board or BoardSpec()
    settings = CameraSettings(width=width, height=height)
    rig = true_rig(spec, settings.width, settings.height)
    renderer = StereoRenderer(spec, settings, rig)
    nominal = nominal_rig(renderer.width, renderer.height, renderer.focal, spec.baseline)
    q, camera, cabin = calibration_pose(mission)
    terrain = sim_terrain(mission, flat)
    plan = plan_captures(camera, nominal, board, terrain.height_at, views)
    scene = _Scene(mission, renderer, terrain, board, noise_scale)
    rng = np.random.default_rng(seed)
    pairs = [scene.pair(q, view.pose, rng) for view in plan]
    theta = machine.kinematics.joint_angles(q)
    scans: list[dict[str, np.ndarray]] = [{} for _ in plan]
    if lidar_scans > 0:
        for k, name in enumerate(LIDARS):
            lidar_rng = np.random.default_rng([seed, 15, k])
            for i, view in enumerate(plan):
                scans[i][name] = scene.scans(name, q, view.pose, lidar_scans, lidar_rng)
    epochs = [Epoch(l, r, scene.measured(theta), s) for (l, r), s in zip(pairs, scans)]
    sweep_plan = None
    sweep_epochs: dict[str, list[Epoch]] = {}
    if lidar_scans > 0 and sweeps:
        sweep_plan = plan_sweeps(machine, mission.base_poses()[0], theta, plan, nominal, board, terrain.height_at)
        sweep_epochs = _sweep_epochs(scene, sweep_plan, lidar_scans, seed)
    source = {"kind": "sim", "mission": str(mission_path), "seed": seed, "views_planned": len(plan),
              "image_size": [renderer.width, renderer.height], "ground": "flat" if flat else "mission",
              "noise_scale": noise_scale, "arm_q": [round(float(x), 5) for x in q]}
    if lidar_scans > 0:
        source["lidar_scans_per_view"] = lidar_scans
    if sweep_epochs:
        source["sweeps"] = {name: len(e) for name, e in sweep_epochs.items()}
    capture = Capture(board, machine.source, source, epochs, sweep_epochs, _truth(scene, q, rig))
    lines = instructions(plan, board, cabin, terrain.height_at)
    if sweep_plan is not None:
        lines += sweep_instructions(sweep_plan, board, cabin, terrain.height_at)
    return SimCapture(capture, plan, sweep_plan, lines, rig)


__all__ = ["SimCapture", "calibration_pose", "capture_sim", "sim_terrain"]
