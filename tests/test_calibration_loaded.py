"""``CalibrationLoaded?``'s truth table, the extrinsics it writes, the leaves that pose from them, and the mission
validator's check of a referenced calibration file (located at the ``calibration:`` field)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import py_trees
import pytest
import yaml
from py_trees.common import Status

from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.preflight import CalibrationLoaded
from earthcut.behaviours.sensor_poses import posed_scans
from earthcut.executive.mission import load_mission
from earthcut.executive.mission.schema import Calibration
from earthcut.model.calibration.extrinsics import Extrinsics, load_extrinsics
from earthcut.model.messages import LidarScan
from earthcut.model.yamlfile import ConfigError
from task_world import KinematicBackend, SoilLevel

ROOT = Path(__file__).resolve().parents[1]
CALIBRATED = ROOT / "missions" / "calibration" / "calibration_files" / "quick_sim.yaml"
QUICK = ROOT / "missions" / "quick.yaml"


def tick(machine, calibration: Calibration | None, realtime: bool = False) -> CalibrationLoaded:
    py_trees.blackboard.Blackboard.clear()
    backend = KinematicBackend(machine, SoilLevel(0.0), machine.mid_stroke())
    backend.realtime = realtime  # type: ignore[misc]
    context = MissionContext(machine=machine)
    context.bind(backend, {})
    if calibration is not None:
        py_trees.blackboard.Blackboard.set(keys.CALIBRATION, calibration)
    leaf = CalibrationLoaded(context=context)
    leaf.tick_once()
    return leaf


def stored(key: str):
    return py_trees.blackboard.Blackboard.storage.get(key)


def same(a: Extrinsics, b: Extrinsics) -> bool:
    """The same links, mounts (bit for bit) and offset."""
    return (dict(a.links) == dict(b.links) and a.boom_angle_offset == b.boom_angle_offset
            and set(a.mounts) == set(b.mounts)
            and all(np.array_equal(a.mounts[k].rotation, b.mounts[k].rotation)
                    and np.array_equal(a.mounts[k].translation, b.mounts[k].translation) for k in a.mounts))


def test_no_file_and_nominal_allowed_writes_the_nominal_extrinsics(machine):
    for calibration in (None, Calibration(), Calibration(allow_nominal=True)):
        leaf = tick(machine, calibration, realtime=calibration is not None and calibration.allow_nominal is True)
        assert leaf.status == Status.SUCCESS, leaf.feedback_message
        assert stored(keys.CALIBRATION_SOURCE) == "nominal"
        extrinsics = stored(keys.EXTRINSICS)
        assert extrinsics.nominal and same(extrinsics, Extrinsics.from_machine(machine))


def test_no_file_and_nominal_not_allowed_fails(machine):
    for calibration, realtime in ((Calibration(allow_nominal=False), False), (Calibration(), True)):
        leaf = tick(machine, calibration, realtime)
        assert leaf.status == Status.FAILURE and "NO_CALIBRATION" in leaf.feedback_message
        assert stored(keys.EXTRINSICS) is None


@pytest.mark.parametrize("text, message", [
    (None, "cannot read it"),
    ("a: [1, 2\n", "not YAML"),
    ("- 1\n", "expected a mapping"),
    (yaml.safe_dump({"cabin_lidar": {"xyz": [0, 0, 1], "rpy": [0, 0, 0]},
                     "boom_lidar": {"xyz": [0, 0, 1], "rpy": [0, 0, 0]}}), "no extrinsics for stereo_camera"),
    (yaml.safe_dump({name: {"xyz": [0, 0], "rpy": [0, 0, 0]}
                     for name in ("cabin_lidar", "boom_lidar", "stereo_camera")}),
     "cabin_lidar.xyz: expected 3 finite"),
])
def test_an_unusable_file_fails_saying_why(machine, tmp_path, text, message):
    path = tmp_path / "cal.yaml"
    if text is not None:
        path.write_text(text)
    leaf = tick(machine, Calibration(file=str(path)))
    assert leaf.status == Status.FAILURE
    assert "BAD_CALIBRATION" in leaf.feedback_message and message in leaf.feedback_message
    assert stored(keys.EXTRINSICS) is None


def test_a_file_of_another_machine_fails(machine, tmp_path):
    doc = yaml.safe_load(CALIBRATED.read_text())
    doc["machine"]["name"] = "a 5 t mini excavator"
    path = tmp_path / "other.yaml"
    path.write_text(yaml.safe_dump(doc))
    leaf = tick(machine, Calibration(file=str(path)))
    assert leaf.status == Status.FAILURE and "calibrated on machine 'a 5 t mini excavator'" in leaf.feedback_message


@pytest.mark.parametrize("simple", [False, True])
def test_a_good_file_puts_its_extrinsics_on_the_blackboard(machine, tmp_path, simple):
    path = CALIBRATED
    if simple:
        path = tmp_path / "simple.yaml"
        path.write_text(yaml.safe_dump({name: {"xyz": [0.1, 0.0, 1.0], "rpy": [0.0, 0.0, 5.0]}
                                        for name in ("cabin_lidar", "boom_lidar", "stereo_camera")}))
    leaf = tick(machine, Calibration(file=str(path), allow_nominal=False), realtime=True)
    assert leaf.status == Status.SUCCESS, leaf.feedback_message
    assert stored(keys.CALIBRATION_SOURCE) == str(path)
    assert same(stored(keys.EXTRINSICS), load_extrinsics(path, machine))
    assert "applied" in leaf.feedback_message


def test_the_leaves_repose_scans_from_the_blackboards_extrinsics(machine):
    """UpdateLandscape's ``posed_scans``: the backend's pose kept with nominal extrinsics, composed from the
    calibration otherwise."""
    leaf = tick(machine, Calibration(file=str(CALIBRATED)))
    q = machine.mid_stroke(0.2)
    scan = LidarScan("boom_lidar", 0.0, np.zeros((1, 3)), machine.sensor_transform("boom_lidar", q), q)
    leaf.read = lambda port: stored(keys.EXTRINSICS)  # type: ignore[method-assign]
    (posed,) = posed_scans(leaf, [scan])
    expected = load_extrinsics(CALIBRATED, machine).sensor_pose(machine, "boom_lidar", q)
    np.testing.assert_array_equal(posed.pose.translation, expected.translation)
    assert np.linalg.norm(posed.pose.translation - scan.pose.translation) > 0.01
    leaf.read = lambda port: Extrinsics.from_machine(machine)  # type: ignore[method-assign]
    assert posed_scans(leaf, [scan])[0] is scan


def test_the_validator_locates_a_missing_or_unusable_calibration_file(tmp_path):
    text = QUICK.read_text().replace("backend: {kind: sim}", "calibration: {file: cal.yaml}\n\nbackend: {kind: sim}")
    line = text.splitlines().index("calibration: {file: cal.yaml}") + 1
    mission = tmp_path / "m.yaml"
    mission.write_text(text)
    with pytest.raises(ConfigError) as missing:
        load_mission(mission)
    (message,) = missing.value.messages
    assert (message.file, message.line, message.path) == (str(mission), line, ("calibration", "file"))
    assert "calibration file not found" in message.message
    (tmp_path / "cal.yaml").write_text("cabin_lidar: {xyz: [0, 0, 0], rpy: [0, 0, 0]}\n")
    with pytest.raises(ConfigError) as unusable:
        load_mission(mission)
    (message,) = unusable.value.messages
    assert message.line == line and "no extrinsics for boom_lidar, stereo_camera" in message.message
    shutil.copy(CALIBRATED, tmp_path / "cal.yaml")
    loaded = load_mission(mission)
    assert math.isclose(load_extrinsics(tmp_path / "cal.yaml", loaded.machine).boom_angle_offset,
                        math.radians(0.3395), abs_tol=1e-6)
