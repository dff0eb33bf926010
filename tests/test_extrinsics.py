"""The extrinsics the consumers compose sensor poses from (model/calibration/extrinsics.py).

Known answers: a calibration file's own numbers, ``Machine.sensor_transform`` for the nominal mounts (bit for
bit), and a synthetic scan made from the true mounts and the true boom angle, re-posed from the measured one.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from earthcut.backends.sim.true_lidars import BOOM_ANGLE_BIAS_DEG, true_lidar_mounts
from earthcut.model.calibration.extrinsics import (SENSORS, Extrinsics, ExtrinsicsError, extrinsics_from_document,
                                                   load_extrinsics, repose_pair, repose_scan, sensor_pose)
from earthcut.model.frames import BasePose, Transform
from earthcut.model.messages import CameraIntrinsics, LidarScan, StereoPair

CALIBRATED = Path(__file__).resolve().parents[1] / "missions" / "calibration" / "calibration_files" / "quick_sim.yaml"
BASE = BasePose(x=1.5, y=-0.7, z=0.2, yaw=0.4, roll=0.01, pitch=-0.02)


def measured_and_true(machine, theta: np.ndarray, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Configurations of the true joint angles and of those read with the boom ``offset`` high."""
    kin = machine.kinematics
    return kin.cylinder_lengths(theta + np.array([0.0, offset, 0.0, 0.0])), kin.cylinder_lengths(theta)


def test_a_calibrate_file_gives_its_own_numbers(machine):
    doc = yaml.safe_load(CALIBRATED.read_text())
    extrinsics = load_extrinsics(CALIBRATED, machine)
    assert extrinsics.source == str(CALIBRATED) and not extrinsics.nominal
    assert extrinsics.boom_angle_offset == math.radians(doc["sensors_to_vehicle"]["boom_angle_offset_deg"])
    for name in SENSORS:
        entry = doc["sensors_to_vehicle"]["sensors"][name]
        assert extrinsics.links[name] == entry["link"] == machine.mount(name).link
        np.testing.assert_array_equal(extrinsics.mounts[name].rotation, np.array(entry["mount"]["R"]))
        np.testing.assert_array_equal(extrinsics.mounts[name].translation, np.array(entry["mount"]["t"]))


def test_a_simple_file_gives_its_xyz_and_rpy_in_degrees(machine, tmp_path):
    doc = {name: {"xyz": [0.1 * i, -0.2, 1.5], "rpy": [1.0, -2.0, 30.0 * i]} for i, name in enumerate(SENSORS)}
    path = tmp_path / "cal.yaml"
    path.write_text(yaml.safe_dump(doc))
    extrinsics = load_extrinsics(path, machine)
    assert extrinsics.boom_angle_offset == 0.0
    for name, entry in doc.items():
        expected = Transform.from_xyz_rpy(entry["xyz"], [math.radians(a) for a in entry["rpy"]])
        np.testing.assert_array_equal(extrinsics.mounts[name].rotation, expected.rotation)
        np.testing.assert_array_equal(extrinsics.mounts[name].translation, expected.translation)
        assert extrinsics.links[name] == machine.mount(name).link


def test_nominal_extrinsics_reproduce_the_machine_model_exactly(machine):
    nominal = Extrinsics.from_machine(machine)
    assert nominal.nominal and nominal.boom_angle_offset == 0.0
    rng = np.random.default_rng(0)
    theta = machine.kinematics.joint_angles(machine.mid_stroke()) + rng.normal(0.0, 0.1, (5, 4))
    q = machine.kinematics.cylinder_lengths(theta)
    for name in SENSORS:
        for base in (None, BASE):
            got, expected = sensor_pose(machine, nominal, name, q, base), machine.sensor_transform(name, q, base)
            np.testing.assert_array_equal(got.rotation, expected.rotation)
            np.testing.assert_array_equal(got.translation, expected.translation)


def test_the_offset_turns_the_boom_back_to_its_true_angle(machine):
    offset = math.radians(BOOM_ANGLE_BIAS_DEG)
    nominal = Extrinsics.from_machine(machine)
    shifted = Extrinsics(nominal.links, nominal.mounts, offset)
    theta = machine.kinematics.joint_angles(machine.mid_stroke(0.3))
    q_measured, q_true = measured_and_true(machine, theta, offset)
    for name in SENSORS:
        got = shifted.sensor_pose(machine, name, q_measured, BASE)
        expected = machine.sensor_transform(name, q_true, BASE)
        np.testing.assert_allclose(got.rotation, expected.rotation, atol=1e-9)
        np.testing.assert_allclose(got.translation, expected.translation, atol=1e-9)


def test_reposing_a_scan_with_the_true_extrinsics_puts_its_points_where_they_are(machine):
    """A synthetic scan of known site points from the true mounts at the true boom angle; the machine reads the
    boom angle high and poses it nominally: off by centimetres; re-posed with the true extrinsics: exact."""
    offset = math.radians(BOOM_ANGLE_BIAS_DEG)
    nominal = Extrinsics.from_machine(machine)
    true = Extrinsics(nominal.links, {**nominal.mounts, **true_lidar_mounts(machine)}, offset)
    theta = machine.kinematics.joint_angles(machine.mid_stroke(0.2))
    q_measured, q_true = measured_and_true(machine, theta, offset)
    rng = np.random.default_rng(1)
    site = np.column_stack([rng.uniform(4.0, 9.0, 500), rng.uniform(-3.0, 3.0, 500), rng.uniform(-0.5, 0.5, 500)])
    for name in ("cabin_lidar", "boom_lidar"):
        true_pose = machine.link_transforms(q_true, BASE)[true.links[name]] @ true.mounts[name]
        scan = LidarScan(name, 1.0, true_pose.inverse().apply(site), machine.sensor_transform(name, q_measured, BASE),
                         q_measured, BASE)
        nominal_error = np.linalg.norm(scan.points_site() - site, axis=1)
        assert nominal_error.min() > 0.02  # the mount errors: 4 cm and half a degree; the boom: 0.35 deg at 4 m
        np.testing.assert_allclose(repose_scan(scan, machine, true).points_site(), site, atol=1e-9)
        # the nominal extrinsics leave the backend's pose as it was, bit for bit
        again = repose_scan(scan, machine, nominal)
        np.testing.assert_array_equal(again.pose.translation, scan.pose.translation)
        np.testing.assert_array_equal(again.pose.rotation, scan.pose.rotation)


def test_reposing_a_pair_composes_its_prior_from_the_extrinsics(machine):
    offset = math.radians(BOOM_ANGLE_BIAS_DEG)
    nominal = Extrinsics.from_machine(machine)
    true = Extrinsics(nominal.links, nominal.mounts, offset)
    theta = machine.kinematics.joint_angles(machine.mid_stroke())
    q_measured, q_true = measured_and_true(machine, theta, offset)
    image = np.zeros((2, 2), np.uint8)
    pair = StereoPair(0.0, image, image, CameraIntrinsics(2, 2, 1.0, 1.0, 1.0, 1.0), 0.3,
                      machine.sensor_transform("stereo_camera", q_measured), q_measured)
    got = repose_pair(pair, machine, true).pose_prior
    np.testing.assert_allclose(got.translation, machine.sensor_transform("stereo_camera", q_true).translation,
                               atol=1e-9)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["sensors_to_vehicle"]["sensors"].pop("boom_lidar"), "names no boom_lidar"),
    (lambda d: d["sensors_to_vehicle"]["sensors"]["cabin_lidar"].update(link="boom"), "mounted on the boom"),
    (lambda d: d["sensors_to_vehicle"]["sensors"]["stereo_camera"]["mount"].update(t=[0.0, "x", 1.0]),
     "stereo_camera.mount.t"),
    (lambda d: d["machine"].update(name="another excavator"), "calibrated on machine 'another excavator'"),
    (lambda d: d.pop("sensors_to_vehicle"), "no sensors_to_vehicle section"),
])
def test_an_unusable_calibrate_file_says_why(machine, edit, message):
    doc = yaml.safe_load(CALIBRATED.read_text())
    edit(doc)
    with pytest.raises(ExtrinsicsError, match=message):
        extrinsics_from_document(doc, machine)


def test_unreadable_files_say_why(tmp_path):
    with pytest.raises(ExtrinsicsError, match="cannot read"):
        load_extrinsics(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(ExtrinsicsError, match="not YAML"):
        load_extrinsics(bad)
    bad.write_text("[1, 2]\n")
    with pytest.raises(ExtrinsicsError, match="expected a mapping"):
        load_extrinsics(bad)
    bad.write_text(yaml.safe_dump({"cabin_lidar": {"xyz": [0, 0, 0], "rpy": [0, 0, 0]}}))
    with pytest.raises(ExtrinsicsError, match="no extrinsics for boom_lidar, stereo_camera"):
        load_extrinsics(bad)


def test_the_offset_takes_the_boom_imus_zero_error_out_of_the_joint_state(machine):
    """The sim's boom IMU reads its pitch 0.35 deg high: the boom angle high, the stick's low by as much
    (backends/sim/backend.py). Corrected by the calibrated offset, the configuration is the true one, and the
    bucket's tip with it (4 cm off at this reach without)."""
    kin = machine.kinematics
    bias = math.radians(BOOM_ANGLE_BIAS_DEG)
    q_true = kin.ik_one(6.5, 0.3, math.radians(-120.0), 0.2)
    theta = kin.joint_angles(q_true)
    q_measured = kin.cylinder_lengths(theta + np.array([0.0, bias, -bias, 0.0]))
    nominal = Extrinsics.from_machine(machine)
    assert np.array_equal(nominal.corrected_q(machine, q_measured), q_measured)
    calibrated = Extrinsics(nominal.links, nominal.mounts, bias)
    corrected = calibrated.corrected_q(machine, q_measured)
    assert np.linalg.norm(kin.tip_position(q_measured) - kin.tip_position(q_true)) > 0.03
    assert np.allclose(corrected, q_true, atol=1e-9)
