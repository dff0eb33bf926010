"""The ``earthcut calibrate`` command line: its parser alone, so that building the CLI imports no renderer.

The command itself is :func:`earthcut.executive.calibrate.run_calibrate`.
"""

from __future__ import annotations

import argparse
from typing import Any

FILE_NAME = "calibration.yaml"

HELP = """Calibrate the sensors with one checkerboard: the stereo camera (camera-to-camera, Zhang's method), each
LiDAR to the camera, LiDAR-to-LiDAR over the boom angle and sensors-to-vehicle.

workflow (sim MISSION): the arm is held at the mission's inspection pose, swung toward the ROI.
 1. Views: the board is placed at the guided capture plan's poses in front of the boom camera; at each a raw
    pair (true intrinsics, distortion and right-camera mounting, unknown to the calibration) is rendered and
    each LiDAR (truly mounted a few cm and tenths of a degree off the machine file) scans it for 2 s.
 2. Sweeps (planned so the board stays wholly in view: on quick the boom +-10 deg, the swing +-20 deg, the
    stick +-14 deg): the board stands still on its stand while the boom moves through its range (7 angles) and
    the cabin swings through its (9), then is strapped to the bucket while the stick moves (9); the machine
    reads its boom angle with a zero error (unknown to the calibration).
 3. Solve, as for a real machine's capture: corners found, each camera then the pair calibrated (from the
    views and the boom and swing sweeps' pairs); each LiDAR's board points put on the camera's board planes
    (LiDAR-to-camera); the two LiDARs' relative poses at the boom angles (through the camera and the
    LiDAR-to-camera extrinsics) solved with the swing and stick axes for the boom-angle offset and the boom
    LiDAR's mount about the boom axis (r_l) (LiDAR-to-LiDAR); every sensor's pose in the boom-axis frame {b0}
    from the measured boom angle (sensors-to-vehicle). The relative poses alone cannot tell a boom-angle
    offset from the boom LiDAR's pitch on its bracket: the stick axis (the boom's distal pin) and the swing
    axis (the cabin's vertical) are the references that can.
 4. Compare with the simulator's truth and write DIR/calibration.yaml; --plan prints what a person and the
    operator do at each step, --save-capture DIR the capture's files.
Goals: stereo RMS <= 0.3 px; every extrinsic and every sensor's pose in {b0} within 5 mm and 0.1 deg of the
truth; the boom-angle offset within 0.1 deg.

workflow (solve CAPTURE_DIR): the same solve from a capture's files alone (a real machine's, or one saved by
sim --save-capture): DIR/manifest.yaml (machine file, board, each epoch's images, scans and measured joint
angles), GROUP/NN_left.png, NN_right.png, NN_scans.npz for GROUP views, boom, swing, stick. It prints the same
figures; the comparison with a truth only where the manifest has a truth section (a simulated capture)."""


def add_calibrate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``calibrate`` (with its ``sim`` and ``solve`` modes) on a command line's subparsers."""
    p = subparsers.add_parser("calibrate", help="calibrate the sensors with one checkerboard (in simulation "
                                                "against its known truth, or from a capture's files)",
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
                        "LiDAR steps - with --width/--height: the half-size camera is too loose for their goals)")
    s.add_argument("--no-sweeps", action="store_true",
                   help="capture the board views only: no LiDAR-to-LiDAR, no sensors-to-vehicle")
    s.add_argument("--save-capture", metavar="DIR", help="write the capture's images, scans, joint angles and "
                                                         "manifest (with the truth) to DIR, for calibrate solve")
    v = modes.add_parser("solve", help="calibrate from a capture's files (a real machine's, or sim --save-capture)",
                         description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    v.add_argument("capture", metavar="CAPTURE_DIR", help="the capture's folder (with manifest.yaml)")
    v.add_argument("--out", metavar="DIR", help=f"folder for {FILE_NAME} (default: not written)")
    v.add_argument("--json", action="store_true", help='print one JSON object {"calibration.<figure>": value}')
    v.add_argument("--machine", metavar="FILE", help="the machine file (default: the one the manifest names)")
    return p
