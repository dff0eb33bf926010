"""Affine Lucas-Kanade tracking, inverse compositional, over an image pyramid, for all features at once.

A ground patch seen from two swing angles of the boom camera is rotated and sheared,
not just shifted, so each feature carries six warp parameters: target pixel
``A @ x + t`` for the template offset ``x`` (level-0 pixels from the template's
centre). The inverse-compositional form (Baker & Matthews 2004) keeps the steepest
descent images and Hessian of each template fixed, so one iteration is a patch
sample (``cv2.remap`` on one stacked map per target image), one batched product
``[SD, T]^T I`` and a 6x6 solve per feature; the same sums give the residual. An
optional gain/bias term fits ``a I + b`` to the template in closed form at every
iteration (exposure differs between frames on a real camera; it costs nothing here).

Loops run over pyramid levels, chunks of tracks, iterations and target images only;
tracks that converge, leave the image, degenerate or stay far off (``give_up``) drop
out of the active set. Tracks from many template images into many target images go
in one call (``template_index`` and ``target_index``), sorted by target image and
iterated ``chunk`` at a time so that an image and the chunk's arrays stay in cache;
tracks of one feature share its template (``template_key``).

``cv2.remap`` interpolates at 1/32 px: a pure shift converges to within ~0.015 px
of the truth, below the 0.05 px this tracker is held to. Pyramids are float32, or
uint16 holding grey x :data:`FIXED` (half the memory, as accurate).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.lazy import lazy_module

from .config import KltConfig  # re-exported: the settings live apart (config.py)

cv2 = lazy_module("cv2")  # imported on first use: a mission check never loads it (model/lazy.py)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]
Pyramid = list[NDArray]  # float32 levels, or uint16 ones holding grey x FIXED

REMAP_ROWS = 30000  # cv2.remap maps must have fewer than 32767 rows
FIXED = 64.0  # a uint16 pyramid holds grey levels times this


@dataclass(frozen=True)
class KltResult:
    """Per track: the warp found and why it can or cannot be trusted.

    ``warp`` maps template offsets (level-0 px) to target pixels; its last column
    is where the template's centre went. ``residual`` is the RMS photometric error
    after gain/bias at level 0 divided by the template's standard deviation (0 is a
    perfect match, ~1.4 unrelated texture; infinite for a track lost at a coarser
    level); ``rms`` the same in grey levels.
    """

    warp: FloatArray  # (N, 2, 3)
    residual: FloatArray  # (N,)
    rms: FloatArray  # (N,)
    converged: BoolArray  # the last step at level 0 was below epsilon
    inside: BoolArray  # the window stayed in the target image
    det_ok: BoolArray  # det(A) stayed within bounds
    textured: BoolArray  # the template constrains the warp
    iterations: NDArray[np.int64]  # over all levels

    @property
    def uv(self) -> FloatArray:
        """Target pixel of each template's centre."""
        return self.warp[:, :, 2]

    @property
    def valid(self) -> BoolArray:
        """Tracks that converged, stayed inside and did not degenerate (the residual is judged by the caller)."""
        return self.converged & self.inside & self.det_ok & self.textured

    def __len__(self) -> int:
        return int(self.residual.shape[0])


def pyramid(image: NDArray, levels: int, dtype: type = np.float32) -> Pyramid:
    """Gaussian pyramid (``cv2.pyrDown``): pixel ``x`` of level ``L`` is pixel ``x * 2**L`` of level 0.

    ``np.uint16`` stores grey levels times :data:`FIXED` (half the memory of float32,
    and ``cv2.remap`` keeps 1/64 grey of its interpolation); the tracker reads either.
    """
    if dtype == np.uint16:
        base = np.clip(np.asarray(image, dtype=np.float32) * FIXED + 0.5, 0, 65535).astype(np.uint16)
    else:
        base = np.ascontiguousarray(image, dtype=np.float32)
    out = [base]
    for _ in range(levels - 1):
        out.append(cv2.pyrDown(out[-1]))
    return out


def translation_warp(xy: FloatArray, affine: FloatArray | None = None) -> FloatArray:
    """Warps ``(N, 2, 3)`` centred on pixels ``xy`` with linear parts ``affine`` (identity by default)."""
    xy = np.asarray(xy, dtype=float)
    warp = np.zeros((xy.shape[0], 2, 3))
    warp[:, :, :2] = np.eye(2) if affine is None else affine
    warp[:, :, 2] = xy
    return warp


def _grid(radius: int) -> NDArray[np.float32]:
    """Offsets ``(P, 2)`` of a square window, row-major (y outer)."""
    o = np.arange(-radius, radius + 1, dtype=np.float32)
    gy, gx = np.meshgrid(o, o, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=-1)


def _coordinates(warp: FloatArray, radius: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Sample maps ``(n, P)`` x and y of the windows ``warp @ [x, y, 1]`` (one float32 matrix product)."""
    grid = _grid(radius)
    homogeneous = np.concatenate([grid, np.ones((grid.shape[0], 1), np.float32)], axis=1).T  # (3, P)
    rows = np.ascontiguousarray(np.swapaxes(warp.astype(np.float32), 0, 1)).reshape(-1, 3)  # x rows, then y rows
    maps = (rows @ homogeneous).reshape(2, warp.shape[0], -1)
    return maps[0], maps[1]


def _sample(images: Sequence[NDArray], index: IntArray, warp: FloatArray,
            radius: int) -> NDArray[np.float32]:
    """Bilinear samples ``(n, P)`` of window ``i`` in image ``index[i]``; ``index`` must be sorted."""
    map_x, map_y = _coordinates(warp, radius)
    out = np.empty(map_x.shape, images[0].dtype if len(images) else np.float32)
    bounds = np.flatnonzero(np.diff(index)) + 1
    starts = np.concatenate([[0], bounds]) if index.size else np.zeros(0, np.intp)
    ends = np.concatenate([bounds, [index.size]]) if index.size else np.zeros(0, np.intp)
    for start, end in zip(starts, ends):
        for lo in range(start, end, REMAP_ROWS):
            hi = min(lo + REMAP_ROWS, end)
            cv2.remap(images[index[lo]], map_x[lo:hi], map_y[lo:hi], cv2.INTER_LINEAR, dst=out[lo:hi],
                      borderMode=cv2.BORDER_REPLICATE)
    if out.dtype == np.uint16:
        return out.astype(np.float32) * np.float32(1.0 / FIXED)
    return out


def _sample_any(images: Sequence[NDArray], index: IntArray, warp: FloatArray,
                radius: int) -> NDArray[np.float32]:
    """:func:`_sample` for an unsorted ``index``."""
    order = np.argsort(index, kind="stable")
    out = np.empty((index.size, (2 * radius + 1) ** 2), np.float32)
    out[order] = _sample(images, index[order], warp[order], radius)
    return out


@dataclass
class _Template:
    """Per-track template data of one level: what the inverse-compositional iterations reuse.

    The template is kept mean-free (``T - mean``), so the photometric sums stay small
    and the closed-form residual does not cancel catastrophically in float32.
    """

    qt: NDArray[np.float32]  # (N, k + 1, P): steepest-descent images and the mean-free template
    hinv: FloatArray  # (N, k, k)
    sd1: FloatArray  # (N, k) SD^T 1
    sdt: FloatArray  # (N, k) SD^T T
    mean: FloatArray  # (N,) template mean
    stt: FloatArray  # (N,) sum of the mean-free template squared
    texture: FloatArray  # (N,) smallest eigenvalue of the structure tensor per pixel

    def take(self, rows: IntArray) -> "_Template":
        return _Template(*(getattr(self, f)[rows] for f in ("qt", "hinv", "sd1", "sdt", "mean", "stt", "texture")))


def _template(pyramids: Sequence[Pyramid], level: int, index: IntArray, warp: FloatArray, radius: int,
              columns: slice) -> _Template:
    """Sample the templates at one level (with a 1-px rim for central-difference gradients)."""
    local = _to_level(warp, level)
    side = 2 * radius + 3
    full = _sample_any([p[level] for p in pyramids], index, local, radius + 1).reshape(-1, side, side)
    n, pixels = full.shape[0], (side - 2) ** 2
    tx = (0.5 * (full[:, 1:-1, 2:] - full[:, 1:-1, :-2])).reshape(n, pixels)
    ty = (0.5 * (full[:, 2:, 1:-1] - full[:, :-2, 1:-1])).reshape(n, pixels)
    g = _grid(radius)
    xn, yn = g[:, 0] / radius, g[:, 1] / radius  # offsets in window radii: a well-scaled Hessian
    rows = [lambda: tx * xn, lambda: tx * yn, lambda: ty * xn, lambda: ty * yn, lambda: tx, lambda: ty][columns]
    k = len(rows)
    qt = np.empty((n, k + 1, pixels), np.float32)  # [SD rows, T - mean]
    for i, row in enumerate(rows):
        qt[:, i] = row()
    qt[:, k] = full[:, 1:-1, 1:-1].reshape(n, pixels)
    mean = qt[:, k].mean(axis=1, dtype=np.float64)
    qt[:, k] -= mean[:, None].astype(np.float32)
    gram = np.matmul(qt, np.swapaxes(qt, 1, 2)).astype(np.float64)  # (N, k+1, k+1): H, SD^T T, T^T T
    hessian = gram[:, :k, :k]
    scale_h = np.trace(hessian, axis1=1, axis2=2)[:, None, None] / k + 1e-9
    hinv = np.linalg.inv(hessian + 1e-9 * scale_h * np.eye(k))
    sxx, syy, sxy = hessian[:, -2, -2], hessian[:, -1, -1], hessian[:, -2, -1]  # the structure tensor
    texture = (0.5 * (sxx + syy) - np.sqrt(np.maximum(0.25 * (sxx - syy) ** 2 + sxy ** 2, 0.0))) / pixels
    return _Template(qt, hinv, qt[:, :k].sum(axis=2, dtype=np.float64), gram[:, :k, k].copy(), mean,
                     gram[:, k, k].copy(), texture)


def _distinct(key: IntArray | None) -> tuple[IntArray, IntArray] | None:
    """Rows of the distinct templates and each track's among them; ``None`` when most are distinct.

    Tracks of one feature into many images share their template (same ``key``): it is
    computed once and copied per chunk. Distinct templates (the backward tracks') are
    computed chunk by chunk instead, which keeps the memory to the chunk's.
    """
    if key is None:
        return None
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    if first.size > 0.5 * key.shape[0]:
        return None
    return first, inverse.ravel()


def _to_level(warp: FloatArray, level: int) -> FloatArray:
    """A level-0 warp as a warp of level-``level`` offsets to level-``level`` pixels."""
    local = np.array(warp, dtype=float)
    local[:, :, 2] *= 2.0 ** -level
    return local


def _photometric(i_sum: FloatArray, ii_sum: FloatArray, it_sum: FloatArray, mean: FloatArray,
                 n: int, enabled: bool) -> tuple[FloatArray, FloatArray]:
    """Gain ``a`` and bias ``b`` minimising ``|a I + b - (T - mean)|^2`` (1 and ``-mean`` when disabled)."""
    if not enabled:
        return np.ones_like(i_sum), -mean
    var = ii_sum - i_sum ** 2 / n
    flat = var <= 1e-6 * np.maximum(ii_sum, 1.0)
    a = np.where(flat, 1.0, it_sum / np.where(flat, 1.0, var))
    return a, -a * i_sum / n


def _inverse_2x2(m: FloatArray) -> FloatArray:
    """Inverses of a batch of 2x2 matrices (closed form)."""
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    inv = np.empty_like(m)
    inv[:, 0, 0], inv[:, 1, 1] = m[:, 1, 1], m[:, 0, 0]
    inv[:, 0, 1], inv[:, 1, 0] = -m[:, 0, 1], -m[:, 1, 0]
    return inv / det[:, None, None]


class _Tracks:
    """The working state of all tracks (sorted by target image) across levels."""

    def __init__(self, warp: FloatArray, target: IntArray):
        n = warp.shape[0]
        self.warp = warp
        self.target = target
        self.alive = np.ones(n, bool)  # not out of the image, not degenerate, not given up
        self.inside = np.ones(n, bool)
        self.det_ok = np.ones(n, bool)
        self.converged = np.zeros(n, bool)
        self.iterations = np.zeros(n, np.int64)
        self.residual = np.full(n, np.inf)  # normalised, at the last level-0 iteration
        self.rms = np.full(n, np.inf)
        self.textured = np.zeros(n, bool)


def _iterate_level(state: _Tracks, template: _Template, rows: IntArray, images: Sequence[NDArray],
                   sizes: FloatArray, level: int, radius: int, columns: slice, config: KltConfig) -> None:
    """Inverse-compositional iterations at one level for tracks ``rows`` (their template data in ``template``).

    The working set is compacted whenever half of it has finished, so finished
    tracks cost little and the big per-track arrays are copied a few times per level.
    The residual of each iteration (before its step) comes from the same sums as the step.
    """
    scale = 2.0 ** -level
    eps = config.epsilon if level == 0 else config.coarse_epsilon
    pixels = (2 * radius + 1) ** 2
    local = _to_level(state.warp[rows], level)
    pending = np.ones(rows.size, bool)
    for iteration in range(config.iterations):
        if not pending.any():
            break
        if pending.sum() < 0.5 * rows.size:
            keep = np.flatnonzero(pending)
            rows, local, template, pending = rows[keep], local[keep], template.take(keep), pending[keep]
        tgt = state.target[rows]
        patch = _sample(images, tgt, local, radius)
        sums = np.matmul(template.qt, patch[:, :, None])[:, :, 0].astype(np.float64)  # SD^T I, I.T
        k = sums.shape[1] - 1
        si = (patch @ np.ones(pixels, np.float32)).astype(np.float64)
        ii = np.einsum("np,np->n", patch, patch).astype(np.float64)
        a, b = _photometric(si, ii, sums[:, k], template.mean, pixels, config.photometric)
        g = a[:, None] * sums[:, :k] + b[:, None] * template.sd1 - template.sdt
        sse = a * a * ii + 2 * a * b * si + pixels * b * b - 2 * a * sums[:, k] + template.stt  # |a I + b - T|^2
        rms = np.sqrt(np.maximum(sse, 0.0) / pixels)
        residual = rms / np.sqrt(np.maximum(template.stt / pixels, 1e-12))
        dp = np.zeros((rows.size, 6))
        dp[:, columns] = np.matmul(template.hinv, g[:, :, None])[:, :, 0]
        dp[~pending] = 0.0
        d_lin = dp[:, :4].reshape(-1, 2, 2) / radius
        d_t = dp[:, 4:]
        lin = np.matmul(local[:, :, :2], _inverse_2x2(np.eye(2) + d_lin))
        local[:, :, 2] -= np.matmul(lin, d_t[:, :, None])[:, :, 0]
        local[:, :, :2] = lin
        step = np.hypot(d_t[:, 0], d_t[:, 1]) + radius * np.abs(d_lin).sum(axis=2).max(axis=1)
        det = lin[:, 0, 0] * lin[:, 1, 1] - lin[:, 0, 1] * lin[:, 1, 0]
        bad_det = ~((det >= config.min_det) & (det <= config.max_det))
        size = sizes[tgt]
        if level == 0:  # the window's corners in the target
            half = radius * (np.abs(lin[:, :, 0]) + np.abs(lin[:, :, 1]))  # (n, 2) reach from the centre
            out = ((local[:, :, 2] - half < 0.0) | (local[:, :, 2] + half > size - 1.0)).any(axis=1)
        else:
            out = ((local[:, :, 2] < 0.0) | (local[:, :, 2] > size * scale - 1.0)).any(axis=1)
        dead = (bad_det | out) & pending
        conv = (step < eps) & pending & ~dead
        if level == 0 and iteration >= config.give_up:
            dead |= (residual > config.give_up_residual) & pending & ~conv
        active = rows[pending]
        state.iterations[active] += 1
        state.converged[active] = conv[pending]
        state.det_ok[rows[bad_det & pending]] = False
        state.inside[rows[out & pending]] = False
        state.alive[rows[dead]] = False
        if level == 0:
            state.residual[active] = residual[pending]
            state.rms[active] = rms[pending]
        back = local[pending].copy()
        back[:, :, 2] /= scale
        state.warp[active] = back
        pending &= ~(dead | conv)


def track(templates: Sequence[Pyramid], template_warp: FloatArray, template_index: IntArray,
          targets: Sequence[Pyramid], init: FloatArray, target_index: IntArray,
          config: KltConfig | None = None, template_key: IntArray | None = None) -> KltResult:
    """Track ``N`` templates into their target images.

    Template ``i`` is image ``templates[template_index[i]]`` sampled at
    ``template_warp[i] @ [x, y, 1]`` for window offsets ``x, y`` (level-0 pixels; a
    detected feature is :func:`translation_warp` of its pixel). ``init[i]`` is the
    initial guess of the warp into ``targets[target_index[i]]`` (offsets -> target
    pixels, level 0): its last column the predicted position, its linear part the
    predicted patch deformation. Tracks with equal ``template_key`` have the same
    template (image and warp): it is prepared once. At most as many levels as the
    shortest pyramid are used; tracks lost at a coarser level report an infinite
    residual.
    """
    config = config or KltConfig()
    if len({level.dtype for p in (*templates, *targets) for level in p}) > 1:
        raise ValueError("all pyramid levels must share one dtype (float32, or uint16 holding grey x FIXED)")
    radius = config.window // 2
    levels = min(config.levels, *(len(p) for p in templates), *(len(p) for p in targets))
    n = int(np.asarray(init).shape[0])
    order = np.argsort(np.asarray(target_index), kind="stable")
    tpl = np.asarray(template_index, dtype=np.intp)[order]
    twarp = np.asarray(template_warp, dtype=float)[order]
    tkey = None if template_key is None else np.asarray(template_key)[order]
    state = _Tracks(np.array(init, dtype=float).reshape(n, 2, 3)[order],
                    np.asarray(target_index, dtype=np.intp)[order])
    sizes = np.array([[p[0].shape[1], p[0].shape[0]] for p in targets], float)  # (W, H) per target image
    for level in range(levels - 1, -1, -1) if n else ():
        affine = config.model == "affine" and level < config.affine_levels
        columns = slice(0, 6) if affine else slice(4, 6)
        rows = np.flatnonzero(state.alive)
        if rows.size == 0:
            break
        shared = _distinct(None if tkey is None else tkey[rows])
        base = None
        if shared is not None:
            first, which = shared
            base = _template(templates, level, tpl[rows[first]], twarp[rows[first]], radius, columns)
        state.converged[rows] = False
        images = [p[level] for p in targets]
        # chunks of tracks (sorted by target image) whose images and arrays stay in cache while they iterate
        for lo in range(0, rows.size, config.chunk):
            part = rows[lo:lo + config.chunk]
            if base is not None:
                template = base.take(which[lo:lo + config.chunk])
            else:
                template = _template(templates, level, tpl[part], twarp[part], radius, columns)
            if level == 0:
                state.textured[part] = template.texture >= config.min_texture
            _iterate_level(state, template, part, images, sizes, level, radius, columns, config)
    inverse = np.empty(n, np.intp)
    inverse[order] = np.arange(n)
    return KltResult(state.warp[inverse], state.residual[inverse], state.rms[inverse],
                     (state.converged & state.alive)[inverse], state.inside[inverse], state.det_ok[inverse],
                     state.textured[inverse], state.iterations[inverse])


def relative_affine(template_warp: FloatArray, warp: FloatArray) -> FloatArray:
    """Linear part ``(N, 2, 2)`` of the map from template-image pixels to target pixels."""
    return np.matmul(warp[:, :, :2], np.linalg.inv(template_warp[:, :, :2]))


__all__ = ["KltConfig", "KltResult", "Pyramid", "pyramid", "relative_affine", "track", "translation_warp"]
