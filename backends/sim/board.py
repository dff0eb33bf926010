"""A checkerboard held in the simulated camera's view: ray-plane intersection and anti-aliased squares.

The camera's ray caster (:mod:`.camera`) draws the ground at 4 px ray spacing; a
checkerboard's edges must be exact to a small fraction of a pixel for a corner detector
to reach sub-pixel accuracy, so the board is drawn on its own, at full resolution: every
pixel of the board's bounding box casts a ray through the lens (distortion included) to
the board's plane and takes the colour at its board coordinates; a pixel whose footprint
crosses an edge is split into ``SUPERSAMPLE`` x ``SUPERSAMPLE`` samples and takes their
mean (box-filtered coverage, 64 levels). Rays that meet the ground or the machine first keep what the
camera showed there. Thickness is ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.lens import Lens
from earthcut.model.frames import Transform

FloatArray = NDArray[np.float64]

SUPERSAMPLE = 8  # samples per edge pixel along each axis (64 levels of coverage)
WHITE = 205.0  # grey level of the white squares and border in full light
BLACK = 28.0
AMBIENT = 0.55  # a board is matt: lit from the sky as much as from the sun
SUN = np.array([0.35, -0.25, 0.90]) / np.linalg.norm([0.35, -0.25, 0.90])
OUTLINE_SAMPLES = 64  # points along each edge of the outline when finding its bounding box (lines curve)


@dataclass(frozen=True)
class PlacedBoard:
    """A checkerboard at ``pose`` (board frame -> site)."""

    spec: BoardSpec
    pose: Transform

    def corners(self) -> FloatArray:
        """The inner corners in the site frame ``(rows * cols, 3)``."""
        return self.pose.apply(self.spec.object_points())

    def outline_points(self, samples: int = OUTLINE_SAMPLES) -> FloatArray:
        """Points along the outer edge in the site frame ``(4 * samples, 3)``."""
        corners = self.spec.outline()
        s = np.linspace(0.0, 1.0, samples, endpoint=False)[:, None]
        edges = [a + s * (b - a) for a, b in zip(corners, np.roll(corners, -1, axis=0))]
        return self.pose.apply(np.concatenate(edges))


def pixel_box(board: PlacedBoard, lens: Lens, camera: Transform, pad: int = 2) -> tuple[int, int, int, int] | None:
    """The pixel rectangle (u0, u1, v0, v1), end exclusive, that holds the board's image; None if none is seen."""
    local = camera.inverse().apply(board.outline_points())
    if np.all(local[:, 2] <= 1e-3):
        return None
    if np.any(local[:, 2] <= 1e-3):  # part of it behind the camera: search the whole image
        return (0, lens.width, 0, lens.height)
    uv = lens.project(local)
    u0, v0 = np.floor(uv.min(axis=0)).astype(int) - pad
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + pad + 1
    u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, lens.width), min(v1, lens.height)
    return None if u0 >= u1 or v0 >= v1 else (int(u0), int(u1), int(v0), int(v1))


def _board_coordinates(rays: FloatArray, to_board: Transform) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Where rays (optical frame, z = 1) meet the board's plane: board x, y and the depth (optical z)."""
    r, t = np.asarray(to_board.rotation), np.asarray(to_board.translation)
    normal = r[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (normal @ t) / (rays @ normal)
        hit = rays * depth[..., None] - t  # board point relative to its origin, in the optical frame
    return hit @ r[:, 0], hit @ r[:, 1], depth


def _paint(spec: BoardSpec, bx: FloatArray, by: FloatArray) -> tuple[NDArray[np.bool_], FloatArray]:
    """Whether board coordinates fall on the board, and the grey level there (before lighting)."""
    x0, x1, y0, y1 = spec.extent()
    on = (bx >= x0) & (bx < x1) & (by >= y0) & (by < y1)
    a, b = np.floor(bx / spec.square), np.floor(by / spec.square)
    black = (a >= -1) & (a < spec.cols) & (b >= -1) & (b < spec.rows) & ((a + b) % 2 == 0)
    return on, np.where(black, BLACK, WHITE)


def _edge_distance(spec: BoardSpec, value: FloatArray, low: float, high: float) -> FloatArray:
    """Distance [m] along one board axis to the nearest line where the colour can change."""
    s = spec.square
    lines = np.abs(value - s * np.round(value / s))  # square edges (also beyond the pattern: harmless)
    return np.minimum(lines, np.minimum(np.abs(value - low), np.abs(value - high)))


def draw_board(image: NDArray[np.float32], nearest: NDArray[np.float32], board: PlacedBoard, lens: Lens,
               camera: Transform) -> None:
    """Draw ``board`` into ``image`` (float grey levels, in place) seen through ``lens`` from ``camera``
    (optical frame -> site); ``nearest`` is, per pixel, the depth (optical z) of what the image shows there.

    Each pixel is sampled at its centre; a pixel whose footprint on the board reaches an edge
    (a square's, the pattern's or the board's) is split into ``SUPERSAMPLE`` x ``SUPERSAMPLE``
    samples through the local affine map from pixel to board coordinates (exact to ~1e-4 px
    across one pixel), so only edge pixels cost more.
    """
    box = pixel_box(board, lens, camera)
    if box is None:
        return
    u0, u1, v0, v1 = box
    spec = board.spec
    to_board = camera.inverse() @ board.pose
    # pixel centres of the box and one more all round, for the central differences
    u, v = np.meshgrid(np.arange(u0 - 1, u1 + 1, dtype=float), np.arange(v0 - 1, v1 + 1, dtype=float))
    bx, by, depth = _board_coordinates(lens.rays(u, v), to_board)
    jxu, jxv = 0.5 * (bx[1:-1, 2:] - bx[1:-1, :-2]), 0.5 * (bx[2:, 1:-1] - bx[:-2, 1:-1])
    jyu, jyv = 0.5 * (by[1:-1, 2:] - by[1:-1, :-2]), 0.5 * (by[2:, 1:-1] - by[:-2, 1:-1])
    bx, by, depth = bx[1:-1, 1:-1], by[1:-1, 1:-1], depth[1:-1, 1:-1]
    front = np.isfinite(depth) & (depth > 0.0) & (depth < nearest[v0:v1, u0:u1])
    front &= np.isfinite(jxu + jxv + jyu + jyv)
    on, grey = _paint(spec, bx, by)
    x0, x1, y0, y1 = spec.extent()
    reach_x = 0.5 * (np.abs(jxu) + np.abs(jxv)) * 1.05  # half the footprint's extent along board x
    reach_y = 0.5 * (np.abs(jyu) + np.abs(jyv)) * 1.05
    with np.errstate(invalid="ignore"):
        mixed = front & ((_edge_distance(spec, bx, x0, x1) < reach_x)
                         | (_edge_distance(spec, by, y0, y1) < reach_y))
    coverage = np.where(front & on & ~mixed, 1.0, 0.0)
    painted = np.where(front & on & ~mixed, grey, 0.0)
    rows, cols = np.nonzero(mixed)
    if rows.size:
        n = SUPERSAMPLE
        du, dv = (g.ravel() for g in np.meshgrid((np.arange(n) + 0.5) / n - 0.5, (np.arange(n) + 0.5) / n - 0.5))
        sx = bx[rows, cols, None] + jxu[rows, cols, None] * du + jxv[rows, cols, None] * dv
        sy = by[rows, cols, None] + jyu[rows, cols, None] * du + jyv[rows, cols, None] * dv
        son, sgrey = _paint(spec, sx, sy)
        coverage[rows, cols] = son.mean(axis=1)
        painted[rows, cols] = np.where(son, sgrey, 0.0).mean(axis=1)
    light = AMBIENT + (1.0 - AMBIENT) * abs(float(np.asarray(board.pose.rotation)[:, 2] @ SUN))
    patch = image[v0:v1, u0:u1]
    patch[...] = patch * (1.0 - coverage) + light * painted
    seen = coverage > 0.0
    nearest[v0:v1, u0:u1] = np.where(seen, np.minimum(nearest[v0:v1, u0:u1], depth), nearest[v0:v1, u0:u1])


def ray_ranges(board: PlacedBoard, sensor: Transform, directions: FloatArray) -> FloatArray:
    """Ranges along rays from ``sensor`` (sensor frame -> site; unit ``directions`` ``(N, 3)`` in the sensor frame)
    to the board's plane where they meet it within its outline; inf elsewhere (either face counts)."""
    to_board = board.pose.inverse() @ sensor  # sensor frame -> board frame
    rotation, origin = np.asarray(to_board.rotation), np.asarray(to_board.translation)
    d = directions @ rotation.T  # ray directions in the board frame
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -origin[2] / d[:, 2]
    x, y = origin[0] + t * d[:, 0], origin[1] + t * d[:, 1]
    x0, x1, y0, y1 = board.spec.extent()
    hit = np.isfinite(t) & (t > 0.0) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    return np.where(hit, t, np.inf)


__all__ = ["PlacedBoard", "draw_board", "pixel_box", "ray_ranges"]
