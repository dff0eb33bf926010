"""``earthcut calibrate``: the sensors calibrated with one checkerboard, in simulation or from a capture.

``sim MISSION``: the simulator captures (:mod:`.calibrate_sim`: the board at the guided plan's poses
in front of the boom camera at the mission's inspection pose, raw pairs through the true lenses,
scans from the truly mounted LiDARs, then the boom, swing and stick sweeps with the boom angle read
with its zero error), the capture is solved as a real one would be
(:func:`earthcut.model.calibration.pipeline.solve_capture`: stereo by Zhang's method, each LiDAR to
the left camera, LiDAR-to-LiDAR over the boom angle and sensors-to-vehicle) and compared with the
simulator's truth. ``--save-capture DIR`` writes the capture's files (images, scans, joint angles,
manifest with its truth section). ``solve CAPTURE_DIR``: the same solve from such files alone - a real
machine's - with the comparison only where the manifest has a truth section; it imports nothing of
the simulator.

``add_calibrate_parser(subparsers)`` (in :mod:`.calibrate_cli`) and ``run_calibrate(args)`` are what the
command line registers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.capture import Capture, load_capture, save_capture
from earthcut.model.calibration.errors import CalibrationError
from earthcut.model.calibration.file import write_calibration
from earthcut.model.calibration.pipeline import Solution, solve_capture
from earthcut.model.calibration.plan import PlannedView
from earthcut.model.calibration.truth import compare_with_truth
from earthcut.model.machine import Machine

from .calibrate_cli import FILE_NAME

EXIT_OK, EXIT_FAILED, EXIT_INVALID = 0, 1, 2
#: the issue's goals
GOALS = {"calibration.stereo_rms_px": 0.3, "calibration.stereo_translation_error_m": 0.005,
         "calibration.stereo_rotation_error_deg": 0.1}
LIDAR_GOALS = {"calibration.lidar_camera_translation_error_m": 0.005,
               "calibration.lidar_camera_rotation_error_deg": 0.1,
               "calibration.max_translation_error_m": 0.005, "calibration.max_rotation_error_deg": 0.1}
BOOM_GOALS = {"calibration.boom_angle_offset_error_deg": 0.1}
SCANS_PER_VIEW = 20  # LiDAR revolutions per board pose: the board held still for 2 s at 10 Hz


@dataclass
class SimCalibration:
    """A calibration (simulated or from a capture): its figures, the solution, the file's contents and the
    capture it came from, with the plan and instructions where it was planned here."""

    figures: dict[str, float]
    solution: Solution
    document: dict[str, Any]
    capture: Capture
    plan: list[PlannedView]
    instructions: list[str]


def finish(capture: Capture, machine: Machine) -> tuple[dict[str, float], Solution, dict[str, Any]]:
    """Solve a capture and, where it carries the simulator's truth, compare: the figures (with the largest
    translation and rotation error over every extrinsic) and the file's contents."""
    solution = solve_capture(capture, machine)
    figures = dict(solution.figures)
    document = solution.document
    if capture.truth is not None:
        errors, comparison = compare_with_truth(solution, capture.truth)
        figures.update(errors)
        document["comparison"] = {k: float(f"{v:.6g}") for k, v in comparison.items()}
        translation = [v for k, v in figures.items() if k.endswith("translation_error_m")]
        rotation = [v for k, v in figures.items() if k.endswith("rotation_error_deg")]
        figures["calibration.max_translation_error_m"] = max(translation)
        figures["calibration.max_rotation_error_deg"] = max(rotation)
    return figures, solution, document


def calibrate_stereo_sim(mission_path: str | Path, *, seed: int = 0, views: int = 15, flat: bool = False,
                         width: int | None = None, height: int | None = None, noise_scale: float = 1.0,
                         board: BoardSpec | None = None, lidar_scans: int = 0, sweeps: bool = True,
                         capture_dir: str | Path | None = None) -> SimCalibration:
    """Capture in the simulator, solve and compare with its truth; with ``lidar_scans`` > 0 the LiDARs too and
    (``sweeps``) LiDAR-to-LiDAR and sensors-to-vehicle. ``capture_dir`` saves the capture's files first.

    ``width`` x ``height`` renders smaller images (the focal length scales with them): tests
    use 640 x 360. Raises :class:`CalibrationError` when the capture cannot be calibrated.
    """
    from .calibrate_sim import capture_sim  # noqa: PLC0415 - the simulator only for ``calibrate sim``
    from .mission import load_mission  # noqa: PLC0415

    sim = capture_sim(mission_path, seed=seed, views=views, flat=flat, width=width, height=height,
                      noise_scale=noise_scale, board=board, lidar_scans=lidar_scans, sweeps=sweeps)
    if capture_dir is not None:
        save_capture(sim.capture, capture_dir)
    figures, solution, document = finish(sim.capture, load_mission(mission_path).machine)
    return SimCalibration(figures, solution, document, sim.capture, sim.plan, sim.instructions)


def solve_capture_dir(folder: str | Path, machine_file: str | Path | None = None) -> SimCalibration:
    """Solve a saved capture (``earthcut calibrate solve``): its manifest's machine file unless ``machine_file``."""
    from earthcut.model.machine import load_machine  # noqa: PLC0415

    capture = load_capture(folder)
    path = Path(machine_file) if machine_file is not None else Path(capture.machine)
    if not path.is_absolute() and not path.exists() and (Path(folder) / path).exists():
        path = Path(folder) / path
    if not path.is_file():
        raise CalibrationError("mismatched_capture", f"the capture's machine file {path} is not there: give it "
                                                     f"with --machine FILE")
    figures, solution, document = finish(capture, load_machine(path))
    return SimCalibration(figures, solution, document, capture, [], [])


# ----------------------------------------------------------------------------- command line (parser: .calibrate_cli)

def goals_for(figures: dict[str, float]) -> dict[str, float]:
    """The goals that apply to a run's figures: the stereo RMS always, the rest where their figure was measured."""
    goals = {k: v for k, v in {**GOALS, **LIDAR_GOALS, **BOOM_GOALS}.items() if k in figures}
    return goals


def report(run: SimCalibration, args: argparse.Namespace, start: float) -> int:
    """Write the file, print the figures (JSON or text with the goals), and the exit status."""
    figures = dict(run.figures, **{"calibration.time_s": time.perf_counter() - start})
    goals = goals_for(figures)
    if args.out:
        path = write_calibration(Path(args.out) / FILE_NAME, run.document)
        if not args.json:
            print(f"wrote {path}")
    if getattr(args, "plan", False) and not args.json:
        print("\n".join(run.instructions))
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            goal = goals.get(key)
            mark = "" if goal is None else f"  (goal <= {goal}: {'met' if value <= goal else 'NOT met'})"
            print(f"{key}: {value:.4g}{mark}")
    met = all(figures[key] <= goal for key, goal in goals.items())
    return EXIT_OK if met else EXIT_FAILED


def run_calibrate(args: argparse.Namespace) -> int:
    """Run ``earthcut calibrate``; 0 when the goals are met, 1 when not, 2 on a capture that cannot be used."""
    mode = getattr(args, "calibrate_mode", "sim")
    start = time.perf_counter()
    if mode == "solve":
        try:
            run = solve_capture_dir(args.capture, getattr(args, "machine", None))
        except CalibrationError as exc:
            print(f"earthcut calibrate: {exc.message}", file=sys.stderr)
            return EXIT_INVALID
        return report(run, args, start)
    if mode != "sim":
        print(f"earthcut calibrate: unknown mode {mode!r}", file=sys.stderr)
        return EXIT_INVALID
    if not 1 <= args.views <= 20:
        print("earthcut calibrate: --views must be between 1 and 20", file=sys.stderr)
        return EXIT_INVALID
    scans = lidar_scans(args)
    try:
        run = calibrate_stereo_sim(args.mission, seed=args.seed, views=args.views, flat=args.flat,
                                   width=args.width, height=args.height, lidar_scans=scans,
                                   sweeps=not getattr(args, "no_sweeps", False),
                                   capture_dir=getattr(args, "save_capture", None))
    except CalibrationError as exc:
        print(f"earthcut calibrate: {exc.message}", file=sys.stderr)
        return EXIT_INVALID
    if not scans and not args.json:
        print("LiDAR-to-camera, LiDAR-to-LiDAR and sensors-to-vehicle not calibrated (reduced image size; "
              "--lidar-scans N runs them anyway)")
    return report(run, args, start)


def lidar_scans(args: argparse.Namespace) -> int:
    """LiDAR revolutions per board pose: ``--lidar-scans``, by default SCANS_PER_VIEW at the machine file's image
    size and none at a reduced one (half-size images leave the camera's principal point ~0.7 px, i.e. ~0.08 deg,
    loose: over the cabin LiDAR's 4 m lever that alone is ~5 mm, the goal)."""
    explicit = getattr(args, "lidar_scans", None)
    if explicit is not None:
        return max(int(explicit), 0)
    return 0 if (args.width is not None or args.height is not None) else SCANS_PER_VIEW


def calibration_pose(mission: Any):
    """The capture pose (see :func:`earthcut.executive.calibrate_sim.calibration_pose`)."""
    from .calibrate_sim import calibration_pose as pose  # noqa: PLC0415

    return pose(mission)


__all__ = ["BOOM_GOALS", "GOALS", "LIDAR_GOALS", "SimCalibration", "calibrate_stereo_sim", "calibration_pose",
           "finish", "run_calibrate", "solve_capture_dir"]
