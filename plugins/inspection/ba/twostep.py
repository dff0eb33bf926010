"""The paper's two-step bundle adjustment: poses with a sample of points, then every point alone.

Step 1 (:func:`.rig.adjust_poses`) jointly refines all pose corrections and a few
thousand well-observed points — enough to pin the poses at a fraction of a full
BA's cost. Step 2 (:func:`.points.refine_points`) holds those poses and refines
every point independently, vectorised.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform

from ..observations import Observations
from .points import refine_points
from .rig import BAResult, RigProblem, adjust_poses

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass
class TwoStepResult:
    """Poses from step 1, points from step 2, and the time of each step."""

    poses: list[Transform]
    points: FloatArray  # (P, 3)
    step1_s: float  # sampling and the pose solve
    step2_s: float
    step1: BAResult
    rms_px: FloatArray  # (P,) RMS reprojection error of each point over all its observations, NaN if < 2
    sample: IntArray  # the points step 1 used


def frames_seen(observations: Observations) -> IntArray:
    """Number of distinct stereo pairs that observe each point."""
    o = observations
    keys = np.unique(o.point * max(o.n_frames, 1) + o.frame)
    return np.bincount(keys // max(o.n_frames, 1), minlength=o.n_points)


def sample_points(observations: Observations, sample: int, rng: np.random.Generator) -> IntArray:
    """About ``sample`` well-observed points, spread over the frames, sorted.

    Candidates are points seen in at least two pairs (points seen in one pair only
    are used if those run out). Each frame in turn gets enough of its
    highest-ranked candidates (most pairs seen, random among ties) for about
    ``sample / n_frames`` chosen points in view; the rest is filled by rank.
    """
    o = observations
    seen = frames_seen(o)
    counts = o.counts()
    score = seen + rng.random(o.n_points)  # more pairs first, random among equals
    candidate = seen >= 2
    if int(candidate.sum()) < sample:
        candidate = counts >= 2
    pool = np.flatnonzero(candidate)
    if pool.size <= sample:
        return pool.astype(np.int64)
    chosen = np.zeros(o.n_points, dtype=bool)
    quota = math.ceil(sample / max(o.n_frames, 1))
    by_frame = np.unique(o.frame * o.n_points + o.point)  # sorted (frame, point) pairs
    frame_of, point_of = by_frame // o.n_points, by_frame % o.n_points
    bounds = np.searchsorted(frame_of, np.arange(o.n_frames + 1))
    for f in range(o.n_frames):  # a loop over frames (tens), not points
        pts = point_of[bounds[f]:bounds[f + 1]]
        need = quota - int(chosen[pts].sum())
        fresh = pts[candidate[pts] & ~chosen[pts]]
        if need > 0 and fresh.size:
            chosen[fresh[np.argsort(-score[fresh])[:need]]] = True
    picked = np.flatnonzero(chosen)
    if picked.size > sample:
        picked = picked[np.argsort(-score[picked])[:sample]]
    elif picked.size < sample:
        rest = pool[~chosen[pool]]
        picked = np.concatenate([picked, rest[np.argsort(-score[rest])[:sample - picked.size]]])
    return np.sort(picked).astype(np.int64)


def two_step_ba(problem: RigProblem, *, sample: int = 3000, rng: np.random.Generator | None = None,
                huber_px: float | None = 2.0, max_iterations: int = 30, point_iterations: int = 5) -> TwoStepResult:
    """Step 1 on ``sample`` points, then step 2 on every point with the step-1 poses."""
    rng = np.random.default_rng(0) if rng is None else rng
    start = time.perf_counter()
    chosen = sample_points(problem.observations, sample, rng)
    step1 = adjust_poses(problem, chosen, huber_px=huber_px, max_iterations=max_iterations)
    middle = time.perf_counter()
    points, rms = refine_points(problem.intrinsics, problem.baseline, step1.poses, problem.observations,
                                step1.points, huber_px=huber_px, iterations=point_iterations)
    end = time.perf_counter()
    return TwoStepResult(step1.poses, points, middle - start, end - middle, step1, rms, chosen)


__all__ = ["TwoStepResult", "frames_seen", "sample_points", "two_step_ba"]
