"""The sensor extrinsics the consumers compose poses from: each sensor's mount in its link frame and the boom-angle
offset, nominal (the machine file) or calibrated (a calibration file).

A backend reports where its sensors were from the machine file's nominal mounts; the mapping and inspection
leaves re-pose what it hands them from the measured configuration and these extrinsics
(:func:`sensor_pose`)::

    site <- sensor = link(q with the boom angle corrected by -offset, base) @ mount

The boom angle's correction turns the boom link about its foot pin (its y axis) by ``offset``:
``boom(theta - offset) = boom(theta) @ rot_y(offset)``, as :meth:`.boom_frames.BoomFrames.joint` has it.
Two file formats are read (:func:`extrinsics_from_document`): what ``earthcut calibrate`` writes (its
``sensors_to_vehicle`` section, or ``lidar_lidar`` for the offset, and its ``stereo_camera`` section: both lenses'
intrinsics and distortion and the right camera's pose, :attr:`Extrinsics.stereo`) and the simple mapping
``{sensor: {xyz: [m], rpy: [deg]}}`` (each mount in its link frame, no offset, no lenses: the pairs stay as the
backend gives them).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike

from earthcut.model.calibration.lens import Lens, StereoRig
from earthcut.model.frames import BasePose, Transform, rot_y
from earthcut.model.machine import Machine
from earthcut.model.messages import LidarScan, StereoPair


#: the ``kind`` of a file ``earthcut calibrate`` writes (:data:`.file.KIND`; not imported: that pulls in OpenCV)
KIND = "earthcut.calibration.stereo"
#: the sensors every extrinsics set must hold
SENSORS = ("cabin_lidar", "boom_lidar", "stereo_camera")


class ExtrinsicsError(ValueError):
    """A calibration file that cannot give the extrinsics: the message says why."""


@dataclass(frozen=True)
class Extrinsics:
    """Per sensor its link (``cabin``, ``boom``, ...) and mount (sensor -> link); the boom-angle offset [rad]
    (measured minus true); where they came from (``"nominal"`` or a file's path); and the stereo camera's
    calibrated lenses and right-from-left pose (``stereo``, from a calibrate file; None: the backend's rectified
    pairs are used as they come, with their intrinsics and baseline)."""

    links: Mapping[str, str]
    mounts: Mapping[str, Transform]
    boom_angle_offset: float = 0.0
    source: str = "nominal"
    nominal: bool = field(default=False, compare=False)
    stereo: StereoRig | None = field(default=None, compare=False)

    @classmethod
    def from_machine(cls, machine: Machine, sensors: tuple[str, ...] = SENSORS) -> "Extrinsics":
        """The machine file's mounts, no offset (what the backends bake into their scans and pairs)."""
        links, mounts = {}, {}
        for name in sensors:
            mount = machine.mount(name)
            links[name] = mount.link
            mounts[name] = Transform.from_xyz_rpy(mount.xyz, mount.rpy)
        return cls(links, mounts, 0.0, "nominal", nominal=True)

    def link_frames(self, machine: Machine, q: ArrayLike, base: BasePose | None = None) -> dict[str, Transform]:
        """The link frames at measured ``q`` with the boom angle corrected by the offset."""
        frames = machine.link_transforms(q, base)
        if self.boom_angle_offset != 0.0:
            shape = np.shape(frames["boom"].translation)[:-1]
            turn = Transform(rot_y(np.full(shape, self.boom_angle_offset)), np.zeros(shape + (3,)))
            frames["boom"] = frames["boom"] @ turn
        return frames

    def corrected_q(self, machine: Machine, q: ArrayLike) -> np.ndarray:
        """The measured configuration with the boom angle's zero error taken out, for everything that works
        from the joint state (the planner, the MPC, the arm's pose in the map).

        A boom IMU that reads its pitch ``offset`` high reads the boom angle ``offset`` high and the stick's
        (the difference of the two pitches) ``offset`` low; the stick's and bucket's own IMUs are right. A
        calibrated sensor rig on an uncorrected arm would put the map right and the bucket ``offset`` x reach
        off it (0.35 deg at 6.5 m: 4 cm)."""
        q = np.asarray(q, dtype=float)
        if self.boom_angle_offset == 0.0:
            return q
        kin = machine.kinematics
        theta = kin.joint_angles(q, check=False)
        return kin.cylinder_lengths(theta + np.array([0.0, -self.boom_angle_offset, self.boom_angle_offset, 0.0]))

    def for_corrected_q(self) -> "Extrinsics":
        """The same mounts for a configuration already :meth:`corrected_q` (the leaves' joint state): no offset
        left to turn the boom by."""
        return dataclasses.replace(self, boom_angle_offset=0.0)

    def sensor_pose(self, machine: Machine, name: str, q: ArrayLike, base: BasePose | None = None) -> Transform:
        """Sensor ``name`` -> site at measured configuration ``q`` and crawler pose ``base``."""
        return self.link_frames(machine, q, base)[self.links[name]] @ self.mounts[name]


def sensor_pose(machine: Machine, extrinsics: Extrinsics, name: str, q: ArrayLike,
                base: BasePose | None = None) -> Transform:
    """Sensor ``name`` -> site from the measured configuration, the base pose and the extrinsics."""
    return extrinsics.sensor_pose(machine, name, q, base)


def repose_scan(scan: LidarScan, machine: Machine, extrinsics: Extrinsics) -> LidarScan:
    """The scan with its pose composed from its ``q``, its ``base`` and the extrinsics (points unchanged)."""
    return dataclasses.replace(scan, pose=extrinsics.sensor_pose(machine, scan.sensor, scan.q, scan.base))


def repose_pair(pair: StereoPair, machine: Machine, extrinsics: Extrinsics, q: ArrayLike | None = None,
                base: BasePose | None = None) -> StereoPair:
    """The pair with its pose prior composed from ``q`` (default: the pair's) and the extrinsics."""
    q = pair.q if q is None else np.asarray(q, dtype=float)
    return dataclasses.replace(pair, pose_prior=extrinsics.sensor_pose(machine, "stereo_camera", q, base), q=q)


# ----------------------------------------------------------------------------- files


def _transform(entry: Any, where: str) -> Transform:
    """``{R, t}`` (exact) or ``{xyz: [m], rpy: [deg]}`` -> a transform."""
    if not isinstance(entry, Mapping):
        raise ExtrinsicsError(f"{where}: expected {{xyz, rpy}} or {{R, t}}")
    if "R" in entry and "t" in entry:
        rotation, translation = _numbers(entry["R"], (3, 3), f"{where}.R"), _numbers(entry["t"], (3,), f"{where}.t")
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise ExtrinsicsError(f"{where}.R: not a rotation matrix")
        return Transform(rotation, translation)
    xyz, rpy = _numbers(entry.get("xyz"), (3,), f"{where}.xyz"), _numbers(entry.get("rpy"), (3,), f"{where}.rpy")
    return Transform.from_xyz_rpy(tuple(xyz), tuple(math.radians(a) for a in rpy))


def _numbers(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != shape or not np.all(np.isfinite(array)) or isinstance(value, (str, bytes)):
        raise ExtrinsicsError(f"{where}: expected {'x'.join(map(str, shape))} finite numbers")
    return array


def _lens(entry: Any, where: str) -> Lens:
    """``{width, height, fx, fy, cx, cy, distortion}`` (what :mod:`.file` writes) -> a lens."""
    if not isinstance(entry, Mapping):
        raise ExtrinsicsError(f"{where}: expected width, height, fx, fy, cx, cy and distortion")
    size = _numbers([entry.get("width"), entry.get("height")], (2,), f"{where}.width/height")
    if np.any(size < 1) or np.any(size != np.round(size)):
        raise ExtrinsicsError(f"{where}.width/height: expected whole numbers of pixels")
    fx, fy, cx, cy = (float(_numbers(entry.get(key), (), f"{where}.{key}")) for key in ("fx", "fy", "cx", "cy"))
    if fx <= 0.0 or fy <= 0.0:
        raise ExtrinsicsError(f"{where}: focal lengths must be positive")
    distortion = _numbers(entry.get("distortion"), (5,), f"{where}.distortion")
    return Lens(int(size[0]), int(size[1]), fx, fy, cx, cy, tuple(float(d) for d in distortion))


def _stereo_rig(section: Any) -> StereoRig | None:
    """A calibrate file's ``stereo_camera`` section (both lenses and OpenCV's right-from-left ``R, T``), or None
    when the file has none."""
    if section is None:
        return None
    where = "stereo_camera"
    if not isinstance(section, Mapping):
        raise ExtrinsicsError(f"{where}: expected left, right and right_from_left")
    left, right = _lens(section.get("left"), f"{where}.left"), _lens(section.get("right"), f"{where}.right")
    if (left.width, left.height) != (right.width, right.height):
        raise ExtrinsicsError(f"{where}: the lenses were calibrated at different image sizes")
    pose = section.get("right_from_left")
    if not isinstance(pose, Mapping) or "R" not in pose or "T" not in pose:
        raise ExtrinsicsError(f"{where}.right_from_left: expected R and T")
    right_from_left = _transform({"R": pose["R"], "t": pose["T"]}, f"{where}.right_from_left")
    if np.linalg.norm(right_from_left.translation) < 1e-3:
        raise ExtrinsicsError(f"{where}.right_from_left.T: no baseline")
    return StereoRig(left, right, right_from_left)


def _check_links(links: Mapping[str, str], machine: Machine | None) -> None:
    if machine is None:
        return
    for name, link in links.items():
        if machine.mount(name).link != link:
            raise ExtrinsicsError(f"{name}: mounted on the {link} in the file, on the {machine.mount(name).link} "
                                  f"in the machine file")


def _calibrate_document(doc: Mapping[str, Any], machine: Machine | None, source: str) -> Extrinsics:
    """What ``earthcut calibrate`` writes: ``sensors_to_vehicle`` (mounts in links, offset)."""
    owner = doc.get("machine")
    if machine is not None and isinstance(owner, Mapping) and owner.get("name") not in (None, machine.spec.name):
        raise ExtrinsicsError(f"calibrated on machine {owner.get('name')!r}, the mission's is {machine.spec.name!r}")
    vehicle = doc.get("sensors_to_vehicle")
    if not isinstance(vehicle, Mapping) or not isinstance(vehicle.get("sensors"), Mapping):
        raise ExtrinsicsError("no sensors_to_vehicle section: calibrate with the LiDARs and the sweeps "
                              "(earthcut calibrate sim/solve without --no-sweeps)")
    sensors = vehicle["sensors"]
    missing = [name for name in SENSORS if name not in sensors]
    if missing:
        raise ExtrinsicsError(f"sensors_to_vehicle names no {', '.join(missing)}")
    links, mounts = {}, {}
    for name in SENSORS:
        entry = sensors[name]
        if not isinstance(entry, Mapping) or not isinstance(entry.get("link"), str):
            raise ExtrinsicsError(f"sensors_to_vehicle.sensors.{name}: expected its link and mount")
        links[name] = entry["link"]
        mounts[name] = _transform(entry.get("mount"), f"sensors_to_vehicle.sensors.{name}.mount")
    offset = vehicle.get("boom_angle_offset_deg", (doc.get("lidar_lidar") or {}).get("boom_angle_offset_deg"))
    offset_deg = float(_numbers(offset, (), "sensors_to_vehicle.boom_angle_offset_deg"))
    _check_links(links, machine)
    stereo = _stereo_rig(doc.get("stereo_camera"))
    return Extrinsics(links, mounts, math.radians(offset_deg), source, stereo=stereo)


def _simple_document(doc: Mapping[str, Any], machine: Machine | None, source: str) -> Extrinsics:
    """``{sensor: {xyz, rpy}}``: each mount in the machine file's link of that sensor, no offset."""
    missing = [name for name in SENSORS if not isinstance(doc.get(name), Mapping)]
    if missing:
        raise ExtrinsicsError(f"no extrinsics for {', '.join(missing)}")
    mounts = {name: _transform(doc[name], name) for name in SENSORS}
    links = {name: (machine.mount(name).link if machine is not None else str(doc[name].get("link", "")))
             for name in SENSORS}
    return Extrinsics(links, mounts, 0.0, source)


def extrinsics_from_document(doc: Any, machine: Machine | None = None, source: str = "<document>") -> Extrinsics:
    """The extrinsics of a calibration file's contents (either format), checked against ``machine`` if given."""
    if not isinstance(doc, Mapping):
        raise ExtrinsicsError("expected a mapping: a calibration file of earthcut calibrate, or sensor -> {xyz, rpy}")
    if doc.get("kind") == KIND or "sensors_to_vehicle" in doc:
        return _calibrate_document(doc, machine, source)
    return _simple_document(doc, machine, source)


def load_extrinsics(path: str | Path, machine: Machine | None = None) -> Extrinsics:
    """Read a calibration file (either format); :class:`ExtrinsicsError` says why it cannot be used."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ExtrinsicsError(f"cannot read it ({exc.strerror or exc})") from exc
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ExtrinsicsError(f"not YAML ({exc})") from exc
    return extrinsics_from_document(doc, machine, str(path))


__all__ = ["SENSORS", "Extrinsics", "ExtrinsicsError", "extrinsics_from_document", "load_extrinsics",
           "repose_pair", "repose_scan", "sensor_pose"]
