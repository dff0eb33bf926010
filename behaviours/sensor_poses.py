"""The sensor poses the leaves hand the plugins: the backend's scans and pairs re-posed from the calibration.

A backend poses its scans and pairs from the machine file's nominal mounts; ``CalibrationLoaded?`` puts the
extrinsics the mission uses on the blackboard (:data:`.keys.EXTRINSICS`), and the leaves that pass scans and pairs
to the mapping and inspection plugins compose the poses from them and the measured configuration
(:mod:`earthcut.model.calibration.extrinsics`). With the nominal extrinsics (or none on the blackboard: a tree
without ``CalibrationLoaded?``) a scan keeps the backend's pose, which is the same composition: a run without a
calibration file is unchanged bit for bit, the sim's ``scan_pose: true`` (true poses, for study) included.

A pair's pose prior is composed the same way (:func:`posed_pair`); with a calibrate file's lenses and right camera
(:attr:`Extrinsics.stereo`) the pair is rectified from them too (:mod:`earthcut.model.calibration.rectify`): its
images, intrinsics, baseline and the prior of the rectified left camera. Without them (nominal extrinsics, a
simple file) the backend's images, intrinsics and baseline are kept as they are.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from earthcut.model.calibration.extrinsics import Extrinsics, repose_scan
from earthcut.model.calibration.rectify import Rectifiers
from earthcut.model.frames import BasePose
from earthcut.model.messages import LidarScan, StereoPair

from . import keys
from .leaf import Port

#: the port a leaf declares to read the extrinsics (optional: nominal without it)
EXTRINSICS_PORT = Port(keys.EXTRINSICS, "the sensor extrinsics (CalibrationLoaded?); the machine file's without",
                       required=False)


def leaf_extrinsics(leaf: Any) -> Extrinsics:
    """The extrinsics on the leaf's ``extrinsics`` port, or the machine file's nominal ones."""
    try:
        found = leaf.read("extrinsics")
    except KeyError:
        found = None
    return found if found is not None else Extrinsics.from_machine(leaf.context.require_machine())


def posed_scans(leaf: Any, scans: list[LidarScan]) -> list[LidarScan]:
    """The scans posed from the leaf's extrinsics (unchanged with nominal ones)."""
    extrinsics = leaf_extrinsics(leaf)
    if extrinsics.nominal or not scans:
        return scans
    machine = leaf.context.require_machine()
    return [repose_scan(scan, machine, extrinsics) for scan in scans]


#: the rectifying maps, made once per calibrated rig and image size
_RECTIFIERS = Rectifiers()


def posed_pair(leaf: Any, pair: StereoPair, q: ArrayLike, base: BasePose | None) -> StereoPair:
    """The pair with its pose prior composed from ``q`` (a joint state already corrected by the calibration's
    boom-angle offset: the leaves' state) and the leaf's extrinsics, and rectified by the calibrated lenses and
    right camera where the extrinsics have them."""
    extrinsics = leaf_extrinsics(leaf)
    machine = leaf.context.require_machine()
    q = np.array(q, dtype=float)
    prior = extrinsics.for_corrected_q().sensor_pose(machine, "stereo_camera", q, base)
    posed = StereoPair(pair.time, pair.left, pair.right, pair.intrinsics, pair.baseline, prior, q)
    if extrinsics.stereo is None:
        return posed
    height, width = pair.left.shape[:2]
    return _RECTIFIERS.get(extrinsics.stereo, width, height).pair(posed)


__all__ = ["EXTRINSICS_PORT", "leaf_extrinsics", "posed_pair", "posed_scans"]
