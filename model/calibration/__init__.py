"""Sensor calibration with one checkerboard (issue 15): camera-to-camera, LiDAR-to-camera, LiDAR-to-LiDAR over
the boom angle and sensors-to-vehicle.

The machine model owns the extrinsics a calibration produces, so the code that estimates
them lives here: the board (:mod:`.board`), the lens model (:mod:`.lens`), corner
detection (:mod:`.detect`), the capture checks (:mod:`.conditioning`, :mod:`.errors`), Zhang's
method for the pair (:mod:`.stereo`), the board's plane in each sensor (:mod:`.board_plane`), the
LiDAR-to-camera extrinsic (:mod:`.lidar_camera`), the boom-angle offset and the boom LiDAR's mount
(:mod:`.lidar_lidar`, with the swing and stick axes of :mod:`.revolute` and the sweeps of
:mod:`.boom_sweeps`), the sensors in the boom-axis frame {b0} (:mod:`.vehicle`, :mod:`.boom_frames`),
the guided capture (:mod:`.plan`, :mod:`.sweep_plan`), a saved capture (:mod:`.capture`), the whole
solve from one (:mod:`.pipeline`), the comparison with a known truth (:mod:`.compare`, :mod:`.truth`)
and the file (:mod:`.file`). OpenCV is imported on first use.
"""

from .board import BoardSpec
from .errors import CalibrationError
from .lens import Lens, StereoRig, nominal_rig, pinhole

__all__ = ["BoardSpec", "CalibrationError", "Lens", "StereoRig", "nominal_rig", "pinhole"]
