"""The ``earthcut calibrate`` command line: its parser alone, so that building the CLI imports no renderer.

The command itself is :func:`earthcut.executive.calibrate.run_calibrate`.
"""

from __future__ import annotations

import argparse
from typing import Any

FILE_NAME = "calibration.yaml"

HELP = """Calibrate the stereo camera with one checkerboard (camera-to-camera, Zhang's method).

workflow (sim): the board is placed at the guided capture plan's poses in front of the boom camera
(arm at the mission's inspection pose, swung toward the ROI), a raw pair (true intrinsics, distortion and
right-camera mounting, unknown to the calibration) is rendered at each, the corners are found, each camera
calibrated and then the pair; the result is compared with the simulator's truth and written to
DIR/calibration.yaml. The plan's instructions (where a person holds the board next) are printed too.
Then each LiDAR (truly mounted a few cm and tenths of a degree off the machine file, unknown to the
calibration) scans the board at the same poses, 20 revolutions each (the board held still for 2 s);
the board's points are found where the nominal mount puts the camera's board, and the LiDAR's pose in the
camera solved so that they lie on the camera's board planes (LiDAR-to-camera).
Goals: stereo RMS <= 0.3 px; every extrinsic (right camera, each LiDAR in the camera) within 5 mm and
0.1 deg of the truth. LiDAR-LiDAR over the boom angle and sensors-to-vehicle are not built yet (issue 15)."""


def add_calibrate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``calibrate`` (with its ``sim`` mode) on a command line's subparsers."""
    p = subparsers.add_parser("calibrate", help="calibrate the sensors with one checkerboard (so far: the stereo "
                                                "camera, in simulation against its known truth)",
                              description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    modes = p.add_subparsers(dest="calibrate_mode", metavar="MODE", required=True)
    s = modes.add_parser("sim", help="place the board in the sim, capture, calibrate and compare with the truth",
                         description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("mission", metavar="MISSION", help="a mission file (its machine's stereo camera, ground and ROI)")
    s.add_argument("--out", metavar="DIR", help=f"folder for {FILE_NAME} (default: not written)")
    s.add_argument("--json", action="store_true", help='print one JSON object {"calibration.<figure>": value}')
    s.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the image noise (default 0)")
    s.add_argument("--views", type=int, default=15, metavar="N", help="board poses to capture (default 15, 6-20)")
    s.add_argument("--flat", action="store_true", help="flat ground under the board instead of the mission's")
    s.add_argument("--width", type=int, default=None, metavar="PX", help="render narrower images (default: the "
                                                                           "machine file's width)")
    s.add_argument("--height", type=int, default=None, metavar="PX", help="render lower images")
    s.add_argument("--plan", action="store_true", help="print the capture instructions")
    s.add_argument("--lidar-scans", type=int, default=None, metavar="N",
                   help="LiDAR revolutions per board pose (default 20 at the machine file's image size, 0 - no "
                        "LiDAR-to-camera - with --width/--height: the half-size camera is too loose for its goal)")
    return p
