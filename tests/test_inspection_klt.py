"""The affine inverse-compositional KLT on synthetic warps of the sim's soil texture.

The images are exact: view 1 is the (slightly blurred) soil tile, view 2 the same
continuous image under a known affine warp about the image centre, both sampled
in float64 — so the true position of every feature in view 2 is known to 1e-12 px.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from earthcut.backends.sim import texture
from earthcut.plugins.inspection import klt
from earthcut.plugins.inspection.features import FeatureConfig, detect

H, W = 480, 640
CENTRE = np.array([W / 2.0, H / 2.0])


@pytest.fixture(scope="module")
def source() -> np.ndarray:
    """The soil tile twice side by side, blurred a little (a camera's point spread)."""
    tile = texture.soil_tile().astype(np.float64)
    return cv2.GaussianBlur(np.tile(tile, (1, 2)), (0, 0), 0.8)


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    return (img[y0, x0] * (1 - fx) * (1 - fy) + img[y0, x0 + 1] * fx * (1 - fy)
            + img[y0 + 1, x0] * (1 - fx) * fy + img[y0 + 1, x0 + 1] * fx * fy)


def view(source: np.ndarray, a: np.ndarray, t: np.ndarray, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """The image whose pixel ``a @ p + t`` shows what pixel ``p`` of the unwarped view shows."""
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    ai = np.linalg.inv(a)
    px = ai[0, 0] * (xx - t[0]) + ai[0, 1] * (yy - t[1])
    py = ai[1, 0] * (xx - t[0]) + ai[1, 1] * (yy - t[1])
    image = _bilinear(source, px + 300.0, py + 200.0)
    if noise:
        rng = np.random.default_rng(seed)
        image = np.clip(np.round(image + rng.normal(0.0, noise, image.shape)), 0, 255)
    return image


def warp_about_centre(rotation_deg: float, shear: float, scale: float, shift: tuple[float, float]):
    """Linear part and translation of a warp about the image centre."""
    th = np.radians(rotation_deg)
    a = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) @ np.array([[1.0, shear], [0.0, 1.0]]) * scale
    return a, CENTRE + np.asarray(shift) - a @ CENTRE


@pytest.fixture(scope="module")
def features(source):
    first = view(source, np.eye(2), np.zeros(2))
    found = detect(first.astype(np.uint8), FeatureConfig(count=200, border=60))
    assert len(found) > 100
    return first, found.xy


def run(first, xy, second, init, config=None) -> klt.KltResult:
    zeros = np.zeros(len(xy), int)
    return klt.track([klt.pyramid(first, 3)], klt.translation_warp(xy), zeros, [klt.pyramid(second, 3)], init,
                     zeros, config)


@pytest.mark.parametrize("rotation, shear, scale, shift", [
    (0.0, 0.0, 1.0, (0.37, -0.61)),  # sub-pixel shift only
    (10.0, 0.2, 1.0, (2.3, 1.1)),  # the shear of an oblique ground patch
    (20.0, 0.3, 1.05, (0.5, 0.5)),
])
def test_recovers_a_known_affine_warp(source, features, rotation, shear, scale, shift):
    first, xy = features
    a, t = warp_about_centre(rotation, shear, scale, shift)
    second = view(source, a, t)
    true = xy @ a.T + t
    rng = np.random.default_rng(1)
    init = klt.translation_warp(true + rng.uniform(-2, 2, xy.shape), a + rng.normal(0, 0.03, (len(xy), 2, 2)))
    result = run(first, xy, second, init)
    assert result.valid.mean() > 0.85
    err = np.linalg.norm(result.uv - true, axis=1)[result.valid]
    assert np.median(err) < 0.05
    assert np.percentile(err, 95) < 0.1
    assert np.median(np.abs(result.warp[result.valid, :, :2] - a).max(axis=(1, 2))) < 0.01


def test_sub_pixel_shifts_with_sensor_noise(source, features):
    first_clean, xy = features
    first = view(source, np.eye(2), np.zeros(2), noise=1.5, seed=1)
    rng = np.random.default_rng(2)
    for shift in rng.uniform(-3, 3, (4, 2)):
        second = view(source, np.eye(2), shift, noise=1.5, seed=3)
        init = klt.translation_warp(xy + shift + rng.uniform(-1.5, 1.5, xy.shape))
        result = run(first, xy, second, init)
        err = np.linalg.norm(result.uv - (xy + shift), axis=1)[result.valid]
        assert result.valid.mean() > 0.95
        assert np.median(err) < 0.05


def test_affine_beats_translation_only_on_a_sheared_view(source, features):
    """What a ground patch does between two swing angles: a translation-only LK is biased or lost."""
    first, xy = features
    a, t = warp_about_centre(15.0, 0.3, 1.0, (1.2, -0.7))
    second = view(source, a, t)
    true = xy @ a.T + t
    init = klt.translation_warp(true + np.random.default_rng(4).uniform(-3, 3, xy.shape))  # no affine guess
    affine = run(first, xy, second, init)
    shift_only = run(first, xy, second, init, klt.KltConfig(model="translation"))
    err_affine = np.linalg.norm(affine.uv - true, axis=1)
    err_shift = np.linalg.norm(shift_only.uv - true, axis=1)
    assert np.median(err_affine[affine.valid]) < 0.05 and affine.valid.mean() > 0.8
    assert np.median(err_shift) > 10 * np.median(err_affine)
    good_shift = shift_only.valid & (shift_only.residual < 0.5)
    assert good_shift.mean() < affine.valid.mean() - 0.3  # most of them look wrong too
    # cv2's pyramidal LK (translation only) has the same trouble
    pts, status, _ = cv2.calcOpticalFlowPyrLK(first.astype(np.uint8), second.astype(np.uint8),
                                              xy.astype(np.float32), init[:, :, 2].astype(np.float32).copy(),
                                              winSize=(21, 21), maxLevel=2, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    err_cv = np.linalg.norm(pts - true, axis=1)
    assert np.median(err_cv) > 10 * np.median(err_affine)


def test_gain_and_bias_are_fitted(source, features):
    first, xy = features
    a, t = warp_about_centre(5.0, 0.1, 1.0, (0.3, 0.2))
    second = np.clip(0.7 * view(source, a, t) + 25.0, 0, 255)  # another exposure
    true = xy @ a.T + t
    init = klt.translation_warp(true + 1.0, a)
    with_gain = run(first, xy, second, init)
    without = run(first, xy, second, init, klt.KltConfig(photometric=False))
    err = np.linalg.norm(with_gain.uv - true, axis=1)[with_gain.valid]
    assert with_gain.valid.mean() > 0.9 and np.median(err) < 0.05
    assert np.median(with_gain.residual) < 0.3
    assert np.median(without.residual[np.isfinite(without.residual)]) > 2 * np.median(with_gain.residual)


def test_coarse_to_fine_catches_large_displacements(source, features):
    first, xy = features
    a, t = warp_about_centre(3.0, 0.05, 1.0, (0.4, 0.3))
    second = view(source, a, t)
    true = xy @ a.T + t
    init = klt.translation_warp(true + np.array([6.0, -4.0]), a)  # 7.2 px off: ~2 px at level 2
    deep = run(first, xy, second, init, klt.KltConfig(levels=3))
    flat = run(first, xy, second, init, klt.KltConfig(levels=1))
    ok_deep = deep.valid & (np.linalg.norm(deep.uv - true, axis=1) < 0.1)
    ok_flat = flat.valid & (np.linalg.norm(flat.uv - true, axis=1) < 0.1)
    assert ok_deep.mean() > 0.95
    assert ok_flat.mean() < 0.5
    assert not (flat.valid & ~ok_flat).any()  # those it did not find are flagged, not reported as found


def test_batched_images_match_separate_calls(source, features):
    first, xy = features
    views = [warp_about_centre(r, s, 1.0, d) for r, s, d in ((4.0, 0.1, (1.0, 0.5)), (-6.0, 0.2, (-0.5, 2.0)))]
    seconds = [klt.pyramid(view(source, a, t), 3) for a, t in views]
    init = np.concatenate([klt.translation_warp(xy @ a.T + t + 0.5, a) for a, t in views])
    target = np.repeat([0, 1], len(xy))
    together = klt.track([klt.pyramid(first, 3)], klt.translation_warp(np.tile(xy, (2, 1))), np.zeros(2 * len(xy), int),
                         seconds, init, target)
    for i in (0, 1):
        alone = klt.track([klt.pyramid(first, 3)], klt.translation_warp(xy), np.zeros(len(xy), int), [seconds[i]],
                          init[target == i], np.zeros(len(xy), int))
        np.testing.assert_allclose(together.uv[target == i], alone.uv, atol=1e-9)
        np.testing.assert_array_equal(together.valid[target == i], alone.valid)


def test_shared_templates_and_fixed_point_pyramids_change_nothing(source, features):
    first, xy = features
    a, t = warp_about_centre(8.0, 0.15, 1.0, (0.7, -0.2))
    second = view(source, a, t, noise=1.5)
    shifts = np.random.default_rng(6).uniform(-2, 2, (3, len(xy), 2))
    init = np.concatenate([klt.translation_warp(xy @ a.T + t + d, a) for d in shifts])  # each feature 3 times
    tiled = np.tile(xy, (3, 1))
    zeros = np.zeros(len(tiled), int)
    args = ([klt.pyramid(first, 3)], klt.translation_warp(tiled), zeros, [klt.pyramid(second, 3)], init, zeros)
    alone = klt.track(*args)
    shared = klt.track(*args, template_key=np.tile(np.arange(len(xy)), 3))
    np.testing.assert_allclose(shared.uv, alone.uv, atol=1e-9)
    fixed = klt.track([klt.pyramid(first, 3, np.uint16)], args[1], zeros, [klt.pyramid(second, 3, np.uint16)], init,
                      zeros)
    both = alone.valid & fixed.valid
    assert both.mean() > 0.9
    assert np.median(np.linalg.norm(fixed.uv - alone.uv, axis=1)[both]) < 0.005
    empty = klt.track(*args[:4], init[:0], zeros[:0])
    assert len(empty) == 0
    with pytest.raises(ValueError):
        klt.track([klt.pyramid(first, 3, np.uint16)], *args[1:])


def test_flags_say_why_a_track_is_not_trusted(source, features):
    first, xy = features
    second = view(source, np.eye(2), np.array([0.5, 0.5]))
    n = len(xy)
    init = klt.translation_warp(xy + 0.5)
    init[0, :, 2] = [3.0, 100.0]  # the window hangs over the image edge
    init[1, :, :2] = np.diag([6.0, 6.0])  # a degenerate deformation
    init[2, :, 2] = xy[2] + [150.0, 90.0]  # somewhere else entirely: unrelated texture
    flat = np.full((H, W), 120.0)  # a template with no texture
    result = run(first, xy, second, init)
    assert not result.inside[0] and not result.valid[0]
    assert not result.det_ok[1] and not result.valid[1]
    assert not result.valid[2] and not result.converged[2]
    assert result.valid[3:].mean() > 0.95 and np.median(result.residual[3:]) < 0.3
    blank = klt.track([klt.pyramid(flat, 3)], klt.translation_warp(xy), np.zeros(n, int), [klt.pyramid(second, 3)],
                      init, np.zeros(n, int))
    assert not blank.textured[3:].any() and not blank.valid.any()


def test_warp_composition_round_trips():
    """Warps are template offsets -> target pixels; the relative affine undoes the template's own warp."""
    rng = np.random.default_rng(0)
    tw = klt.translation_warp(rng.uniform(0, 100, (5, 2)), np.eye(2) + rng.normal(0, 0.1, (5, 2, 2)))
    target = klt.translation_warp(rng.uniform(0, 100, (5, 2)), np.eye(2) + rng.normal(0, 0.1, (5, 2, 2)))
    rel = klt.relative_affine(tw, target)
    np.testing.assert_allclose(rel @ tw[:, :, :2], target[:, :, :2], atol=1e-12)
    assert klt.pyramid(np.zeros((720, 1280), np.uint8), 3)[2].shape == (180, 320)
