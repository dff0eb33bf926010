"""Plane polygons for the region of interest: area, self-crossing, containment, sampling, distance."""

from __future__ import annotations

import numpy as np


def area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def segments_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return d1 * d2 < 0 and d3 * d4 < 0


def self_intersection(v: np.ndarray) -> tuple[int, int] | None:
    n = len(v)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbouring edges share a vertex
            if segments_cross(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]):
                return i, j
    return None


def contains(v: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Even-odd rule."""
    x, y = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), dtype=bool)
    n = len(v)
    for i in range(n):
        (x1, y1), (x2, y2) = v[i], v[(i + 1) % n]
        crosses = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (x < x_at)
    return inside


def grid_inside(v: np.ndarray, spacing: float) -> np.ndarray:
    (x0, y0), (x1, y1) = v.min(axis=0), v.max(axis=0)
    xs = np.arange(x0 + spacing / 2, x1, spacing)
    ys = np.arange(y0 + spacing / 2, y1, spacing)
    if not len(xs) or not len(ys):
        return np.zeros((0, 2))
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    return grid[contains(v, grid)]


def distances_to_polygon(points: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Per point ``(N, 2)``: 0 inside, else the distance to the nearest edge."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    ab = np.roll(v, -1, axis=0) - v  # (M, 2)
    rel = points[:, None, :] - v[None, :, :]  # (N, M, 2)
    t = np.clip(np.einsum("nmi,mi->nm", rel, ab) / np.maximum(np.einsum("mi,mi->m", ab, ab), 1e-12), 0.0, 1.0)
    gap = np.linalg.norm(rel - t[..., None] * ab[None], axis=-1).min(axis=1)
    return np.where(contains(v, points), 0.0, gap)


def distance_to_polygon(p: np.ndarray, v: np.ndarray) -> float:
    """0 inside, else the distance to the nearest edge."""
    return float(distances_to_polygon(np.asarray(p, dtype=float)[None, :], v)[0])
