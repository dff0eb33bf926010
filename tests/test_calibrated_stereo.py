"""The calibrated stereo camera in use: a calibrate file's lenses and right camera reach the inspection through the
leaves' pairs (behaviours/sensor_poses.py ``posed_pair``, model/calibration/rectify.py).

Known answers: the calibration file's own numbers; the simulator's true pair (backends/sim/raw_camera.py), whose
rectification must put a site point on one row of both images at the disparity its depth gives and at the raw
pixels the true lenses project it to; the inspection bench's true terrain, reconstructed from a raw sweep with the
data sheet's stereo (it fails) and with the calibrated one (as good as an ideal camera's).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from earthcut.backends.sim.inspection_scene import render_sweep
from earthcut.backends.sim.raw_camera import true_rig
from earthcut.behaviours.sensor_poses import posed_pair
from earthcut.bench.inspection import _plugin, score
from earthcut.model.calibration.extrinsics import Extrinsics, ExtrinsicsError, extrinsics_from_document, load_extrinsics
from earthcut.model.calibration.lens import StereoRig
from earthcut.model.calibration.rectify import Rectification, scaled_lens
from earthcut.model.frames import Transform
from earthcut.model.inspection_pose import camera_pose, inspection_configuration
from earthcut.model.messages import CameraIntrinsics, StereoPair
from earthcut.plugins.inspection.base import InspectionCapture

ROOT = Path(__file__).resolve().parents[1]
CALIBRATED = ROOT / "missions" / "calibration" / "calibration_files" / "quick_sim.yaml"


def test_a_calibrate_file_gives_its_lenses_and_right_camera(machine):
    doc = yaml.safe_load(CALIBRATED.read_text())["stereo_camera"]
    rig = load_extrinsics(CALIBRATED, machine).stereo
    assert rig is not None
    for side in ("left", "right"):
        lens, entry = getattr(rig, side), doc[side]
        assert (lens.width, lens.height, lens.fx, lens.fy, lens.cx, lens.cy) == tuple(
            entry[k] for k in ("width", "height", "fx", "fy", "cx", "cy"))
        assert lens.distortion == tuple(entry["distortion"])
    np.testing.assert_array_equal(rig.right_from_left.rotation, np.array(doc["right_from_left"]["R"]))
    np.testing.assert_array_equal(rig.right_from_left.translation, np.array(doc["right_from_left"]["T"]))
    # the calibration is near the simulator's truth: the right camera within a millimetre and 0.01 deg
    truth = true_rig(machine.spec.sensors.stereo_camera)
    assert np.linalg.norm(rig.right_from_left.translation - truth.right_from_left.translation) < 1e-3
    turn = rig.right_from_left.rotation @ truth.right_from_left.rotation.T
    assert np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1))) < 0.01


def test_nominal_and_simple_extrinsics_have_no_lenses(machine, tmp_path):
    assert Extrinsics.from_machine(machine).stereo is None
    simple = {name: {"xyz": [0.0, 0.0, 1.0], "rpy": [0.0, 0.0, 0.0]}
              for name in ("cabin_lidar", "boom_lidar", "stereo_camera")}
    assert extrinsics_from_document(simple, machine).stereo is None


@pytest.mark.parametrize("edit, message", [
    (lambda s: s["left"].pop("fx"), "stereo_camera.left.fx: expected"),
    (lambda s: s["right"].update(distortion=[0.1, 0.0]), "stereo_camera.right.distortion: expected 5"),
    (lambda s: s["right"].update(width=640), "different image sizes"),
    (lambda s: s["right_from_left"].update(T=[0.0, 0.0, 0.0]), "no baseline"),
    (lambda s: s["right_from_left"].update(R=[[1, 0, 0], [0, 1, 0], [0, 0, 2]]), "not a rotation"),
])
def test_an_unusable_stereo_section_says_why(machine, edit, message):
    doc = yaml.safe_load(CALIBRATED.read_text())
    edit(doc["stereo_camera"])
    with pytest.raises(ExtrinsicsError, match=message):
        extrinsics_from_document(doc, machine)


@pytest.mark.parametrize("size", [(1280, 720), (640, 360)])
def test_rectifying_the_true_pair_puts_a_point_on_one_row_where_the_true_lenses_see_it(machine, size):
    """For site points seen by both cameras: their rectified pixels (from the rectified pair's pose prior and
    intrinsics) share a row, differ by f B / z, and the maps take them to the raw pixels the true lenses project
    them to (scaled to ``size``)."""
    spec = machine.spec.sensors.stereo_camera
    width, height = size
    truth = true_rig(spec)
    rect = Rectification.of(truth, width, height)
    left_pose = camera_pose(machine, inspection_configuration(machine, 0.1, np.radians(30.0)))
    raw = StereoPair(0.0, np.zeros((height, width), np.uint8), np.zeros((height, width), np.uint8),
                     None, spec.baseline, left_pose, np.zeros(4))  # type: ignore[arg-type]
    pair = rect.pair(raw)
    k = pair.intrinsics
    rng = np.random.default_rng(3)
    local = np.column_stack([rng.uniform(-1.2, 1.2, 200), rng.uniform(-0.7, 0.7, 200), rng.uniform(3.5, 6.0, 200)])
    site = left_pose.apply(local)
    # the rectified cameras: the prior's frame, the right one baseline along its x
    in_rect = pair.pose_prior.inverse().apply(site)
    u = k.fx * in_rect[:, 0] / in_rect[:, 2] + k.cx
    v = k.fy * in_rect[:, 1] / in_rect[:, 2] + k.cy
    ur = u - k.fx * pair.baseline / in_rect[:, 2]
    inside = (u > 2) & (u < width - 3) & (v > 2) & (v < height - 3) & (ur > 2)
    assert inside.sum() > 100
    scaled = [scaled_lens(lens, width, height) for lens in (truth.left, truth.right)]
    raw_left = scaled[0].project(local)
    raw_right = scaled[1].project(truth.right_from_left.apply(local))
    for (mx, my), uu, expected in ((rect.maps[0], u, raw_left), (rect.maps[1], ur, raw_right)):
        at = bilinear(mx, uu[inside], v[inside]), bilinear(my, uu[inside], v[inside])
        error = np.hypot(at[0] - expected[inside, 0], at[1] - expected[inside, 1])
        assert np.max(error) < 0.02  # px: the maps are float32, sampled bilinearly here
    assert pair.baseline == pytest.approx(truth.baseline, abs=1e-9)
    assert k.fx == k.fy


def bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    a, b = u - u0, v - v0
    return ((1 - a) * (1 - b) * image[v0, u0] + a * (1 - b) * image[v0, u0 + 1]
            + (1 - a) * b * image[v0 + 1, u0] + a * b * image[v0 + 1, u0 + 1])


class _Leaf:
    """What ``posed_pair`` reads of a leaf: its extrinsics port and the machine."""

    def __init__(self, machine, extrinsics):
        self._extrinsics = extrinsics
        self.context = type("C", (), {"require_machine": staticmethod(lambda: machine)})()

    def read(self, port):
        return self._extrinsics


def test_the_leaves_pair_is_the_backends_with_nominal_extrinsics_and_rectified_with_a_calibrate_file(machine):
    spec = machine.spec.sensors.stereo_camera
    q = inspection_configuration(machine, -0.2, np.radians(30.0))
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (2, spec.height, spec.width), dtype=np.uint8)
    nominal_k = CameraIntrinsics(spec.width, spec.height, spec.focal_px, spec.focal_px, (spec.width - 1) / 2,
                                 (spec.height - 1) / 2)
    pair = StereoPair(1.0, images[0], images[1], nominal_k, spec.baseline, camera_pose(machine, q), q)
    nominal = posed_pair(_Leaf(machine, Extrinsics.from_machine(machine)), pair, q, None)
    assert nominal.left is pair.left and nominal.right is pair.right
    assert nominal.intrinsics is nominal_k and nominal.baseline == spec.baseline
    np.testing.assert_array_equal(nominal.pose_prior.rotation, camera_pose(machine, q).rotation)  # bit for bit
    np.testing.assert_array_equal(nominal.pose_prior.translation, camera_pose(machine, q).translation)
    assert posed_pair(_Leaf(machine, None), pair, q, None).intrinsics is nominal_k  # no CalibrationLoaded?

    calibrated = load_extrinsics(CALIBRATED, machine)
    posed = posed_pair(_Leaf(machine, calibrated), pair, q, None)
    rect = Rectification.of(calibrated.stereo, spec.width, spec.height)
    assert posed.intrinsics == rect.intrinsics and posed.baseline == rect.baseline
    assert posed.baseline == pytest.approx(np.linalg.norm(calibrated.stereo.right_from_left.translation), abs=1e-12)
    left_prior = calibrated.for_corrected_q().sensor_pose(machine, "stereo_camera", q)
    expected = left_prior @ rect.left_from_rectified
    np.testing.assert_allclose(posed.pose_prior.rotation, expected.rotation, atol=1e-15)
    np.testing.assert_array_equal(posed.left, rect.images(images[0], images[1])[0])
    assert not np.array_equal(posed.left, pair.left)


@pytest.fixture(scope="module")
def raw_sweep(machine):
    """The bench's smooth-slope sweep through the simulator's true pair (raw, labelled with the data sheet)."""
    return render_sweep("smooth_slope", pairs=12, seed=0, rig=true_rig(machine.spec.sensors.stereo_camera))


def reconstruct(machine, scene, pairs) -> dict[str, float]:
    return score(_plugin("mvs_two_step", machine), scene, InspectionCapture(tuple(pairs), scene.roi))


def test_a_raw_sweep_needs_the_calibrated_lenses_and_right_camera(machine, raw_sweep):
    """Against the bench's true terrain: the data sheet's stereo reconstructs nothing usable from the true pair;
    the calibrated lenses with the nominal right mount (0.35 deg off) neither; the whole calibration as well as the
    truth and an ideal camera do (1.9 mm median on this scene)."""
    spec = machine.spec.sensors.stereo_camera
    rig = load_extrinsics(CALIBRATED, machine).stereo
    nominal = reconstruct(machine, raw_sweep, raw_sweep.pairs)
    assert not nominal["coverage"] > 0.2
    nominal_right = StereoRig(rig.left, rig.right, Transform(np.eye(3), np.array([-spec.baseline, 0.0, 0.0])))
    lenses_only = reconstruct(machine, raw_sweep, [Rectification.of(nominal_right, spec.width, spec.height).pair(p)
                                                   for p in raw_sweep.pairs])
    assert not lenses_only["coverage"] > 0.2 or lenses_only["median_abs_m"] > 0.02
    calibrated = reconstruct(machine, raw_sweep, [Rectification.of(rig, spec.width, spec.height).pair(p)
                                                  for p in raw_sweep.pairs])
    assert calibrated["median_abs_m"] < 0.003 and calibrated["coverage"] > 0.98


def test_the_ideal_sweep_is_what_it_was(machine, raw_sweep):
    """Without a rig the bench renders as before: its pairs are not those of the raw sweep."""
    ideal = render_sweep("smooth_slope", pairs=2, seed=0)
    assert ideal.renderer.rig is None and raw_sweep.renderer.rig is not None
    assert ideal.pairs[0].intrinsics == raw_sweep.pairs[0].intrinsics  # both labelled with the data sheet
    assert not np.array_equal(ideal.pairs[0].left, raw_sweep.pairs[0].left)
    assert ideal.pairs[0].intrinsics.fx == machine.spec.sensors.stereo_camera.focal_px


def test_lenses_scale_to_another_image_size_of_the_same_shape_only(machine):
    lens = load_extrinsics(CALIBRATED, machine).stereo.left
    half = scaled_lens(lens, 640, 360)
    assert (half.fx, half.fy) == pytest.approx((lens.fx / 2, lens.fy / 2))
    assert (half.cx, half.cy) == pytest.approx(((lens.cx + 0.5) / 2 - 0.5, (lens.cy + 0.5) / 2 - 0.5))
    assert half.distortion == lens.distortion
    with pytest.raises(ValueError, match="another aspect ratio"):
        scaled_lens(lens, 640, 480)
