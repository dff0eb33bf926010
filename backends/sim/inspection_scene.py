"""Synthetic inspection sweeps with known geometry: the paper's Fig. 9 scenarios.

A scene is the machine standing at the origin facing +x, the boom held at a fixed
angle and the cabin swung through a range centred on the ROI, the boom camera's
stereo pair rendered at evenly spaced swing angles by the simulator's own renderer
(:mod:`.camera`) from a terrain of known heights. Each pair carries a pose prior
computed from a *perturbed* configuration — swing and boom angle off by the
filtered proprioception's error — so a reconstruction has the kinematic pose error
a real sweep has, and the true poses and heights are kept for scoring.

Used by the inspection tests and benchmarks; the mission itself captures through
:meth:`SimBackend.capture_stereo`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from earthcut.model import terrain as terrain_specs
from earthcut.model.frames import Transform
from earthcut.model.calibration.lens import StereoRig
from earthcut.model.grid import GridSpec
from earthcut.model.inspection_pose import camera_pose, inspection_configuration
from earthcut.model.machine import Machine, load_machine
from earthcut.model.messages import LidarScan, StereoPair

from .camera import StereoRenderer
from .config import CameraSettings
from .lidar import LidarSensor, TerrainBlocks
from .terrain import Terrain

FloatArray = NDArray[np.float64]

Scenario = Literal["smooth_slope", "crater", "uneven", "flat"]
#: the four scenarios of the paper's Fig. 9, in its order
FIG9: tuple[Scenario, ...] = ("smooth_slope", "crater", "uneven", "flat")

def fig9_terrain(scenario: Scenario) -> terrain_specs.TerrainSpec:
    """The ground of one Fig. 9 scenario: a finished 30 deg face 4.6-6.4 m out, a crater in it, bumps, or level."""
    slope = {"kind": "slope", "angle": 30.0, "direction": 0.0, "toe": 4.6, "height": 1.0}
    spec: dict
    if scenario == "smooth_slope":
        spec = slope
    elif scenario == "crater":
        spec = {**slope, "kind": "slope_crater", "crater_centre": (5.4, 0.3), "crater_radius": 0.7,
                "crater_depth": 0.25}
    elif scenario == "uneven":
        spec = {"kind": "uneven", "base": slope, "amplitude": 0.04, "wavelength": 0.8, "seed": 3}
    elif scenario == "flat":
        spec = {"kind": "uneven", "base": {"kind": "plane", "height": 0.0}, "amplitude": 0.01,
                "wavelength": 1.5, "seed": 5}
    else:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {', '.join(FIG9)}")
    from pydantic import TypeAdapter
    return TypeAdapter(terrain_specs.TerrainSpec).validate_python(spec)


@dataclass
class InspectionScene:
    """A rendered sweep and the truth it was rendered from."""

    machine: Machine
    terrain: Terrain  # the true ground (bilinear over its grid)
    renderer: StereoRenderer
    pairs: list[StereoPair]  # pose priors from the perturbed configurations
    true_poses: list[Transform]  # the left cameras' true poses
    roi: FloatArray  # (4, 2) rectangle the sweep covers
    swing_range: float = math.radians(60.0)  # rad, the sweep
    boom_angle: float = math.radians(20.0)  # rad
    swing_sigma: float = math.radians(0.5)  # rad, 1-sigma error of the priors' swing ...
    pitch_sigma: float = math.radians(0.1)  # ... and boom angle

    def true_heights(self, xy: FloatArray) -> FloatArray:
        """True ground height at site points ``(..., 2)``."""
        xy = np.asarray(xy, dtype=float)
        return self.terrain.sample(xy[..., 0], xy[..., 1])

    def true_grid(self, grid: GridSpec) -> FloatArray:
        """True heights at the centres of ``grid``'s cells."""
        xs, ys = grid.centres()
        return self.terrain.sample(xs, ys)

    @property
    def area_m2(self) -> float:
        x, y = self.roi[:, 0], self.roi[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def sweep_roi(radius: tuple[float, float] = (4.5, 6.4), half_width: float = 2.6) -> FloatArray:
    """The rectangle in front of the machine a 60 deg sweep at boom 20 deg sees fully (about 10 m^2)."""
    r0, r1 = radius
    return np.array([[r0, -half_width], [r1, -half_width], [r1, half_width], [r0, half_width]])


def render_sweep(scenario: Scenario | terrain_specs.TerrainSpec = "smooth_slope", *, pairs: int = 12,
                 swing_range: float = math.radians(60.0), boom_angle: float = math.radians(20.0),
                 swing_sigma: float = math.radians(0.5), pitch_sigma: float = math.radians(0.1),
                 seed: int = 0, cell: float = 0.02, noise_scale: float = 1.0,
                 camera: CameraSettings | None = None, machine: Machine | None = None,
                 roi: FloatArray | None = None, rig: StereoRig | None = None) -> InspectionScene:
    """Render an inspection sweep over a scenario's ground.

    ``swing_sigma`` and ``pitch_sigma`` are the 1-sigma errors of the swing and boom
    angles the pose priors are computed from (independent per pair); ``cell`` is the
    true ground's grid (bilinear in between). With ``rig`` the camera is raw (:class:`StereoRenderer`'s rig: the
    pair as it truly is, :func:`.raw_camera.true_rig`), the pairs still labelled with the data sheet's intrinsics
    and baseline, as the mission sim's with ``mount_errors``.
    """
    machine = machine or load_machine()
    spec = fig9_terrain(scenario) if isinstance(scenario, str) else scenario
    grid = GridSpec.covering((1.0, 11.0), (-6.0, 6.0), cell)
    xs, ys = grid.centres()
    terrain = Terrain(grid, terrain_specs.heights(spec, xs, ys))
    renderer = StereoRenderer(machine.spec.sensors.stereo_camera, camera, rig)
    rng = np.random.default_rng(seed)
    image_rng = np.random.default_rng(seed + 1)
    swings = np.linspace(-swing_range / 2.0, swing_range / 2.0, pairs)
    rendered: list[StereoPair] = []
    truths: list[Transform] = []
    for index, swing in enumerate(swings):
        q_true = inspection_configuration(machine, float(swing), boom_angle)
        true_pose = camera_pose(machine, q_true)
        q_prior = inspection_configuration(machine, float(swing + swing_sigma * rng.standard_normal()),
                                           float(boom_angle + pitch_sigma * rng.standard_normal()))
        boxes = machine.bodies.boxes(machine.link_transforms(q_true))  # the machine shows where it is in view
        left, right = renderer.render(terrain, true_pose, image_rng, boxes, noise_scale)
        rendered.append(StereoPair(time=0.5 * index, left=left, right=right, intrinsics=renderer.intrinsics,
                                   baseline=renderer.baseline, pose_prior=camera_pose(machine, q_prior),
                                   q=q_prior))
        truths.append(true_pose)
    return InspectionScene(machine, terrain, renderer, rendered, truths, sweep_roi() if roi is None else roi,
                           swing_range, boom_angle, swing_sigma, pitch_sigma)


def sweep_scans(scene: InspectionScene, scans: int = 30, seed: int = 0) -> tuple[LidarScan, ...]:
    """The boom LiDAR's scans over the scene's sweep: cast from the true poses, stamped with perturbed ones
    (the same error model as the camera's priors), for the LiDAR-only baseline."""
    machine = scene.machine
    sensor = LidarSensor("boom_lidar", machine.spec.sensors.boom_lidar)
    blocks = TerrainBlocks(scene.terrain)
    link = machine.mount("boom_lidar").link
    rigid = tuple(i for i, name in enumerate(machine.bodies.links) if name == link)
    rng = np.random.default_rng(seed)
    out = []
    half = scene.swing_range / 2.0
    for index, swing in enumerate(np.linspace(-half, half, scans)):
        q_true = inspection_configuration(machine, float(swing), scene.boom_angle)
        q_prior = inspection_configuration(machine, float(swing + scene.swing_sigma * rng.standard_normal()),
                                           float(scene.boom_angle + scene.pitch_sigma * rng.standard_normal()))
        points = sensor.scan(scene.terrain, blocks, machine.sensor_transform("boom_lidar", q_true),
                             machine.body_boxes(q_true), rng, 1.0, (), rigid)
        out.append(LidarScan("boom_lidar", 0.1 * index, points, machine.sensor_transform("boom_lidar", q_prior),
                             q_prior))
    return tuple(out)


__all__ = ["FIG9", "InspectionScene", "fig9_terrain", "render_sweep", "sweep_roi", "sweep_scans"]
