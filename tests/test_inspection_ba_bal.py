"""BAL problems: reader and writer, located errors, the Schur LM on problems with known answers, `earthcut ba`."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from earthcut.bench.bundle_adjustment import BAL_FILE, scipy_bal
from earthcut.executive.cli import main
from earthcut.plugins.inspection.ba import BalFormatError, BalProblem, read_bal, solve_bal, write_bal
from earthcut.plugins.inspection.ba.bal import BalBlockProblem, bal_cost, project
from earthcut.plugins.inspection.ba.rotation import exp_so3, log_so3


def look_at(centre: np.ndarray) -> np.ndarray:
    """BAL rotation of a camera at ``centre`` looking at the origin (it looks along its -z)."""
    z = centre / np.linalg.norm(centre)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])  # rows: camera axes in the world


def make_problem(seed: int = 0, n_cameras: int = 8, n_points: int = 150, noise: float = 0.0,
                 per_point: tuple[int, int] = (3, 6)) -> tuple[BalProblem, BalProblem]:
    """A BAL problem with exact (or noisy) observations and a perturbed start; returns (truth, start)."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-1.0, 1.0, (n_points, 3))
    cameras = np.zeros((n_cameras, 9))
    for i in range(n_cameras):
        angle = 2 * np.pi * i / n_cameras
        centre = np.array([8 * np.cos(angle), 8 * np.sin(angle), rng.uniform(1.0, 3.0)])
        rot = look_at(centre)
        cameras[i, :3] = log_so3(rot)
        cameras[i, 3:6] = -rot @ centre
        cameras[i, 6:] = [rng.uniform(500, 800), rng.uniform(-0.2, 0.2), rng.uniform(-0.05, 0.05)]
    cam_idx, pt_idx = [], []
    for p in range(n_points):
        count = min(int(rng.integers(per_point[0], per_point[1] + 1)), n_cameras)
        seen = rng.choice(n_cameras, count, replace=False)
        cam_idx += sorted(seen.tolist())
        pt_idx += [p] * len(seen)
    cam_idx, pt_idx = np.array(cam_idx), np.array(pt_idx)
    uv = project(cameras, points, cam_idx, pt_idx) + noise * rng.standard_normal((len(cam_idx), 2))
    truth = BalProblem(cameras, points, cam_idx, pt_idx, uv)
    start_cams = cameras.copy()
    start_cams[:, :3] = log_so3(exp_so3(cameras[:, :3]) @ exp_so3(0.01 * rng.standard_normal((n_cameras, 3))))
    start_cams[:, 3:6] += 0.05 * rng.standard_normal((n_cameras, 3))
    start_cams[:, 6] *= 1 + 0.01 * rng.standard_normal(n_cameras)
    start = BalProblem(start_cams, points + 0.03 * rng.standard_normal(points.shape), cam_idx, pt_idx, uv)
    return truth, start


def similarity(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Umeyama: ``s, R, t`` minimising ``|s R src + t - dst|``."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    u, sig, vt = np.linalg.svd(b.T @ a)
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rot = u @ d @ vt
    scale = float(np.trace(np.diag(sig) @ d) / np.sum(a * a))
    return scale, rot, mu_d - scale * rot @ mu_s


def test_jacobians_match_finite_differences():
    _, start = make_problem(1, n_cameras=4, n_points=12)
    block = BalBlockProblem(start)
    lin = block.linearize(start.cameras, start.points)
    h = 1e-6
    for c in range(start.n_cameras):
        for k in range(9):
            step = h * max(1.0, abs(start.cameras[c, k]))
            plus, minus = start.cameras.copy(), start.cameras.copy()
            plus[c, k] += step
            minus[c, k] -= step
            numeric = (block.evaluate(plus, start.points)[0] - block.evaluate(minus, start.points)[0]) / (2 * step)
            rows = start.camera_index == c
            assert np.allclose(lin.jac_camera[rows, :, k], numeric[rows], rtol=1e-5, atol=1e-5), (c, k)
    for p in range(3):
        for k in range(3):
            plus, minus = start.points.copy(), start.points.copy()
            plus[p, k] += h
            minus[p, k] -= h
            numeric = (block.evaluate(start.cameras, plus)[0] - block.evaluate(start.cameras, minus)[0]) / (2 * h)
            rows = start.point_index == p
            assert np.allclose(lin.jac_point[rows, :, k], numeric[rows], rtol=1e-5, atol=1e-5)


def test_noise_free_problem_reaches_zero_cost_and_recovers_the_parameters():
    truth, start = make_problem(2)
    assert bal_cost(start) > 1e4
    # tolerances off: iterate to machine precision (k2 is weakly observed; loose rules stop near it)
    result = solve_bal(start, max_iterations=100, function_tolerance=0.0, parameter_tolerance=0.0)
    assert result.initial_cost == pytest.approx(bal_cost(start))
    assert result.final_cost < 1e-20 * result.initial_cost
    assert result.final_cost == pytest.approx(bal_cost(start, result.cameras, result.points))
    # intrinsics are gauge-free: recovered exactly
    assert np.allclose(result.cameras[:, 6:], truth.cameras[:, 6:], rtol=1e-9, atol=1e-10)
    # points and camera centres up to the similarity the problem cannot see
    scale, rot, shift = similarity(result.points, truth.points)
    assert np.allclose(scale * result.points @ rot.T + shift, truth.points, atol=1e-9)
    centre = lambda cams: -np.einsum("nji,nj->ni", exp_so3(cams[:, :3]), cams[:, 3:6])  # noqa: E731
    assert np.allclose(scale * centre(result.cameras) @ rot.T + shift, centre(truth.cameras), atol=1e-8)


def test_noisy_problem_reaches_the_optimum_scipy_finds():
    sigma = 0.5
    _, start = make_problem(3, n_cameras=6, n_points=120, noise=sigma)
    ours = solve_bal(start, max_iterations=100, function_tolerance=1e-10)
    reference = scipy_bal(start, ftol=1e-10)
    assert ours.final_cost <= reference["final_cost"] * (1 + 1e-6)
    # at the optimum the cost is about half the chi-square of the residual's degrees of freedom
    dof = 2 * len(start) - 9 * start.n_cameras - 3 * start.n_points + 7
    assert ours.final_cost == pytest.approx(0.5 * sigma**2 * dof, rel=0.15)


def test_writer_and_reader_round_trip(tmp_path):
    _, start = make_problem(4, n_cameras=3, n_points=10)
    path = tmp_path / "p.txt"
    write_bal(path, start)
    back = read_bal(path)
    for name in ("cameras", "points", "camera_index", "point_index", "observations"):
        assert np.array_equal(getattr(back, name), getattr(start, name)), name
    lines = path.read_text().splitlines()
    assert lines[0] == f"3 10 {len(start)}" and len(lines) == 1 + len(start) + 27 + 30


def test_reader_accepts_the_published_layout(tmp_path):
    path = tmp_path / "p.txt"
    path.write_text("1 2 2\n0 0     -3.326500e+02 2.620900e+02\n0 1     1.0 -2.0\n"
                    + "\n".join(f"{v:.16e}" for v in np.arange(15) * 0.1) + "\n")
    problem = read_bal(path)
    assert problem.n_cameras == 1 and problem.n_points == 2 and len(problem) == 2
    assert np.allclose(problem.observations[0], [-332.65, 262.09])
    assert np.allclose(problem.points[1], [1.2, 1.3, 1.4])


BAD_FILES = {
    "header": ("1 2\n", 1, "header"),
    "header_word": ("one 2 3\n", 1, "header"),
    "short_observation": ("1 1 2\n0 0 1.0 2.0\n0 0 1.0\n", 3, "observation"),
    "observation_number": ("1 1 2\n0 0 1.0 2.0\n0 0 1.0 x2\n" + "0\n" * 12, 3, "'x2' is not a number"),
    "camera_index": ("1 1 2\n0 0 1.0 2.0\n3 0 1.0 2.0\n" + "0\n" * 12, 3, "indices below 1 and 1"),
    "fractional_index": ("1 1 1\n0.5 0 1.0 2.0\n" + "0\n" * 12, 2, "indices"),
    "few_observations": ("1 1 3\n0 0 1.0 2.0\n", 2, "ends after 1 of 3"),
    "few_parameters": ("1 1 1\n0 0 1.0 2.0\n" + "0\n" * 11, 13, "expected 12 parameters"),
    "many_parameters": ("1 1 1\n0 0 1.0 2.0\n" + "0\n" * 13, 15, "found 13"),
    "parameter_number": ("1 1 1\n0 0 1.0 2.0\n" + "0\n" * 5 + "abc\n" + "0\n" * 6, 8, "'abc' is not a number"),
    "parameter_nan": ("1 1 1\n0 0 1.0 2.0\n" + "0\n" * 4 + "nan\n" + "0\n" * 7, 7, "not finite"),
    "observation_inf": ("1 1 2\n0 0 1.0 2.0\n0 0 inf 2.0\n" + "0\n" * 12, 3, "not finite"),
    "empty": ("", 1, "empty"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_malformed_files_name_the_line(tmp_path, name):
    text, line, words = BAD_FILES[name]
    path = tmp_path / f"{name}.txt"
    path.write_text(text)
    with pytest.raises(BalFormatError) as caught:
        read_bal(path)
    message = str(caught.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert words in message and "\n" not in message
    assert caught.value.line == line


def test_missing_file_is_a_format_error(tmp_path):
    with pytest.raises(BalFormatError, match="file not found"):
        read_bal(tmp_path / "nope.txt")


# ----------------------------------------------------------------------------- earthcut ba


def test_cli_ba_prints_the_figures(tmp_path, capsys):
    _, start = make_problem(5, n_cameras=5, n_points=60)
    path = tmp_path / "p.txt"
    write_bal(path, start)
    assert main(["ba", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"initial_cost", "final_cost", "iterations", "time_s"}
    assert out["final_cost"] < 1e-8 * out["initial_cost"] and out["iterations"] >= 1
    assert main(["ba", str(path)]) == 0
    text = capsys.readouterr().out
    for key in ("initial_cost", "final_cost", "iterations", "time_s"):
        assert any(line.startswith(key) for line in text.splitlines()), key


def test_cli_ba_reports_bad_files_in_one_line(tmp_path, capsys):
    missing = tmp_path / "missing.txt"
    assert main(["ba", str(missing)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.strip() == f"{missing}: file not found"
    bad = tmp_path / "bad.txt"
    bad.write_text("1 1 2\n0 0 1.0 2.0\n0 0 1.0 x2\n")
    assert main(["ba", str(bad), "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"{bad}:3: ") and "Traceback" not in err


@pytest.mark.slow
def test_the_shared_bal_problem():
    """Ladybug 49 cameras: scipy least_squares reaches 13,409 (13,392 with tight tolerances)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    problem = read_bal(BAL_FILE)
    assert (problem.n_cameras, problem.n_points, len(problem)) == (49, 7776, 31843)
    result = solve_bal(problem)
    assert result.initial_cost == pytest.approx(850912, rel=1e-5)
    assert result.final_cost <= 13_500
