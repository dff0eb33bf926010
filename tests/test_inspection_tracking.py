"""Feature tracks through rendered inspection sweeps, scored against the scene's truth.

The truth of a track: the ray through the detection pixel with the keyframe's TRUE
pose meets the TRUE terrain (bisection here, independent of the tracker's own ray
marching) and that point is projected with the TRUE pose of the other view. The
tracker only ever sees the images and the perturbed pose priors (and a coarse prior
map: the true heights on a 10 cm grid, 4 cm too high, with 2 cm of noise).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from earthcut.backends.sim.inspection_scene import render_sweep
from earthcut.bench._tracking_truth import (feature_truth, observation_errors, project_true,
                                            true_track_points)
from earthcut.model.frames import Transform, rot_z
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.messages import CameraIntrinsics
from earthcut.plugins.inspection import tracking as T
from earthcut.plugins.inspection.klt import KltResult
from earthcut.plugins.inspection.observations import LEFT, RIGHT

PAIRS = 8


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def scene():
    return render_sweep("smooth_slope", pairs=PAIRS, seed=2)


@pytest.fixture(scope="module")
def prior(scene) -> HeightMap:
    grid = GridSpec.covering((1.0, 11.0), (-6.0, 6.0), 0.1)
    noise = np.random.default_rng(0).normal(0.0, 0.02, grid.shape)
    return HeightMap(grid, scene.true_grid(grid) + 0.04 + noise)


@pytest.fixture(scope="module")
def result(scene, prior) -> T.TrackResult:
    return T.track_sweep(scene.pairs, prior)


@pytest.fixture(scope="module")
def result_no_prior(scene) -> T.TrackResult:
    return T.track_sweep(scene.pairs, None)


@pytest.fixture(scope="module")
def staged(scene, prior):
    """The pipeline up to the corrected predictions, with every track's true position."""
    config = T.TrackingConfig()
    sweep = T.Sweep.build(scene.pairs, config)
    feats = T.detect_keyframes(sweep, config)
    stereo = T.refine(sweep, feats, T.stereo_tracks(sweep, feats, prior, config), config)
    verdict = T.judge(sweep, feats, stereo, config, ("klt", "residual", "forward_backward", "row"))
    T.attach_points(sweep, feats, stereo, verdict.kept, config, prior)
    raw = T.predict_tracks(sweep, feats, config)
    tracks, _ = T.correct_predictions(sweep, feats, raw, config)
    points = feature_truth(scene, feats)
    truth = project_true(scene, points[tracks.feature], tracks.frame, tracks.side)
    clean = T.refine(sweep, feats, tracks, config)
    return dict(config=config, sweep=sweep, feats=feats, raw=raw, tracks=tracks, truth=truth, clean=clean)


def errors_of(tracks: T.Tracks, truth: np.ndarray) -> np.ndarray:
    return np.linalg.norm(tracks.result.uv - truth, axis=1)


# ----------------------------------------------------------------------------- accuracy


def _assert_subpixel(scene, result):
    err, detection = observation_errors(scene, result)
    tracked = err[~detection]
    assert tracked.size > 5000
    assert np.median(tracked) < 0.1
    assert np.percentile(tracked, 95) < 0.5
    assert tracked.max() < 2.0


def test_tracks_are_subpixel_against_the_truth(scene, result):
    _assert_subpixel(scene, result)
    assert result.observations.n_points > 800
    assert result.stats["mean_track_length"] >= 3.0  # pairs per point
    frames = np.bincount(np.unique(result.observations.point * PAIRS + result.observations.frame) // PAIRS)
    assert np.all(frames >= 2)
    assert (frames >= 4).mean() > 0.5


def test_without_a_map_the_stereo_disparity_initialises(scene, result, result_no_prior):
    _assert_subpixel(scene, result_no_prior)
    assert result_no_prior.observations.n_points > 0.95 * result.observations.n_points


def test_left_right_matches_agree_with_the_true_disparity(scene, result):
    obs = result.observations
    key = obs.point * PAIRS + obs.frame
    left = {k: i for i, k in enumerate(key) if obs.side[i] == LEFT}
    pairs = np.array([(left[k], i) for i, k in enumerate(key) if obs.side[i] == RIGHT and k in left])
    li, ri = pairs[:, 0], pairs[:, 1]
    assert li.size > 0.6 * (obs.side == LEFT).sum()
    disparity = obs.uv[li, 0] - obs.uv[ri, 0]
    # the true disparity from the true projections of the same points
    true_disp = disparity + 0.0
    k = scene.pairs[0].intrinsics
    pts = true_track_points(scene, result)
    for j in range(PAIRS):
        m = obs.frame[li] == j
        pose = scene.true_poses[j]
        _, z = T.project(k, pose.rotation, pose.translation, pts[obs.point[li[m]]])
        true_disp[m] = k.fx * scene.pairs[0].baseline / z
    assert np.median(np.abs(disparity - true_disp)) < 0.1
    assert np.percentile(np.abs(disparity - true_disp), 95) < 0.5
    assert np.percentile(np.abs(obs.uv[li, 1] - obs.uv[ri, 1]), 99) < T.TrackingConfig().row_threshold


def test_points_are_triangulated_with_the_priors(scene, result):
    off = np.linalg.norm(result.points - true_track_points(scene, result), axis=1)
    assert np.all(np.isfinite(result.points))
    assert np.median(off) < 0.1  # the priors are ~0.5 deg off: centimetres at 4 m
    assert off.max() < 0.5


def test_observations_are_well_formed(result):
    obs = result.observations
    k = T.TrackingConfig()
    assert obs.n_frames == PAIRS and result.points.shape == (obs.n_points, 3)
    assert result.keyframe.shape == (obs.n_points,)
    key = (obs.point * PAIRS + obs.frame) * 2 + obs.side
    assert np.unique(key).size == len(obs)  # one observation per point, pair and camera
    assert np.all((obs.uv >= 0) & (obs.uv < [1280, 720]))
    assert set(np.unique(obs.side)) == {LEFT, RIGHT}
    det = (obs.side == LEFT) & (obs.frame == result.keyframe[obs.point])
    assert np.bincount(obs.point[det], minlength=obs.n_points).min() == 1  # each point has its detection
    stats = result.stats
    for name in ("features", "tracks", "kept", "points", "observations", "mean_track_length", "time_s",
                 *(f"rejected_{c}" for c in T.CHECKS), "time_track_s", "time_stereo_s", "time_pilot_s"):
        assert name in stats and np.isfinite(stats[name])
    assert stats["kept"] + sum(stats[f"rejected_{c}"] for c in T.CHECKS) == stats["tracks"]
    assert stats["points"] == obs.n_points and stats["observations"] == len(obs)
    assert 0 < stats["time_s"] < 30
    assert k.klt.window == 21 and k.fb_threshold == 0.5 and k.features.count == 400


def test_pilot_tracks_correct_the_pose_error(staged):
    raw, tracks, truth = staged["raw"], staged["tracks"], staged["truth"]
    before = np.linalg.norm(raw.init[:, :, 2] - truth, axis=1)
    after = np.linalg.norm(tracks.init[:, :, 2] - truth, axis=1)
    assert np.median(before) > 5.0  # the kinematic priors
    assert np.median(after) < 1.0 and np.percentile(after, 90) < 2.5
    assert np.all(tracks.levels == staged["config"].klt.levels)  # every group was corrected


# ----------------------------------------------------------------------------- rejection


def _judge(staged, tracks, checks=T.CHECKS):
    return T.judge(staged["sweep"], staged["feats"], tracks, staged["config"], checks)


def test_corrupted_predictions_are_rejected(staged):
    """Predictions thrown 15-30 px onto other texture: the tracks that end wrong are all removed."""
    sweep, feats, config, tracks, truth = (staged[k] for k in ("sweep", "feats", "config", "tracks", "truth"))
    rng = np.random.default_rng(7)
    bad = rng.random(len(tracks)) < 0.1
    angle, size = rng.uniform(0, 2 * np.pi, len(tracks)), rng.uniform(15, 30, len(tracks))
    init = tracks.init.copy()
    init[bad, :, 2] += (np.stack([np.cos(angle), np.sin(angle)], 1) * size[:, None])[bad]
    # a deeper pyramid than the default, so some do travel back (and some find the wrong place)
    deep = replace(config, klt=replace(config.klt, levels=3))
    refined = T.refine(sweep, feats, T.Tracks(tracks.feature, tracks.frame, tracks.side, init, None), deep)
    wrong = errors_of(refined, truth) > 1.0
    verdict = T.judge(sweep, feats, refined, deep)
    assert wrong.sum() > 0.8 * bad.sum()
    assert (wrong & verdict.kept).sum() <= 0.02 * wrong.sum()  # nearly all bad ones gone
    assert (~wrong & ~verdict.kept).sum() <= 0.02 * (~wrong).sum()  # few good ones lost
    counts = verdict.counts()
    assert counts["rejected_klt"] > 0.8 * wrong.sum()


def _with_result(tracks: T.Tracks, **changes) -> T.Tracks:
    out = T.Tracks(tracks.feature, tracks.frame, tracks.side, tracks.init, tracks.levels, tracks.result,
                   tracks.fb_error)
    fields = {f: getattr(tracks.result, f) for f in T._RESULT_FIELDS}
    fields.update({k: v for k, v in changes.items() if k in fields})
    out.result = KltResult(**fields)
    if "fb_error" in changes:
        out.fb_error = changes["fb_error"]
    return out


def test_klt_check_removes_what_did_not_converge(staged):
    clean, truth = staged["clean"], staged["truth"]
    r = clean.result
    assert (errors_of(clean, truth)[r.valid] < 1.0).all()
    assert not _judge(staged, clean, ("klt",)).kept[~r.valid].any()
    # the bug: trusting tracks that never converged
    stuck = _with_result(clean, converged=np.zeros(len(clean), bool))
    assert not _judge(staged, stuck, ("klt",)).kept.any()
    assert _judge(staged, stuck, ("residual", "epipolar")).kept.mean() > 0.9  # the others cannot tell


def test_residual_check_removes_patches_under_a_shadow_edge(staged):
    """Shadow edges through the patches (lighting the gain/bias cannot follow): converged, but biased."""
    sweep, feats, config, tracks, truth = (staged[k] for k in ("sweep", "feats", "config", "tracks", "truth"))
    frame = 3
    pyramids = list(sweep.pyramids)
    image = pyramids[2 * frame + LEFT][0]
    stripes = np.where((np.arange(image.shape[1]) // 60) % 2 == 1, 0.5, 1.0).astype(np.float32)
    pyramids[2 * frame + LEFT] = [(image * stripes[None, :]).astype(image.dtype)]
    shaded = T.Sweep(sweep.pairs, pyramids, sweep.intrinsics, sweep.baseline, sweep.poses)
    sel = np.flatnonzero((tracks.frame == frame) & (tracks.side == LEFT))
    refined = T.refine(shaded, feats, tracks.subset(sel), config)
    r = refined.result
    edge = 30.0 - np.abs((truth[sel, 0] + 0.5) % 60.0 - 30.0)  # px from the nearest shadow edge
    across, clear = (edge < 8) & r.valid, edge >= 14
    err = np.linalg.norm(r.uv - truth[sel], axis=1)
    assert across.sum() > 30 and np.median(err[across]) > 3 * np.median(err[clear])  # biased, yet "converged"
    residual = T.judge(shaded, feats, refined, config, ("residual",))
    assert residual.kept[across].mean() < 0.1
    assert residual.kept[clear].mean() > 0.95
    assert T.judge(shaded, feats, refined, config, ("klt",)).kept[across].all()  # the KLT alone keeps them


def test_forward_backward_check_removes_offset_results(staged):
    """A tracker that reports a position a pixel or two off (stopped early, dragged by an edge)."""
    sweep, feats, config, clean, truth = (staged[k] for k in ("sweep", "feats", "config", "clean", "truth"))
    rng = np.random.default_rng(3)
    good = np.flatnonzero(clean.result.valid)
    moved = rng.choice(good, 300, replace=False)
    warp = clean.result.warp.copy()
    angle = rng.uniform(0, 2 * np.pi, moved.size)
    warp[moved, :, 2] += np.stack([np.cos(angle), np.sin(angle)], 1) * rng.uniform(1.0, 2.0, (moved.size, 1))
    shifted = _with_result(clean, warp=warp)
    shifted.fb_error = T.forward_backward(sweep, feats, shifted, config)
    fb = _judge(staged, shifted, ("forward_backward",))
    assert fb.kept[moved].mean() < 0.05
    others = np.setdiff1d(good, moved)
    assert fb.kept[others].mean() > 0.98
    # without it most of them would pass the epipolar check (the error is partly along the line)
    assert _judge(staged, shifted, ("epipolar",)).kept[moved].mean() > 0.2


def test_epipolar_check_removes_swapped_features(staged):
    """Book-keeping swaps: each observation is a fine patch match, of the wrong point."""
    clean = staged["clean"]
    rng = np.random.default_rng(5)
    valid = clean.result.valid & (clean.frame != staged["feats"].frame[clean.feature]) & (clean.side == LEFT)
    group = staged["feats"].frame[clean.feature] * PAIRS + clean.frame
    swapped_rows = []
    warp = clean.result.warp.copy()
    for g in np.unique(group[valid]):
        rows = np.flatnonzero(valid & (group == g))
        if rows.size < 40:
            continue
        pick = rng.choice(rows, 8, replace=False)
        warp[pick] = warp[np.roll(pick, 1)]
        swapped_rows += list(pick)
    swapped_rows = np.array(swapped_rows)
    swapped = _with_result(clean, warp=warp)
    assert swapped_rows.size >= 40
    epi = _judge(staged, swapped, ("epipolar",))
    assert epi.kept[swapped_rows].mean() < 0.1
    others = np.setdiff1d(np.flatnonzero(valid), swapped_rows)
    assert epi.kept[others].mean() > 0.97
    assert _judge(staged, swapped, ("klt", "residual")).kept[swapped_rows].all()  # the tracker's flags are fine


def test_row_and_disparity_checks_remove_bad_stereo_matches(staged):
    """Right-image matches off the row (an unrectified pair) or along it (the wrong pebble on the row)."""
    clean = staged["clean"]
    right = np.flatnonzero(clean.result.valid & (clean.side == RIGHT))
    rng = np.random.default_rng(9)
    off_row, along = np.array_split(rng.choice(right, 400, replace=False), 2)
    warp = clean.result.warp.copy()
    warp[off_row, 1, 2] += rng.choice([-1, 1], off_row.size) * rng.uniform(1.0, 3.0, off_row.size)
    warp[along, 0, 2] += rng.choice([-1, 1], along.size) * rng.uniform(4.0, 8.0, along.size)
    bad = _with_result(clean, warp=warp)
    row = _judge(staged, bad, ("row",))
    disp = _judge(staged, bad, ("disparity",))
    assert row.kept[off_row].mean() < 0.1 and row.kept[along].mean() > 0.9
    assert disp.kept[along].mean() < 0.1
    untouched = np.setdiff1d(np.flatnonzero(clean.result.valid), np.concatenate([off_row, along]))
    assert row.kept[untouched].mean() > 0.95 and disp.kept[untouched].mean() > 0.95


def test_clean_tracks_lose_little_to_the_checks(staged):
    clean, truth = staged["clean"], staged["truth"]
    verdict = _judge(staged, clean)
    err = errors_of(clean, truth)
    assert verdict.kept.mean() > 0.9
    assert (err[verdict.kept] < 1.0).all()
    # what the checks removed was mostly what the KLT itself did not trust
    assert (verdict.reason == "klt").sum() >= 0.5 * (~verdict.kept).sum()


# ----------------------------------------------------------------------------- geometry


def test_ray_marching_meets_a_plane_and_a_slope():
    grid = GridSpec.covering((0.0, 10.0), (-5.0, 5.0), 0.1)
    xs, ys = grid.centres()
    heights = HeightMap(grid, 0.2 + 0.3 * np.clip(xs - 5.0, 0.0, None))  # level, then a 17 deg rise
    rng = np.random.default_rng(0)
    origin = np.array([3.0, 0.0, 4.0])
    dirs = np.column_stack([rng.uniform(-0.2, 0.8, 200), rng.uniform(-0.5, 0.5, 200), -np.ones(200)])
    hit = T.intersect_heightmap(heights, origin, dirs)
    assert np.isfinite(hit).all()
    np.testing.assert_allclose(hit[:, 2], heights.at(hit[:, :2]), atol=1e-5)
    t = (hit - origin) / dirs
    np.testing.assert_allclose(t[:, 0], t[:, 2], atol=1e-9)  # on the ray
    up = T.intersect_heightmap(heights, origin, np.array([[0.0, 0.0, 1.0], [10.0, 0.0, -1.0]]))
    assert np.isnan(up).all()  # away from the ground, or off the map


def test_plane_jacobian_matches_finite_differences():
    k = CameraIntrinsics(1280, 720, 900.0, 900.0, 639.5, 359.5)
    src = Transform(rot_z(0.0) @ np.diag([1.0, -1.0, -1.0]), np.array([4.0, -0.5, 4.0]))  # looking down
    dst = Transform(rot_z(np.radians(8.0)) @ src.rotation, np.array([4.1, 0.1, 3.95]))
    normal = np.array([-0.5, 0.1, 0.86])
    normal /= np.linalg.norm(normal)
    uv = np.array([[600.0, 300.0], [100.0, 650.0]])
    ray = T.pixel_rays(k, src.rotation, uv)
    point = src.translation + 4.0 * ray

    def through_plane(p):
        r = T.pixel_rays(k, src.rotation, p)
        lam = np.einsum("i,ni->n", normal, point - src.translation) / (r @ normal)
        return T.project(k, dst.rotation, dst.translation, src.translation + lam[:, None] * r)[0]

    def batch(pose):
        return Transform(np.repeat(pose.rotation[None], 2, 0), np.repeat(pose.translation[None], 2, 0))

    target, jac = T.plane_jacobian(k, batch(src), batch(dst), uv, point, np.repeat(normal[None], 2, 0))
    np.testing.assert_allclose(target, through_plane(uv), atol=1e-9)
    h = 1e-3
    for axis in (0, 1):
        e = np.zeros(2)
        e[axis] = h
        fd = (through_plane(uv + e) - through_plane(uv - e)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, axis], fd, atol=1e-6)


def test_rays_triangulate_their_point():
    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (20, 3)) + [5.0, 0.0, 0.0]
    origins = rng.uniform(-1, 1, (60, 3)) + [4.0, 0.0, 4.0]
    which = np.repeat(np.arange(20), 3)
    dirs = (points[which] - origins) * rng.uniform(0.5, 2.0, (60, 1))
    np.testing.assert_allclose(T.triangulate_rays(origins, dirs, which, 21)[:20], points, atol=1e-9)
    assert np.isnan(T.triangulate_rays(origins, dirs, which, 21)[20]).all()


def test_keyframes_spread_evenly():
    assert list(T.keyframes(12, 4)) == [0, 4, 7, 11]
    assert list(T.keyframes(8, 4)) == [0, 4, 7]
    assert list(T.keyframes(60, 4)) == list(np.round(np.linspace(0, 59, 16)).astype(int))
    assert list(T.keyframes(1, 4)) == [0]
