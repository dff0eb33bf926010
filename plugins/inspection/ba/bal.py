"""BAL ("Bundle Adjustment in the Large") problems: read, write and solve them with the Schur LM.

Supporting the public BAL text format lets the hand-written solver be checked
against published problems and other solvers. Format: a header ``C P M``, ``M``
lines ``camera point x y``, then ``9 C`` camera parameters and ``3 P`` point
coordinates (one a line in the published files; any whitespace is accepted here).
Camera: Rodrigues rotation (3), translation (3), f, k1, k2;
``P = R X + t``, ``p = -P.xy / P.z``, ``pixel = f (1 + k1 |p|^2 + k2 |p|^4) p``.
Cost: half the sum of squared pixel residuals.
"""

from __future__ import annotations

import bz2
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .rotation import exp_so3, right_jacobian
from .schur import Linearization, LMOptions, SchurStructure, problem_cost, solve_lm

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class BalFormatError(ValueError):
    """A BAL file that cannot be read; ``str()`` is one located line ``file:line: message``."""

    def __init__(self, path: str | Path, line: int | None, message: str):
        self.path, self.line, self.message = str(path), line, message
        super().__init__(f"{self.path}:{line}: {message}" if line is not None else f"{self.path}: {message}")


@dataclass
class BalProblem:
    """Cameras ``(C, 9)``, points ``(P, 3)`` and ``M`` observations (camera, point, pixel ``(M, 2)``)."""

    cameras: FloatArray
    points: FloatArray
    camera_index: IntArray
    point_index: IntArray
    observations: FloatArray

    @property
    def n_cameras(self) -> int:
        return int(self.cameras.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    def __len__(self) -> int:
        return int(self.observations.shape[0])


@dataclass
class BalResult:
    """The solved cameras and points and the solver's figures."""

    cameras: FloatArray
    points: FloatArray
    initial_cost: float
    final_cost: float
    iterations: int
    time_s: float
    termination: str = ""


def _numbers(tokens: list[str], path: Path, line_of: Callable[[int], int], what: str) -> FloatArray:
    """Floats of ``tokens``; the first one that is not a number is reported with its line."""
    try:
        return np.array(tokens, dtype=float)
    except ValueError:
        for i, token in enumerate(tokens):
            try:
                float(token)
            except ValueError:
                raise BalFormatError(path, line_of(i), f"{what}: {token!r} is not a number") from None
        raise


def _token_lines(lines: list[str], first: int) -> list[int]:
    """The line number of every whitespace-separated token of ``lines`` (numbered from ``first``)."""
    out: list[int] = []
    for number, line in enumerate(lines, start=first):
        out += [number] * len(line.split())
    return out


def read_bal(path: str | Path) -> BalProblem:
    """Parse a BAL text file (``.bz2`` too); raises :class:`BalFormatError` naming the line of a mistake."""
    path = Path(path)
    try:
        if path.suffix == ".bz2":
            text = bz2.decompress(path.read_bytes()).decode()
        else:
            text = path.read_text()
    except FileNotFoundError:
        raise BalFormatError(path, None, "file not found") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise BalFormatError(path, None, f"cannot read: {exc}") from None
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise BalFormatError(path, 1, "empty file; expected a header 'cameras points observations'")
    header = lines[0].split()
    if len(header) != 3 or not all(h.isdigit() for h in header):
        raise BalFormatError(path, 1, f"expected a header of three counts 'cameras points observations', "
                                      f"got {lines[0].strip()!r}")
    n_cam, n_pt, n_obs = map(int, header)
    if len(lines) < 1 + n_obs:
        raise BalFormatError(path, len(lines), f"the file ends after {len(lines) - 1} of {n_obs} observation lines")
    obs_lines = lines[1:1 + n_obs]
    rows = [line.split() for line in obs_lines]
    widths = np.fromiter((len(r) for r in rows), dtype=np.int64, count=n_obs)
    if np.any(widths != 4):
        bad = int(np.argmax(widths != 4))
        raise BalFormatError(path, 2 + bad,
                             f"expected an observation 'camera point x y', got {obs_lines[bad].strip()!r}")
    flat = [t for r in rows for t in r]
    obs = _numbers(flat, path, lambda i: 2 + i // 4, "observation").reshape(n_obs, 4)
    index = obs[:, :2]
    limit = np.array([n_cam, n_pt])
    bad_rows = np.any((index != np.round(index)) | (index < 0) | (index >= limit), axis=1)
    if np.any(bad_rows):
        bad = int(np.argmax(bad_rows))
        raise BalFormatError(path, 2 + bad, f"camera and point must be indices below {n_cam} and {n_pt}, "
                                            f"got {obs_lines[bad].strip()!r}")
    if not np.all(np.isfinite(obs[:, 2:])):
        bad = int(np.argmax(~np.all(np.isfinite(obs[:, 2:]), axis=1)))
        raise BalFormatError(path, 2 + bad, f"observation {obs_lines[bad].strip()!r} is not finite")
    rest = lines[1 + n_obs:]
    tokens = " ".join(rest).split()
    expected = 9 * n_cam + 3 * n_pt
    if len(tokens) != expected:
        where = _token_lines(rest, 2 + n_obs)[expected] if len(tokens) > expected else len(lines)
        raise BalFormatError(path, where, f"expected {expected} parameters (9 per camera, 3 per point) after "
                                          f"the observations, found {len(tokens)}")
    params = _numbers(tokens, path, lambda i: _token_lines(rest, 2 + n_obs)[i], "parameter")
    if not np.all(np.isfinite(params)):
        bad = int(np.argmax(~np.isfinite(params)))
        raise BalFormatError(path, _token_lines(rest, 2 + n_obs)[bad], f"parameter {tokens[bad]!r} is not finite")
    return BalProblem(params[:9 * n_cam].reshape(n_cam, 9).copy(), params[9 * n_cam:].reshape(n_pt, 3).copy(),
                      index[:, 0].astype(np.int64), index[:, 1].astype(np.int64), obs[:, 2:].copy())


def write_bal(path: str | Path, problem: BalProblem) -> None:
    """Write ``problem`` in the BAL text layout (full precision, parameters one a line)."""
    lines = [f"{problem.n_cameras} {problem.n_points} {len(problem)}"]
    lines += [f"{c} {p} {x!r} {y!r}" for c, p, (x, y) in
              zip(problem.camera_index.tolist(), problem.point_index.tolist(), problem.observations.tolist())]
    lines += [repr(v) for v in np.concatenate([problem.cameras.ravel(), problem.points.ravel()]).tolist()]
    Path(path).write_text("\n".join(lines) + "\n")


def project(cameras: FloatArray, points: FloatArray, camera_index: IntArray, point_index: IntArray) -> FloatArray:
    """BAL pixel ``(M, 2)`` of point ``point_index[m]`` in camera ``camera_index[m]``."""
    rot = exp_so3(cameras[:, :3])
    pc = np.einsum("mij,mj->mi", rot[camera_index], points[point_index]) + cameras[camera_index, 3:6]
    p = -pc[:, :2] / pc[:, 2:3]
    r2 = np.einsum("mi,mi->m", p, p)
    cam = cameras[camera_index]
    return (cam[:, 6] * (1.0 + cam[:, 7] * r2 + cam[:, 8] * r2 * r2))[:, None] * p


class BalBlockProblem:
    """A BAL problem as a block problem for :func:`solve_lm` (camera blocks of 9, analytic Jacobians)."""

    def __init__(self, problem: BalProblem):
        self.cam, self.pt, self.uv = problem.camera_index, problem.point_index, problem.observations

    def evaluate(self, cameras: FloatArray, points: FloatArray) -> tuple[FloatArray, None]:
        return project(cameras, points, self.cam, self.pt) - self.uv, None

    def linearize(self, cameras: FloatArray, points: FloatArray) -> Linearization:
        rot = exp_so3(cameras[:, :3])
        rot_jr = rot @ right_jacobian(cameras[:, :3])
        cam = cameras[self.cam]
        r_obs = rot[self.cam]
        q = np.einsum("mij,mj->mi", r_obs, points[self.pt])  # R X
        pc = q + cam[:, 3:6]
        inv_z = 1.0 / pc[:, 2]
        p = -pc[:, :2] * inv_z[:, None]
        r2 = np.einsum("mi,mi->m", p, p)
        f, k1, k2 = cam[:, 6], cam[:, 7], cam[:, 8]
        d = 1.0 + k1 * r2 + k2 * r2 * r2
        dd = 2.0 * (k1 + 2.0 * k2 * r2)  # d(d)/dp = dd p
        # d pixel / d P = (-f / z) [d I + dd p p^T | (d + dd r2) p]
        g = -f * inv_z
        d_pix_pc = np.empty((len(f), 2, 3))
        d_pix_pc[:, :, :2] = (g * dd)[:, None, None] * p[:, :, None] * p[:, None, :]
        d_pix_pc[:, 0, 0] += g * d
        d_pix_pc[:, 1, 1] += g * d
        d_pix_pc[:, :, 2] = (g * (d + dd * r2))[:, None] * p
        jc = np.empty((len(f), 2, 9))
        # d(R X)/dw = -R [X]x Jr = -[R X]x R Jr, and a [q]x = (a x q)^T row by row
        jc[:, :, :3] = -np.cross(d_pix_pc, q[:, None, :]) @ rot_jr[self.cam]
        jc[:, :, 3:6] = d_pix_pc
        jc[:, :, 6] = d[:, None] * p
        jc[:, :, 7] = (f * r2)[:, None] * p
        jc[:, :, 8] = (f * r2 * r2)[:, None] * p
        pixel = (f * d)[:, None] * p
        return Linearization(pixel - self.uv, jc, d_pix_pc @ r_obs)


def bal_cost(problem: BalProblem, cameras: FloatArray | None = None, points: FloatArray | None = None) -> float:
    """Half the sum of squared residuals at the given (default: the problem's own) parameters."""
    cameras = problem.cameras if cameras is None else cameras
    points = problem.points if points is None else points
    return problem_cost(BalBlockProblem(problem).evaluate(cameras, points)[0], None, None)


def solve_bal(problem: BalProblem, *, max_iterations: int = 50, function_tolerance: float = 1e-6,
              gradient_tolerance: float = 1e-10, parameter_tolerance: float = 1e-8) -> BalResult:
    """Bundle-adjust a BAL problem (all cameras and points free) with the Schur-complement LM."""
    start = time.perf_counter()
    structure = SchurStructure(problem.camera_index, problem.point_index, problem.n_cameras, problem.n_points)
    options = LMOptions(max_iterations=max_iterations, function_tolerance=function_tolerance,
                        gradient_tolerance=gradient_tolerance, parameter_tolerance=parameter_tolerance)
    out = solve_lm(BalBlockProblem(problem), structure, problem.cameras, problem.points, options)
    return BalResult(out.cameras, out.points, out.initial_cost, out.final_cost, out.iterations,
                     time.perf_counter() - start, out.termination)


__all__ = ["BalBlockProblem", "BalFormatError", "BalProblem", "BalResult", "bal_cost", "project", "read_bal",
           "solve_bal", "write_bal"]
