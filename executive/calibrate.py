"""``earthcut calibrate sim MISSION``: the stereo camera calibrated in simulation against its known truth.

The sim's camera is put in its raw mode (:mod:`earthcut.backends.sim.raw_camera`: true
intrinsics, distortion and right-camera mounting off the machine file's), the arm held at
the mission's inspection pose swung toward the ROI, and a checkerboard placed at the
poses of the guided capture plan (:mod:`earthcut.model.calibration.plan`) above the
mission's ground (or flat ground). Each pose gives one rendered pair; the corners found in
them are calibrated (Zhang's method, :mod:`earthcut.model.calibration.stereo`) and the
result compared with the simulator's truth. Then each LiDAR, truly mounted a few centimetres
and tenths of a degree off its nominal place (:mod:`earthcut.backends.sim.true_lidars`),
scans the board at the same poses (several revolutions each, the board held still) and is
calibrated to the left camera (:mod:`earthcut.model.calibration.lidar_camera`). This is the
camera-to-camera and LiDAR-to-camera part of issue 15; LiDAR-LiDAR over the boom angle and
sensors-to-vehicle are not built yet.

``add_calibrate_parser(subparsers)`` and ``run_calibrate(args)`` are what the command line
registers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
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
from earthcut.backends.sim.true_lidars import nominal_mount, true_lidar_mounts
from earthcut.model.bodies import BoxSet
from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.board_plane import camera_board_pose
from earthcut.model.calibration.compare import rig_errors, transform_errors
from earthcut.model.calibration.errors import CalibrationError
from earthcut.model.calibration.file import calibration_document, lidar_camera_section, write_calibration
from earthcut.model.calibration.lens import Lens, StereoRig, nominal_rig
from earthcut.model.calibration.lidar_camera import LidarCameraCalibration, LidarCameraView, calibrate_lidar_camera
from earthcut.model.calibration.plan import PlannedView, instructions, plan_captures
from earthcut.model.calibration.stereo import StereoCalibration, ViewCorners, calibrate_stereo, detect_views
from earthcut.model.frames import Transform
from earthcut.model.inspection_pose import camera_pose, inspection_configuration

EXIT_OK, EXIT_FAILED, EXIT_INVALID = 0, 1, 2
#: the issue's goals
GOALS = {"calibration.stereo_rms_px": 0.3, "calibration.stereo_translation_error_m": 0.005,
         "calibration.stereo_rotation_error_deg": 0.1}
LIDAR_GOALS = {"calibration.lidar_camera_translation_error_m": 0.005,
               "calibration.lidar_camera_rotation_error_deg": 0.1,
               "calibration.max_translation_error_m": 0.005, "calibration.max_rotation_error_deg": 0.1}
LIDARS = ("cabin_lidar", "boom_lidar")
SCANS_PER_VIEW = 20  # LiDAR revolutions per board pose: the board held still for 2 s at 10 Hz
from .calibrate_cli import FILE_NAME


@dataclass
class SimCalibration:
    """A simulated stereo calibration: its figures, the result, the truth and the capture it came from."""

    figures: dict[str, float]
    result: StereoCalibration
    truth: StereoRig
    plan: list[PlannedView]
    instructions: list[str]
    document: dict[str, Any]
    images: list[tuple[np.ndarray, np.ndarray]]
    lidars: list[LidarCameraCalibration]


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


def _terrain(mission: Any, flat: bool) -> Terrain:
    from .mission.runtime import site_setup  # noqa: PLC0415

    setup = site_setup(mission)
    heights = np.full(setup.grid.shape, float(setup.start.z)) if flat else setup.initial_heights
    return Terrain(setup.grid, heights)


def lidar_camera_sim(mission: Any, q: np.ndarray, camera: Transform, terrain: Terrain, boxes: BoxSet,
                     plan: list[PlannedView], corners: list[ViewCorners], lens: Lens, board: BoardSpec,
                     scans: int, seed: int, noise_scale: float = 1.0
                     ) -> tuple[list[LidarCameraCalibration], dict[str, dict[str, float]]]:
    """Each LiDAR (truly mounted) scans the board at the plan's poses, ``scans`` revolutions each, and is
    calibrated to the left camera (its board poses from ``corners`` and the calibrated ``lens``); the results and
    their errors against the truth, per LiDAR."""
    machine = mission.machine
    base = mission.base_poses()[0]
    frames = machine.link_transforms(q, base)
    mounts = true_lidar_mounts(machine)
    blocks = TerrainBlocks(terrain)
    in_camera = [None if c.left is None else camera_board_pose(c.left, board, lens) for c in corners]
    results, errors = [], {}
    for k, name in enumerate(LIDARS):
        spec = getattr(machine.spec.sensors, name)
        sensor = LidarSensor(name, spec)
        true_pose = frames[spec.link] @ mounts[name]
        nominal = camera.inverse() @ frames[spec.link] @ nominal_mount(machine, name)
        rng = np.random.default_rng([seed, 15, k])
        views = [LidarCameraView(pose, np.concatenate([
            sensor.scan(terrain, blocks, true_pose, boxes, rng, noise_scale, board=PlacedBoard(board, view.pose))
            for _ in range(scans)])) for view, pose in zip(plan, in_camera)]
        result = calibrate_lidar_camera(views, board, nominal, spec.range_noise * max(noise_scale, 0.1), name)
        results.append(result)
        errors[name] = transform_errors(result.camera_from_lidar, camera.inverse() @ true_pose)
    return results, errors


def calibrate_stereo_sim(mission_path: str | Path, *, seed: int = 0, views: int = 15, flat: bool = False,
                         width: int | None = None, height: int | None = None, noise_scale: float = 1.0,
                         board: BoardSpec | None = None, lidar_scans: int = 0) -> SimCalibration:
    """Place the board at the planned poses, render raw pairs, calibrate and compare with the sim's truth; with
    ``lidar_scans`` > 0 also scan the board that many revolutions per pose with each LiDAR and calibrate them to
    the camera.

    ``width`` x ``height`` renders smaller images (the focal length scales with them): tests
    use 640 x 360. Raises :class:`CalibrationError` when the capture cannot be calibrated.
    """
    from .mission import load_mission  # noqa: PLC0415

    mission = load_mission(mission_path)
    machine = mission.machine
    spec = machine.spec.sensors.stereo_camera
    board = board or BoardSpec()
    settings = CameraSettings(width=width, height=height)
    truth = true_rig(spec, settings.width, settings.height)
    renderer = StereoRenderer(spec, settings, truth)
    nominal = nominal_rig(renderer.width, renderer.height, renderer.focal, spec.baseline)
    q, camera, cabin = calibration_pose(mission)
    terrain = _terrain(mission, flat)
    plan = plan_captures(camera, nominal, board, terrain.height_at, views)
    boxes = machine.body_boxes(q, mission.base_poses()[0])  # the arm shows where it is in view
    rng = np.random.default_rng(seed)
    images = [renderer.render(terrain, camera, rng, boxes, noise_scale, PlacedBoard(board, view.pose))
              for view in plan]
    corners = detect_views([l for l, _ in images], [r for _, r in images], board)
    result = calibrate_stereo(corners, board, (renderer.width, renderer.height), nominal.left)
    errors = rig_errors(result.rig, truth)
    figures = {"calibration.stereo_rms_px": result.rms_px,
               "calibration.stereo_translation_error_m": errors["translation_error_m"],
               "calibration.stereo_rotation_error_deg": errors["rotation_error_deg"],
               "calibration.focal_error_px": errors["focal_error_px"],
               "calibration.principal_point_error_px": errors["principal_point_error_px"],
               "calibration.views_used": float(len(result.used_views))}
    source = {"kind": "sim", "mission": str(mission_path), "seed": seed, "views_planned": len(plan),
              "image_size": [renderer.width, renderer.height], "ground": "flat" if flat else "mission",
              "noise_scale": noise_scale, "arm_q": [round(float(x), 5) for x in q]}
    comparison = dict(errors)
    lidars: list[LidarCameraCalibration] = []
    if lidar_scans > 0:
        lidars, lidar_errors = lidar_camera_sim(mission, q, camera, terrain, boxes, plan, corners, result.rig.left,
                                                board, lidar_scans, seed, noise_scale)
        for name, e in lidar_errors.items():
            figures[f"calibration.{name}_camera_translation_error_m"] = e["translation_error_m"]
            figures[f"calibration.{name}_camera_rotation_error_deg"] = e["rotation_error_deg"]
            comparison.update({f"{name}_camera_{k}": v for k, v in e.items()})
        figures["calibration.lidar_camera_translation_error_m"] = max(e["translation_error_m"]
                                                                      for e in lidar_errors.values())
        figures["calibration.lidar_camera_rotation_error_deg"] = max(e["rotation_error_deg"]
                                                                     for e in lidar_errors.values())
        figures["calibration.lidar_camera_rms_mm"] = max(r.rms_mm for r in lidars)
        figures["calibration.lidar_board_points_min"] = float(min(min(r.view_points) for r in lidars))
        source["lidar_scans_per_view"] = lidar_scans
    translation = [v for k, v in figures.items() if k.endswith("translation_error_m")]
    rotation = [v for k, v in figures.items() if k.endswith("rotation_error_deg")]
    figures["calibration.max_translation_error_m"] = max(translation)
    figures["calibration.max_rotation_error_deg"] = max(rotation)
    document = calibration_document(result, source, comparison=comparison)
    if lidars:
        document["lidar_camera"] = lidar_camera_section(lidars)
    return SimCalibration(figures, result, truth, plan, instructions(plan, board, cabin, terrain.height_at),
                          document, images, lidars)


# ----------------------------------------------------------------------------- command line (parser: .calibrate_cli)

def run_calibrate(args: argparse.Namespace) -> int:
    """Run ``earthcut calibrate``; 0 when the goals are met, 1 when not, 2 on a capture that cannot be used."""
    if getattr(args, "calibrate_mode", "sim") != "sim":
        print(f"earthcut calibrate: mode {args.calibrate_mode!r} is not built yet", file=sys.stderr)
        return EXIT_INVALID
    if not 1 <= args.views <= 20:
        print("earthcut calibrate: --views must be between 1 and 20", file=sys.stderr)
        return EXIT_INVALID
    scans = lidar_scans(args)
    start = time.perf_counter()
    try:
        run = calibrate_stereo_sim(args.mission, seed=args.seed, views=args.views, flat=args.flat,
                                   width=args.width, height=args.height, lidar_scans=scans)
    except CalibrationError as exc:
        print(f"earthcut calibrate: {exc.message}", file=sys.stderr)
        return EXIT_INVALID
    figures = dict(run.figures, **{"calibration.time_s": time.perf_counter() - start})
    goals = dict(GOALS, **(LIDAR_GOALS if scans else {}))
    if args.out:
        path = write_calibration(Path(args.out) / FILE_NAME, run.document)
        if not args.json:
            print(f"wrote {path}")
    if args.plan and not args.json:
        print("\n".join(run.instructions))
    if args.json:
        print(json.dumps(figures))
    else:
        if not scans:
            print("LiDAR-to-camera not calibrated (reduced image size; --lidar-scans N runs it anyway)")
        for key, value in figures.items():
            goal = goals.get(key)
            mark = "" if goal is None else f"  (goal <= {goal}: {'met' if value <= goal else 'NOT met'})"
            print(f"{key}: {value:.4g}{mark}")
    met = all(figures[key] <= goal for key, goal in goals.items())
    return EXIT_OK if met else EXIT_FAILED


def lidar_scans(args: argparse.Namespace) -> int:
    """LiDAR revolutions per board pose: ``--lidar-scans``, by default SCANS_PER_VIEW at the machine file's image
    size and none at a reduced one (half-size images leave the camera's principal point ~0.7 px, i.e. ~0.08 deg,
    loose: over the cabin LiDAR's 4 m lever that alone is ~5 mm, the goal)."""
    explicit = getattr(args, "lidar_scans", None)
    if explicit is not None:
        return max(int(explicit), 0)
    return 0 if (args.width is not None or args.height is not None) else SCANS_PER_VIEW


__all__ = ["calibrate_stereo_sim", "calibration_pose", "lidar_camera_sim", "run_calibrate"]
