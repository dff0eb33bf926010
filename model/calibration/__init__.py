"""Sensor calibration with one checkerboard (issue 15): so far camera-to-camera and LiDAR-to-camera.

The machine model owns the extrinsics a calibration produces, so the code that estimates
them lives here: the board (:mod:`.board`), the lens model (:mod:`.lens`), corner
detection (:mod:`.detect`), the capture checks (:mod:`.conditioning`, :mod:`.errors`), Zhang's
method for the pair (:mod:`.stereo`), the board's plane in each sensor (:mod:`.board_plane`), the
LiDAR-to-camera extrinsic (:mod:`.lidar_camera`), the guided capture (:mod:`.plan`), the comparison
with a known truth (:mod:`.compare`) and the file (:mod:`.file`). OpenCV is imported on
first use.
"""

from .board import BoardSpec
from .errors import CalibrationError
from .lens import Lens, StereoRig, nominal_rig, pinhole

__all__ = ["BoardSpec", "CalibrationError", "Lens", "StereoRig", "nominal_rig", "pinhole"]
