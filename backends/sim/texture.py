"""A sharp, high-frequency soil texture defined in site coordinates.

The texture is *solid*: its value is a function of the surface point ``(x, y, z)``,
so both cameras of the pair see the same pattern on the same point (stereo works),
the pattern stays put on untouched ground, and where soil is cut or deposited the
surface height changes and with it the pattern — cut faces show fresh features, as
real soil does. It is two lookups into one periodic tile of pebbles and grit, each
sheared by height and the second rotated and scaled, so no period is visible.

The tile is hard-edged pebbles at three scales over a mottled background and grit
(the reference notes: smooth noise gives FAST no corners, pebbles give thousands).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from earthcut.model.lazy import lazy_module

cv2 = lazy_module("cv2")  # imported on first use: a mission check never loads it (model/lazy.py)

TILE = 1024  # texels per side of the periodic tile (3 m at the default texel)
#: height shear of the two lookups (texture shift per metre of height change)
SHEAR_A = (0.45, -0.25)
SHEAR_B = (-0.35, 0.5)
ROTATION_B = math.radians(37.0)
SCALE_B = 1.37


def _draw_pebbles(tile: NDArray[np.float32], rng: np.random.Generator, spacing: int, density: float) -> None:
    """Paint one layer of hard-edged pebbles (jittered grid, one in ``density`` of the cells) into a periodic tile."""
    size = tile.shape[0]
    cells = size // spacing
    gy, gx = np.mgrid[0:cells, 0:cells]
    cx = ((gx + rng.uniform(0.15, 0.85, gx.shape)) * spacing).ravel()
    cy = ((gy + rng.uniform(0.15, 0.85, gy.shape)) * spacing).ravel()
    radius = (rng.uniform(0.30, 0.62, gx.shape) * spacing).ravel()
    bright = (0.15 + 0.8 * rng.uniform(0.0, 1.0, gx.shape)).astype(np.float32).ravel()
    chosen = rng.uniform(0.0, 1.0, cx.size) < density
    cx, cy, radius, bright = cx[chosen], cy[chosen], radius[chosen], bright[chosen]
    reach = int(np.ceil(0.62 * spacing)) + 1
    oy, ox = (a.ravel() for a in np.mgrid[-reach:reach + 1, -reach:reach + 1])
    chunk = max(1, 1_000_000 // oy.size)  # pebbles per pass: ~40 MB of temporaries
    for start in range(0, cx.size, chunk):
        sl = slice(start, start + chunk)
        px = np.floor(cx[sl])[:, None] + ox[None, :]
        py = np.floor(cy[sl])[:, None] + oy[None, :]
        d = np.hypot(px + 0.5 - cx[sl, None], py + 0.5 - cy[sl, None]) / radius[sl, None]
        inside = d < 1.0
        value = np.where(d > 0.8, 0.45, 1.0) * bright[sl, None]  # a dark rim: the pebble's shadowed edge
        iy = py.astype(np.intp)[inside] % size
        ix = px.astype(np.intp)[inside] % size
        tile[iy, ix] = value[inside]


@lru_cache(maxsize=2)
def soil_tile(seed: int = 7, size: int = TILE) -> NDArray[np.uint8]:
    """The periodic texture tile, grey levels (uint8: 2.5x faster to sample than float); deterministic per seed.

    Three layers of pebbles (about 7, 3 and 1.2 cm across at the default 3 mm texel)
    over a mottled background, each pebble hard-edged with a darker rim, plus grit.
    """
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((size, size)).astype(np.float32)
    pad = 24
    background = cv2.GaussianBlur(np.pad(noise, pad, mode="wrap"), (0, 0), 6.0)[pad:-pad, pad:-pad]
    tile = (0.45 + 0.12 * background / (background.std() + 1e-12)).astype(np.float32)
    for spacing, density in ((24, 0.9), (10, 0.45), (4, 0.2)):
        _draw_pebbles(tile, rng, spacing, density)
    tile = tile + 0.05 * rng.standard_normal((size, size)).astype(np.float32)  # grit
    return np.clip(tile * 255.0 + 0.5, 0.0, 255.0).astype(np.uint8)


def texture_coordinates(x: NDArray[np.float64], y: NDArray[np.float64], z: NDArray[np.float64],
                        texel: float) -> tuple[NDArray[np.float64], ...]:
    """Tile coordinates (in texels) of the two lookups for surface points.

    Not wrapped: subtract whole tiles (:func:`tile_offset`) to keep them small before
    going to float32, then :func:`wrap` them (``cv2.remap`` would wrap them too, slowly).
    """
    ua = (x + SHEAR_A[0] * z) / texel
    va = (y + SHEAR_A[1] * z) / texel
    c, s = math.cos(ROTATION_B), math.sin(ROTATION_B)
    ub = (c * x - s * y + SHEAR_B[0] * z) / (texel * SCALE_B)
    vb = (s * x + c * y + SHEAR_B[1] * z) / (texel * SCALE_B)
    return ua, va, ub, vb


def tile_offset(values: NDArray[np.float64]) -> float:
    """A whole number of tiles near the values' middle, to subtract before casting to float32."""
    finite = values[np.isfinite(values)]
    return float(np.floor(np.median(finite) / TILE) * TILE) if finite.size else 0.0


def wrap(coords: NDArray[np.float32]) -> NDArray[np.float32]:
    """Coordinates wrapped into [0, TILE) (in place; ``cv2.remap`` is 6x slower outside the tile)."""
    coords -= np.float32(TILE) * np.floor(coords * np.float32(1.0 / TILE))
    return coords


def lookup(ua: NDArray[np.float32], va: NDArray[np.float32], ub: NDArray[np.float32], vb: NDArray[np.float32],
           seed: int = 7) -> NDArray[np.float32]:
    """Texture value (0..255) for tile coordinates of the two lookups (bilinear, wrapped)."""
    tile = soil_tile(seed)
    a = cv2.remap(tile, ua, va, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    b = cv2.remap(tile, ub, vb, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return cv2.addWeighted(a, 0.7, b, 0.3, 0.0, dtype=cv2.CV_32F)
