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


# ----------------------------------------------------------------------------- the machine file's calibration


def machine_with_calibration(tmp_path: Path, reference: str | None, mission_calibration: str = "") -> Path:
    """A mission in ``tmp/missions`` on a copy of hx300 in ``tmp/machines`` whose ``calibration:`` is ``reference``
    (the calibrate file copied to ``tmp/machines/cal/quick_sim.yaml``); the mission's own ``calibration:`` line
    if given."""
    machines, missions = tmp_path / "machines", tmp_path / "missions"
    (machines / "cal").mkdir(parents=True, exist_ok=True)
    missions.mkdir(exist_ok=True)
    shutil.copy(CALIBRATED, machines / "cal" / "quick_sim.yaml")
    text = (ROOT / "missions" / "machines" / "hx300.yaml").read_text()
    if reference is not None:
        text += f"\ncalibration: {reference}   # this machine's calibration\n"
    (machines / "m.yaml").write_text(text)
    mission = QUICK.read_text().replace("machine: hx300", "machine: ../machines/m.yaml")
    if mission_calibration:
        mission = mission.replace("backend: {kind: sim}", f"{mission_calibration}\n\nbackend: {{kind: sim}}")
    (missions / "m.yaml").write_text(mission)
    return missions / "m.yaml"


def test_a_machine_files_calibration_is_used_when_the_mission_names_none(machine, tmp_path):
    from earthcut.executive.mission.runtime import calibration_settings

    loaded = load_mission(machine_with_calibration(tmp_path, "cal/quick_sim.yaml"))
    expected = tmp_path / "machines" / "cal" / "quick_sim.yaml"  # relative to the machine file, not the mission
    assert loaded.spec.calibration.file is None
    settings = calibration_settings(loaded)
    assert Path(settings.file).resolve() == expected
    leaf = tick(loaded.machine, settings)
    assert leaf.status == Status.SUCCESS and stored(keys.CALIBRATION_SOURCE) == settings.file
    extrinsics = stored(keys.EXTRINSICS)
    assert same(extrinsics, load_extrinsics(CALIBRATED, machine)) and not extrinsics.nominal
    assert extrinsics.stereo is not None
    # without the reference: nominal, as before
    plain = load_mission(machine_with_calibration(tmp_path / "plain", None))
    assert calibration_settings(plain).file is None


def test_the_missions_own_calibration_wins_over_the_machine_files(machine, tmp_path):
    from earthcut.executive.mission.runtime import calibration_settings

    own = tmp_path / "missions" / "own.yaml"
    own.parent.mkdir(parents=True)
    own.write_text(yaml.safe_dump({name: {"xyz": [0.1, 0.0, 1.0], "rpy": [0.0, 0.0, 5.0]}
                                   for name in ("cabin_lidar", "boom_lidar", "stereo_camera")}))
    # the machine file's reference is broken: not looked at when the mission names its own
    path = machine_with_calibration(tmp_path, "cal/missing.yaml", "calibration: {file: own.yaml}")
    loaded = load_mission(path)
    assert Path(calibration_settings(loaded).file).resolve() == own
    leaf = tick(loaded.machine, calibration_settings(loaded))
    assert leaf.status == Status.SUCCESS and same(stored(keys.EXTRINSICS), load_extrinsics(own, machine))


def test_the_validator_locates_a_bad_machine_file_calibration_in_the_machine_file(tmp_path):
    path = machine_with_calibration(tmp_path, "cal/missing.yaml")
    machine_file = tmp_path / "machines" / "m.yaml"
    line = machine_file.read_text().splitlines().index("calibration: cal/missing.yaml   # this machine's calibration")
    with pytest.raises(ConfigError) as missing:
        load_mission(path)
    (message,) = missing.value.messages
    assert (Path(message.file).resolve(), message.line, message.path) == (machine_file, line + 1, ("calibration",))
    assert "calibration file not found" in message.message and "machines/cal/missing.yaml" in message.message
    other = yaml.safe_load(CALIBRATED.read_text())
    other["machine"]["name"] = "a 5 t mini excavator"
    (tmp_path / "machines" / "cal" / "other.yaml").write_text(yaml.safe_dump(other))
    machine_file.write_text(machine_file.read_text().replace("cal/missing.yaml", "cal/other.yaml"))
    with pytest.raises(ConfigError) as foreign:
        load_mission(path)
    (message,) = foreign.value.messages
    assert Path(message.file).resolve() == machine_file and message.line == line + 1
    assert "calibrated on machine 'a 5 t mini excavator'" in message.message


def test_an_inline_machines_calibration_is_relative_to_the_mission_and_located_there(machine, tmp_path):
    from earthcut.executive.mission.runtime import calibration_settings

    spec = yaml.safe_load((ROOT / "missions" / "machines" / "hx300.yaml").read_text())
    spec["calibration"] = "cal.yaml"
    doc = yaml.safe_load(QUICK.read_text())
    doc["machine"] = spec
    mission = tmp_path / "inline.yaml"
    mission.write_text(yaml.safe_dump(doc, sort_keys=False))
    with pytest.raises(ConfigError) as missing:
        load_mission(mission)
    (message,) = missing.value.messages
    assert message.file == str(mission) and message.path == ("machine", "calibration")
    assert "calibration file not found" in message.message
    shutil.copy(CALIBRATED, tmp_path / "cal.yaml")
    assert Path(calibration_settings(load_mission(mission)).file).resolve() == tmp_path / "cal.yaml"
