"""Bundle-adjustment benchmark: the hand-written Schur LM against scipy, and two-step vs full rig BA.

**BAL** (``shared/data/bal/problem-49-7776-pre.txt``, Ladybug: 49 cameras, 7776
points, 31843 observations; skipped, with no ``ba.bal_*`` figures, where the file is
absent): :func:`solve_bal` with its defaults and with scipy's tolerance
(``ftol=1e-4``), beside ``scipy.optimize.least_squares`` (trf, ``jac_sparsity``,
``x_scale='jac'``, ``ftol=1e-4``) run in the same process on one BLAS thread:
``ba.bal_initial_cost``, ``ba.bal_final_cost``, ``ba.bal_iterations``, ``ba.bal_s``
(median) and ``ba.bal_p99_s``, ``ba.bal_ftol1e-4_cost`` / ``_s``,
``ba.bal_scipy_final_cost`` / ``_s`` / ``_nfev``, ``ba.bal_speedup`` (scipy time /
ours) and ``ba.bal_cost_ratio`` (ours / scipy's; the goal: at most 1, several times
faster).

**Rig** (:func:`synthetic_sweep`: 40 pairs along a 60 deg arc, ~350 tracked points
per image, 0.5 px noise, priors off by 0.5 deg and 3 cm per axis): full BA and
two-step BA (step 1 on ``RIG_SAMPLE`` points) — times (``ba.rig_full_s``,
``ba.rig_twostep_s`` = ``step1_s`` + ``step2_s``), errors against the truth
(``*_rot_err_deg``, ``*_centre_err_m``, ``*_point_err_m`` medians, and the priors'
and initial points' for comparison), the two-step points' median distance from
the full BA's (``ba.rig_twostep_vs_full_m``), step 2's throughput
(``ba.rig_step2_obs_iter_per_s``), and the same sweep with 5 % of the observations
moved 20 px (``ba.rig_outliers_*``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import scipy.sparse
from scipy.optimize import least_squares

from earthcut.bench import timed
from earthcut.plugins.inspection.ba import full_ba, read_bal, solve_bal, two_step_ba
from earthcut.plugins.inspection.ba.bal import BalProblem, bal_cost, project
from earthcut.plugins.inspection.ba.synthetic import SyntheticSweep, synthetic_sweep

#: the public Ladybug problem (49 cameras, 7776 points, as published before optimisation, "Bundle Adjustment in
#: the Large", Agarwal et al., ECCV 2010), kept with the tests, bzip2-compressed as BAL distributes it
BAL_FILE = Path(__file__).resolve().parents[1] / "tests/data/problem-49-7776-pre.txt.bz2"
RIG_PAIRS = 40
RIG_SAMPLE = 1500
POINT_ITERATIONS = 5


def scipy_bal(problem: BalProblem, ftol: float = 1e-4, max_nfev: int | None = None) -> dict[str, float]:
    """``least_squares`` on a BAL problem as the scipy cookbook sets it up: final cost, evaluations, seconds."""
    n_cam, n_pt = problem.n_cameras, problem.n_points
    cam, pt, uv = problem.camera_index, problem.point_index, problem.observations

    def residuals(x: np.ndarray) -> np.ndarray:
        cameras, points = x[:9 * n_cam].reshape(n_cam, 9), x[9 * n_cam:].reshape(n_pt, 3)
        return (project(cameras, points, cam, pt) - uv).ravel()

    m = len(problem)
    rows = np.repeat(np.arange(2 * m), 12)
    cols = np.concatenate([(9 * cam[:, None] + np.arange(9)), (9 * n_cam + 3 * pt[:, None] + np.arange(3))], axis=1)
    cols = np.repeat(cols, 2, axis=0).ravel()
    sparsity = scipy.sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(2 * m, 9 * n_cam + 3 * n_pt))
    x0 = np.concatenate([problem.cameras.ravel(), problem.points.ravel()])
    start = time.perf_counter()
    out = least_squares(residuals, x0, jac_sparsity=sparsity, x_scale="jac", ftol=ftol, method="trf",
                        max_nfev=max_nfev)
    return {"final_cost": float(out.cost), "nfev": float(out.nfev), "time_s": time.perf_counter() - start}


def bal_figures(quick: bool = False, path: Path = BAL_FILE) -> dict[str, float]:
    """Our solver and scipy's on the shared BAL problem (empty where the file is absent)."""
    if not path.is_file():
        return {}
    problem = read_bal(path)
    results = []
    median, p99, _ = timed(lambda: results.append(solve_bal(problem)), repeats=1 if quick else 3,
                           warmup=0 if quick else 1)
    ours = results[-1]
    loose = []
    loose_ms, _, _ = timed(lambda: loose.append(solve_bal(problem, function_tolerance=1e-4)), repeats=1, warmup=0)
    reference = scipy_bal(problem)
    return {
        "ba.bal_initial_cost": bal_cost(problem),
        "ba.bal_final_cost": ours.final_cost,
        "ba.bal_iterations": float(ours.iterations),
        "ba.bal_s": median / 1e3,
        "ba.bal_p99_s": p99 / 1e3,
        "ba.bal_ftol1e-4_cost": loose[-1].final_cost,
        "ba.bal_ftol1e-4_s": loose_ms / 1e3,
        "ba.bal_scipy_final_cost": reference["final_cost"],
        "ba.bal_scipy_s": reference["time_s"],
        "ba.bal_scipy_nfev": reference["nfev"],
        "ba.bal_speedup": reference["time_s"] / (median / 1e3),
        "ba.bal_cost_ratio": ours.final_cost / reference["final_cost"],
    }


def _errors(prefix: str, sweep: SyntheticSweep, poses, points) -> dict[str, float]:
    rot, centre = sweep.pose_errors(poses)
    return {f"{prefix}_rot_err_deg": float(np.median(rot)), f"{prefix}_centre_err_m": float(np.median(centre)),
            f"{prefix}_point_err_m": float(np.nanmedian(sweep.point_errors(points)))}


def rig_figures(quick: bool = False) -> dict[str, float]:
    """Full vs two-step BA on a mission-shaped synthetic sweep, clean and with gross outliers."""
    sweep = synthetic_sweep(RIG_PAIRS, seed=0)
    problem = sweep.problem
    repeats = 1 if quick else 5
    full = []
    full_ms, full_p99, _ = timed(lambda: full.append(full_ba(problem)), repeats=repeats)
    two = []
    timed(lambda: two.append(two_step_ba(problem, sample=RIG_SAMPLE)), repeats=repeats)
    step1 = float(np.median([t.step1_s for t in two[1:]]))
    step2 = float(np.median([t.step2_s for t in two[1:]]))
    f, t = full[-1], two[-1]
    obs = problem.observations
    figures = {
        "ba.rig_pairs": float(obs.n_frames),
        "ba.rig_points": float(obs.n_points),
        "ba.rig_observations": float(len(obs)),
        "ba.rig_full_s": full_ms / 1e3,
        "ba.rig_full_p99_s": full_p99 / 1e3,
        "ba.rig_full_iterations": float(f.iterations),
        "ba.rig_twostep_s": step1 + step2,
        "ba.rig_twostep_step1_s": step1,
        "ba.rig_twostep_step2_s": step2,
        "ba.rig_twostep_sample": float(t.sample.size),
        "ba.rig_twostep_vs_full_m": float(np.nanmedian(np.linalg.norm(t.points - f.points, axis=1))),
        "ba.rig_step2_obs_iter_per_s": len(obs) * POINT_ITERATIONS / step2,
        "ba.rig_init_point_err_m": float(np.nanmedian(sweep.point_errors(problem.points))),
    }
    figures.update(_errors("ba.rig_prior", sweep, list(problem.priors), problem.points))
    del figures["ba.rig_prior_point_err_m"]
    figures.update(_errors("ba.rig_full", sweep, f.poses, f.points))
    figures.update(_errors("ba.rig_twostep", sweep, t.poses, t.points))
    spoiled = synthetic_sweep(RIG_PAIRS, seed=0, outlier_share=0.05, outlier_px=20.0)
    start = time.perf_counter()
    robust = full_ba(spoiled.problem)
    figures["ba.rig_outliers_full_s"] = time.perf_counter() - start
    figures.update(_errors("ba.rig_outliers_full", spoiled, robust.poses, robust.points))
    figures["ba.rig_outliers_flagged"] = float(np.mean(~robust.inlier[spoiled.outlier]))
    plain = full_ba(spoiled.problem, huber_px=None)
    figures["ba.rig_outliers_nohuber_point_err_m"] = float(np.nanmedian(spoiled.point_errors(plain.points)))
    return figures


def run(quick: bool = False) -> dict[str, float]:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    figures = bal_figures(quick)
    figures.update(rig_figures(quick))
    return figures
