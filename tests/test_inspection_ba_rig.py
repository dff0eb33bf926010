"""Stereo-rig BA on synthetic sweeps shaped like the mission's: poses, points, two-step vs full, outliers.

Scene (``ba.synthetic``): a downward pair (f = 900 px, 1280 x 720, baseline 0.3 m)
4 m above undulating ground along a 60 deg arc of radius 4.5 m, ~350 tracked points
per image each seen in 2-8 consecutive pairs, 0.5 px noise, priors off by 0.5 deg
and 3 cm per axis. The priors' common error is only averaged down (sigma / sqrt(N)),
so absolute accuracy has that floor; relative poses are where BA shines.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from earthcut.model.frames import Transform
from earthcut.plugins.inspection.ba import (BAResult, adjust_poses, full_ba, refine_points, sample_points,
                                            triangulate_stereo, two_step_ba)
from earthcut.plugins.inspection.ba.camera import stack_poses
from earthcut.plugins.inspection.ba.rig import RigBlockProblem, reprojection_px
from earthcut.plugins.inspection.ba.rotation import log_so3
from earthcut.plugins.inspection.ba.synthetic import INTRINSICS, synthetic_sweep
from earthcut.plugins.inspection.ba.twostep import frames_seen
from earthcut.plugins.inspection.observations import Observations


@pytest.fixture(scope="module")
def sweep40():
    return synthetic_sweep(40, seed=0)


@pytest.fixture(scope="module")
def full40(sweep40) -> BAResult:
    return full_ba(sweep40.problem)


def relative_rotation_error_deg(poses: list[Transform], truth: list[Transform]) -> np.ndarray:
    """Error of each pair's rotation relative to the next one (free of the common, gauge-like error)."""
    rot, _ = stack_poses(poses)
    true_rot, _ = stack_poses(truth)
    rel = np.swapaxes(rot[:-1], 1, 2) @ rot[1:]
    true_rel = np.swapaxes(true_rot[:-1], 1, 2) @ true_rot[1:]
    return np.degrees(np.linalg.norm(log_so3(np.swapaxes(true_rel, 1, 2) @ rel), axis=1))


def test_the_sweep_looks_like_the_mission(sweep40):
    o = sweep40.problem.observations
    per_image = np.bincount(o.frame[o.side == 0], minlength=o.n_frames)
    assert o.n_frames == 40 and 300 <= np.median(per_image) <= 400
    seen = frames_seen(o)
    assert seen.min() >= 2 and 3.0 <= seen.mean() <= 6.0


def test_rig_jacobians_match_finite_differences():
    sweep = synthetic_sweep(4, seed=3, points_per_image=20)
    problem = sweep.problem
    block = RigBlockProblem(problem, problem.observations)
    rng = np.random.default_rng(0)
    deltas = np.concatenate([0.01 * rng.standard_normal((4, 3)), 0.02 * rng.standard_normal((4, 3))], axis=1)
    points = problem.points
    lin = block.linearize(deltas, points)
    assert np.allclose(lin.residuals, block.evaluate(deltas, points)[0])
    o = problem.observations
    h = 1e-7
    for c in range(4):
        for k in range(6):
            plus, minus = deltas.copy(), deltas.copy()
            plus[c, k] += h
            minus[c, k] -= h
            numeric = (block.evaluate(plus, points)[0] - block.evaluate(minus, points)[0]) / (2 * h)
            rows = o.frame == c
            assert np.allclose(lin.jac_camera[rows, :, k], numeric[rows], rtol=1e-5, atol=1e-4), (c, k)
    for p in range(3):
        for k in range(3):
            plus, minus = points.copy(), points.copy()
            plus[p, k] += h
            minus[p, k] -= h
            numeric = (block.evaluate(deltas, plus)[0] - block.evaluate(deltas, minus)[0]) / (2 * h)
            rows = o.point == p
            assert np.allclose(lin.jac_point[rows, :, k], numeric[rows], rtol=1e-5, atol=1e-4)
    assert np.allclose(lin.prior_residuals, deltas / np.array([problem.pose_sigma.rotation] * 3
                                                               + [problem.pose_sigma.translation] * 3))


def test_triangulation_is_exact_without_noise_and_falls_back_to_rays():
    sweep = synthetic_sweep(8, seed=1, pixel_noise=0.0)
    o = sweep.problem.observations
    points = triangulate_stereo(INTRINSICS, 0.3, sweep.true_poses, o)
    assert np.allclose(points, sweep.true_points, atol=1e-9)
    # drop every right observation of the first half of the points: they have no stereo pair any more
    half = o.n_points // 2
    mono = o.subset(~((o.side == 1) & (o.point < half)))
    rays = triangulate_stereo(INTRINSICS, 0.3, sweep.true_poses, mono)
    assert np.allclose(rays, sweep.true_points, atol=1e-6)
    # a point seen once has no position
    single = Observations(o.frame[:1], o.side[:1], o.point[:1] * 0, o.uv[:1], o.n_frames, 1)
    assert np.all(np.isnan(triangulate_stereo(INTRINSICS, 0.3, sweep.true_poses, single)))


def test_full_ba_recovers_poses_and_points(sweep40, full40):
    problem, result = sweep40.problem, full40
    prior_rot, prior_centre = sweep40.pose_errors(list(problem.priors))
    rot, centre = sweep40.pose_errors(result.poses)
    # absolute: well below the priors' error (0.5 deg, 3 cm per axis), near the floor of their common error
    # averaged over the pairs (0.5 deg sqrt(3 / 40) ~ 0.14 deg); seed 0 gives 0.08 deg and 4 mm
    assert np.median(rot) < 0.3 * np.median(prior_rot) and np.median(rot) < 0.25
    assert np.median(centre) < 0.4 * np.median(prior_centre) and np.median(centre) < 0.02
    # relative: consecutive pairs agree to about 0.02 deg (the priors: ~0.7 deg)
    assert np.median(relative_rotation_error_deg(result.poses, sweep40.true_poses)) < 0.03
    assert np.median(relative_rotation_error_deg(list(problem.priors), sweep40.true_poses)) > 0.5
    init_err = np.median(sweep40.point_errors(problem.points))
    err = sweep40.point_errors(result.points)
    assert np.median(err) < 0.025 and np.median(err) < 0.3 * init_err  # seed 0: 1.3 cm
    # at the optimum the cost is about half the chi-square of the degrees of freedom
    o = problem.observations
    dof = 2 * len(o) - 3 * o.n_points
    assert result.final_cost == pytest.approx(0.5 * dof, rel=0.05)
    assert result.final_cost < 0.02 * result.initial_cost
    assert result.residual_px.shape == (len(o),) and result.inlier.mean() > 0.999
    assert len(result.poses) == 40 and result.points.shape == (o.n_points, 3)


def test_adjust_poses_on_all_points_is_full_ba(sweep40, full40):
    again = adjust_poses(sweep40.problem, None)
    assert np.allclose(again.points, full40.points)
    assert again.final_cost == pytest.approx(full40.final_cost)


def test_step1_leaves_unsampled_points_at_their_input(sweep40):
    problem = sweep40.problem
    chosen = sample_points(problem.observations, 500, np.random.default_rng(1))
    result = adjust_poses(problem, chosen)
    others = np.setdiff1d(np.arange(problem.observations.n_points), chosen)
    assert np.array_equal(result.points[others], problem.points[others])
    assert not np.allclose(result.points[chosen], problem.points[chosen])
    rot, _ = sweep40.pose_errors(result.poses)
    prior_rot, _ = sweep40.pose_errors(list(problem.priors))
    assert np.median(rot) < 0.25 * np.median(prior_rot)


def test_two_step_matches_full_ba(sweep40, full40):
    result = two_step_ba(sweep40.problem, sample=1500, rng=np.random.default_rng(0))
    assert result.sample.size == 1500
    diff = np.linalg.norm(result.points - full40.points, axis=1)
    assert np.median(diff) < 1e-3
    assert np.median(sweep40.point_errors(result.points)) < 0.02
    rot, _ = sweep40.pose_errors(result.poses)
    assert np.median(rot) < 0.15
    assert result.step1_s > 0 and result.step2_s > 0 and result.step1.iterations >= 1
    assert np.nanmedian(result.rms_px) < 1.0  # 0.5 px per axis noise


def test_sample_points_prefers_well_observed_points_spread_over_frames(sweep40):
    o = sweep40.problem.observations
    chosen = sample_points(o, 400, np.random.default_rng(2))
    assert chosen.size == 400 and np.array_equal(chosen, np.unique(chosen))
    seen = frames_seen(o)
    assert seen[chosen].mean() > seen.mean() + 1.0
    in_view = np.bincount(o.frame[np.isin(o.point, chosen) & (o.side == 0)], minlength=o.n_frames)
    assert in_view.min() >= 5  # every pair keeps some sampled points
    again = sample_points(o, 400, np.random.default_rng(2))
    assert np.array_equal(chosen, again)
    assert sample_points(o, 10**6, np.random.default_rng(0)).size == o.n_points


def test_robust_loss_rejects_gross_outliers():
    """5 % of the observations moved 20 px: the Huber BA stays close to the outlier-free solution."""
    clean = synthetic_sweep(24, seed=4)
    spoiled = synthetic_sweep(24, seed=4, outlier_share=0.05, outlier_px=20.0)
    assert 0.04 < spoiled.outlier.mean() < 0.06
    reference = full_ba(clean.problem)
    robust = full_ba(spoiled.problem)
    plain = full_ba(spoiled.problem, huber_px=None)
    err_ref, err_robust, err_plain = (np.percentile(sweep.point_errors(result.points), [50, 90]) for sweep, result
                                      in ((clean, reference), (spoiled, robust), (spoiled, plain)))
    assert err_robust[0] < 1.2 * err_ref[0] + 1e-3  # median: 1.7 vs 1.6 cm
    assert err_robust[1] < 1.4 * err_ref[1]  # 90th percentile: 3.8 vs 3.1 cm
    assert err_plain[1] > 2.0 * err_robust[1]  # the loss is what holds it: 12 cm without
    assert np.median(np.linalg.norm(robust.points - reference.points, axis=1)) < 0.003
    rot, _ = spoiled.pose_errors(robust.poses)
    rot_ref, _ = clean.pose_errors(reference.poses)
    assert np.median(rot) < np.median(rot_ref) + 0.02
    # the inlier flags find the outliers
    assert np.mean(~robust.inlier[spoiled.outlier]) > 0.97
    assert np.mean(robust.inlier[~spoiled.outlier]) > 0.99
    # and so does the two-step scheme
    two = two_step_ba(spoiled.problem, sample=1000)
    assert np.median(spoiled.point_errors(two.points)) < 1.2 * err_ref[0] + 1e-3


def test_refine_points_reaches_the_per_point_optimum():
    """With the true poses, step 2 from noisy starts lands where a per-point scipy solve lands."""
    from scipy.optimize import least_squares

    sweep = synthetic_sweep(12, seed=5)
    problem = sweep.problem
    o = problem.observations
    rng = np.random.default_rng(0)
    start = sweep.true_points + 0.1 * rng.standard_normal(sweep.true_points.shape)
    points, rms = refine_points(INTRINSICS, 0.3, sweep.true_poses, o, start, huber_px=None, iterations=6)
    for p in rng.choice(o.n_points, 8, replace=False):
        sub, _ = o.of_points(np.array([p]))

        def residual(x, sub=sub):
            return (reprojection_vector(sweep.true_poses, sub, x[None, :])).ravel()

        ref = least_squares(residual, start[p], xtol=1e-14, ftol=1e-14, gtol=1e-14).x
        assert np.allclose(points[p], ref, atol=1e-7)
        assert rms[p] == pytest.approx(np.sqrt(np.mean(np.sum(residual(ref).reshape(-1, 2) ** 2, axis=1))),
                                       rel=1e-6)
    assert np.median(sweep.point_errors(points)) < 0.01  # the pixel-noise floor with true poses


def reprojection_vector(poses, observations, points):
    from earthcut.plugins.inspection.ba.camera import pixels, to_camera

    rot, centre = stack_poses(poses)
    o = observations
    return pixels(INTRINSICS, to_camera(rot, centre, o.frame, o.side, 0.3, points[o.point])) - o.uv


def test_refine_points_marks_points_with_too_few_observations():
    sweep = synthetic_sweep(6, seed=6)
    o = sweep.problem.observations
    keep = ~((o.point == 0) & ~((o.frame == o.frame[o.point == 0][0]) & (o.side == 0)))
    single = o.subset(keep)
    start = sweep.problem.points.copy()
    start[1] = np.nan
    points, rms = refine_points(INTRINSICS, 0.3, sweep.true_poses, single, start)
    assert np.isnan(rms[0]) and np.array_equal(points[0], start[0])
    assert np.isnan(rms[1]) and np.all(np.isnan(points[1]))
    assert np.all(np.isfinite(rms[2:]))
    residual = reprojection_px(INTRINSICS, 0.3, sweep.true_poses, single, points)
    assert np.nanmedian(residual) < 1.0


def _python_calls(fn) -> int:
    """Python-level function calls (and C calls) made while running ``fn`` — once it has run before, so that a
    module imported on first use (a lazy import, which depends on what ran earlier in the process) is not counted."""
    fn()
    count = 0

    def profiler(frame, event, arg):
        nonlocal count
        if event in ("call", "c_call"):
            count += 1

    sys.setprofile(profiler)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return count


def test_step2_is_vectorised_over_points():
    """The same number of Python calls for 10 and for 100 times as many points: no loop over points."""
    small = synthetic_sweep(12, seed=7, points_per_image=40)
    large = synthetic_sweep(12, seed=7, points_per_image=400)
    assert large.problem.observations.n_points > 8 * small.problem.observations.n_points

    def run(sweep):
        p = sweep.problem
        return lambda: refine_points(p.intrinsics, p.baseline, p.priors, p.observations, p.points)

    assert _python_calls(run(small)) == _python_calls(run(large))
