"""The downward stereo camera under the boom, rendered in numpy against the height grid.

For each camera of the rectified pair:

1. Rays through every ``ray_step``-th pixel are intersected exactly with the bilinear
   height grid — Newton steps along the ray from the plane through the height the
   optical axis meets (a downward view of a height field converges in 2-4 steps).
2. The texture coordinates of the surface points (affine in the point) and the
   Lambert shading from the grid's normals are interpolated to every pixel
   (``cv2.resize``): the ray spacing of 4 px is finer than a 5 cm cell seen from the
   boom (~7 px), so this only interpolates within planar facets.
3. Each pixel samples the solid soil texture (:mod:`.texture`, ``cv2.remap``) at its
   coordinates, times the shading, plus sensor noise. Rays that meet one of the
   machine's body boxes before the ground show the machine (flat grey).

A checkerboard (:mod:`.board`) can be placed in view for calibration; it is drawn at full
resolution over what the rays show. By default the pair is rectified and ideal (the machine
file's intrinsics, the right camera ``baseline`` along x); given a :class:`StereoRig` the
renderer is a *raw* camera instead: each image through its own lens (true intrinsics and
radial-tangential distortion) and the right camera where the rig puts it, so a calibration
has something to estimate. The textures' coordinates are interpolated between rays exactly
as before: distortion bends the rays smoothly over 4 px.

Only the patch the camera sees is ever touched. A 1280 x 720 pair takes ~60 ms
(PyBullet's TinyRenderer: 290-450 ms per image on a 5 cm field, and its texture
cannot follow the soil); see docs/sim.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from earthcut.model.bodies import BoxSet
from earthcut.model.calibration.lens import Lens, StereoRig, pinhole
from earthcut.model.frames import Transform
from earthcut.model.lazy import lazy_module
from earthcut.model.machine_file import StereoCamera
from earthcut.model.messages import CameraIntrinsics

from . import texture
from .board import PlacedBoard, draw_board
from .config import CameraSettings
from .lidar import _slabs
from .terrain import Terrain

cv2 = lazy_module("cv2")  # imported on first use: a mission check never loads it (model/lazy.py)

FloatArray = NDArray[np.float64]

NEWTON_STEPS = 30  # at most: most rays converge in 3-4, bisection fallbacks take longer
TOLERANCE = 1e-7  # m: converged to far below a texel, so the image depends on the ground alone
SUN = np.array([0.35, -0.25, 0.90]) / np.linalg.norm([0.35, -0.25, 0.90])
AMBIENT = 0.35
MACHINE_GREY = 70.0


class StereoRenderer:
    """Renders rectified pairs for one camera model (or raw pairs through a :class:`StereoRig`)."""

    def __init__(self, spec: StereoCamera, settings: CameraSettings | None = None, rig: StereoRig | None = None):
        settings = settings or CameraSettings()
        self.settings = settings
        self.width = settings.width or spec.width
        self.height = settings.height or spec.height
        scale = self.width / spec.width  # focal length scales with the resolution
        self.focal = spec.focal_px * scale
        self.intrinsics = CameraIntrinsics(self.width, self.height, self.focal, self.focal,
                                           (self.width - 1) / 2.0, (self.height - 1) / 2.0)
        self.baseline = spec.baseline
        self.rate = settings.rate or spec.rate
        step = settings.ray_step
        self.step = step
        # coarse rays through pixels (k + 1/2) step - 1/2: where cv2.resize's linear
        # interpolation puts its source samples, so upsampling is a plain resize
        nu, nv = -(-self.width // step), -(-self.height // step)
        us = (np.arange(nu) + 0.5) * step - 0.5
        vs = (np.arange(nv) + 0.5) * step - 0.5
        u, v = np.meshgrid(us, vs)
        k = self.intrinsics
        self.coarse_shape = u.shape
        self.coarse_dirs = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
        self.rig = rig
        self._coarse_raw: dict[str, FloatArray] = {}
        if rig is not None:
            for side, lens in (("left", rig.left), ("right", rig.right)):
                if (lens.width, lens.height) != (self.width, self.height):
                    raise ValueError(f"the rig's {side} lens is {lens.width} x {lens.height}, the camera renders "
                                     f"{self.width} x {self.height}")
                self._coarse_raw[side] = lens.rays(u, v).reshape(-1, 3)

    def lens(self, side: str = "left") -> Lens:
        """The lens an image of ``side`` is rendered through: the rig's, or the ideal nominal one."""
        if self.rig is not None:
            return self.rig.left if side == "left" else self.rig.right
        return pinhole(self.width, self.height, self.focal)

    def right_pose(self, left: Transform) -> Transform:
        if self.rig is not None:
            return self.rig.right_pose(left)
        return left @ Transform(np.eye(3), np.array([self.baseline, 0.0, 0.0]))

    def _intersect(self, terrain: Terrain, origin: FloatArray, dirs: FloatArray,
                   centre: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Depth along each (unnormalised, z = 1 in the optical frame) ray to the ground."""
        dx, dy, dz = dirs[:, 0], dirs[:, 1], dirs[:, 2]
        # start: the plane at the height where the optical axis (``centre``) meets the ground
        h0 = terrain.height_at(origin[0], origin[1])
        t_axis = 0.0
        for _ in range(NEWTON_STEPS):
            if centre[2] > -1e-6:
                break
            t_axis = (origin[2] - h0) / -centre[2]
            h0 = terrain.height_at(origin[0] + t_axis * centre[0], origin[1] + t_axis * centre[1])
        # Newton steps, safeguarded by a bracket: above the ground at the camera, below it
        # under the lowest point of the ground; a step leaving the bracket bisects instead
        down = dz < -1e-6
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(down, (origin[2] - h0) / -dz, np.nan)
            hi = np.where(down, (origin[2] - float(terrain.heights.min()) + 1e-3) / -dz, np.nan)
        lo = np.zeros_like(t)
        t = np.minimum(t, hi)
        depth = np.full(dirs.shape[0], np.nan)
        active = np.flatnonzero(down)
        for _ in range(NEWTON_STEPS):
            ta = t[active]
            px, py = origin[0] + ta * dx[active], origin[1] + ta * dy[active]
            h, hx, hy = terrain.sample_grad(px, py)
            f = origin[2] + ta * dz[active] - h
            done = np.abs(f) < TOLERANCE
            depth[active[done]] = ta[done]
            keep = ~done
            active, ta, f, hx, hy = active[keep], ta[keep], f[keep], hx[keep], hy[keep]
            if active.size == 0:
                break
            above = f > 0.0
            lo[active] = np.where(above, ta, lo[active])
            hi[active] = np.where(above, hi[active], ta)
            fp = dz[active] - hx * dx[active] - hy * dy[active]
            with np.errstate(divide="ignore", invalid="ignore"):
                newton = ta - f / fp
            inside = (newton > lo[active]) & (newton < hi[active])
            t[active] = np.where(inside, newton, 0.5 * (lo[active] + hi[active]))
        px, py = origin[0] + depth * dx, origin[1] + depth * dy
        valid = np.isfinite(depth) & terrain.inside(np.nan_to_num(px), np.nan_to_num(py))
        return depth, valid

    def _upsample(self, coarse: FloatArray, nearest: bool = False) -> NDArray:
        """Coarse per-ray values to every pixel (the outermost 1-2 pixels are extrapolated flat); bilinear, or
        ``nearest`` for masks."""
        grid = coarse.reshape(self.coarse_shape)
        size = (self.coarse_shape[1] * self.step, self.coarse_shape[0] * self.step)
        source = grid if grid.dtype == np.uint8 else grid.astype(np.float32)
        full = cv2.resize(source, size, interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR)
        return full[:self.height, :self.width]

    def _visible_boxes(self, boxes: BoxSet, pose: Transform, coarse: FloatArray | None = None) -> list[int]:
        """Boxes whose bounding sphere reaches into the view frustum (of the ``coarse`` rays if given)."""
        k = self.intrinsics
        local = (boxes.centres - pose.translation) @ np.asarray(pose.rotation)  # optical frame
        radius = np.linalg.norm(boxes.half_extents, axis=1)
        half_w = max(k.cx, k.width - 1 - k.cx) / k.fx
        half_h = max(k.cy, k.height - 1 - k.cy) / k.fy
        if coarse is not None:  # a raw lens: the frustum its rays span (a margin for the outermost pixels)
            half_w, half_h = (1.02 * float(np.abs(coarse[:, i]).max()) for i in (0, 1))
        keep = []
        for b in range(len(boxes.names)):
            x, y, z = local[b]
            r = radius[b]
            if z + r <= 0.0:
                continue  # behind the camera
            if (abs(x) - half_w * z) / np.hypot(1.0, half_w) > r or (abs(y) - half_h * z) / np.hypot(1.0, half_h) > r:
                continue  # beside the frustum
            keep.append(b)
        return keep

    def render_one(self, terrain: Terrain, pose: Transform, rng: np.random.Generator, boxes: BoxSet | None = None,
                   noise_scale: float = 1.0, board: PlacedBoard | None = None, side: str = "left"
                   ) -> NDArray[np.uint8]:
        """One grey image seen from ``pose`` (optical frame -> site), with ``board`` in the scene if given;
        ``side`` picks the rig's lens (raw mode; both sides share the ideal one otherwise)."""
        origin = np.asarray(pose.translation, dtype=float)
        coarse = self._coarse_raw.get(side)
        dirs = (self.coarse_dirs if coarse is None else coarse) @ np.asarray(pose.rotation).T
        depth, valid = self._intersect(terrain, origin, dirs, np.asarray(pose.rotation)[:, 2])
        d = np.where(valid, depth, 0.0)
        px, py, pz = (origin[i] + d * dirs[:, i] for i in range(3))
        _, gx, gy = terrain.sample_grad(px, py)
        lambert = (-gx * SUN[0] - gy * SUN[1] + SUN[2]) / np.sqrt(1 + gx * gx + gy * gy)
        shade = AMBIENT + (1.0 - AMBIENT) * np.clip(lambert, 0.0, 1.0)
        machine = np.zeros(dirs.shape[0], dtype=bool)
        machine_depth = np.full(dirs.shape[0], np.inf) if board is not None else None
        if boxes is not None:
            nearest = np.where(valid, depth, np.inf)
            for b in self._visible_boxes(boxes, pose, coarse):
                axes = boxes.rotations[b]
                t_near, t_far = _slabs(dirs @ axes, (origin - boxes.centres[b]) @ axes, boxes.half_extents[b])
                seen = (t_far >= t_near) & (t_near > 0.0) & (t_near < nearest)
                machine |= seen
                if machine_depth is not None:
                    machine_depth = np.where(seen, np.minimum(machine_depth, t_near), machine_depth)
        # texture coordinates are affine in the surface point: interpolate them, not the point
        coords = texture.texture_coordinates(px, py, pz, self.settings.texel)
        full = [texture.wrap(self._upsample(c - texture.tile_offset(c[valid]))) for c in coords]
        image = texture.lookup(*full)
        image *= self._upsample(shade)
        hole = self._upsample((~valid).astype(float)) > 0.5
        if machine.any():
            hole_m = self._upsample(machine.astype(np.uint8), nearest=True).astype(bool)
            image[hole_m] = MACHINE_GREY
            hole &= ~hole_m
        image[hole] = 0.0
        if board is not None:
            self._draw_board(image, board, pose, side, np.where(valid, depth, np.inf), machine_depth)
        sigma = self.settings.pixel_noise * noise_scale
        if sigma > 0.0:
            noise = np.empty(image.shape, np.float32)
            cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
            cv2.randn(noise, 0.0, sigma)
            image += noise
        return np.clip(image + 0.5, 0, 255).astype(np.uint8)

    def _draw_board(self, image: NDArray[np.float32], board: PlacedBoard, pose: Transform, side: str,
                    ground_depth: FloatArray, machine_depth: FloatArray | None) -> None:
        """The board over the image where it is nearer than the ground and the machine (depths per coarse ray)."""
        big = np.float32(1e9)  # "nothing there", finite so that it interpolates
        ground = self._upsample(np.minimum(ground_depth, big))
        if machine_depth is not None and np.isfinite(machine_depth).any():
            ground = np.minimum(ground, self._upsample(np.minimum(machine_depth, big), nearest=True))
        draw_board(image, ground.astype(np.float32), board, self.lens(side), pose)

    def render(self, terrain: Terrain, left: Transform, rng: np.random.Generator, boxes: BoxSet | None = None,
               noise_scale: float = 1.0, board: PlacedBoard | None = None
               ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """The pair (left, right) for the left camera's pose: rectified, or raw through the rig."""
        return (self.render_one(terrain, left, rng, boxes, noise_scale, board, "left"),
                self.render_one(terrain, self.right_pose(left), rng, boxes, noise_scale, board, "right"))


def triangulate(intrinsics: CameraIntrinsics, baseline: float, u: FloatArray, v: FloatArray,
                disparity: FloatArray) -> FloatArray:
    """Points (N, 3) in the left optical frame from left pixels and disparities (rectified pair)."""
    z = intrinsics.fx * baseline / disparity
    return np.stack([(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z], axis=-1)
