"""The LiDAR-only inspection baseline (the paper's Table II, first rows).

The LiDAR scans taken during the sweep, aligned with KISS-ICP and gridded. Each scan
is registered against the local map of the scans before it, relative to the first
scan, whose kinematic pose anchors the result in the site frame:

1. **Clean.** Points inside the machine's body boxes at the scan's configuration
   (the boom LiDAR sees the boom, the cabin and the stick) and outside the range
   limits are dropped: points that move with the sensor pull ICP towards no motion.
2. **Guess.** The kinematic pose relative to the first scan.
3. **Align.** KISS-ICP's voxelisation and point-to-map registration
   (:class:`kiss_icp.kiss_icp.KissICP`'s own steps, with a fixed threshold).
4. **Fall back where the geometry cannot tell.** Ground seen by a LiDAR is often a
   few planes: a face rising along x is blind to sliding along y, level ground to
   any horizontal motion or yaw, and ICP then slides towards where the previous
   scans' lines lie (on the simulated sweeps it moved 8-14 cm sideways and tilted
   1-2 deg from the true pose, a map built from true poses). The scan's
   point-to-plane information matrix (planar voxels' normals) says whether every
   direction is constrained (smallest eigenvalue above ``min_eigen_ratio`` of the
   largest); if not — or if ICP's correction is larger than the pose prior can be
   wrong (``max_sigmas``) — the scan keeps its kinematic pose. Projecting the
   correction onto the constrained directions only was tried and was worse: the
   slide corrupts the constrained directions too.
5. **Update** the local map with the pose so found.

Then all points go to site coordinates and :mod:`.gridding` makes the grid (5 cm
cells: ~24 returns per cell from 30 boom-LiDAR scans). On the simulated Fig. 9
sweeps the boom LiDAR's ground is degenerate in nearly every scan (28-29 of 30 keep
their kinematic pose): median |error| 0.7 cm, 0.8 s for 30 scans.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from earthcut.model.frames import Transform
from earthcut.model.lazy import lazy_module
from earthcut.model.messages import LidarScan

from .base import InspectionCapture, InspectionPlugin, PoseSigma, Reconstruction, roi_grid
from .config import LidarOnlyConfig  # re-exported: the settings live apart (config.py)
from .gridding import cell_stats, reconstruction
from .plots import fill_orthophoto

# KISS-ICP, imported on first use: a mission check never loads it (model/lazy.py)
kiss_config = lazy_module("kiss_icp.config")
kiss_pipeline = lazy_module("kiss_icp.kiss_icp")

FloatArray = NDArray[np.float64]


def _matrix(pose: Transform) -> FloatArray:
    return np.asarray(pose.matrix(), dtype=float)


def _transform(matrix: FloatArray) -> Transform:
    return Transform(matrix[:3, :3].copy(), matrix[:3, 3].copy())


def voxel_normals(points: FloatArray, voxel: float, min_points: int = 6,
                  max_thickness: float = 0.3) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Centroids, unit normals and point counts of the planar voxels of a cloud (batched PCA, bincount sums).

    A voxel is planar when its points' spread across the plane is at most ``max_thickness``
    of their spread along it (3 cm range noise in a 0.5 m voxel is about 0.2).
    """
    keys = np.floor(points / voxel).astype(np.int64)
    _, index = np.unique(keys, axis=0, return_inverse=True)
    index = index.ravel()
    count = np.bincount(index).astype(float)
    centroid = np.stack([np.bincount(index, points[:, i]) for i in range(3)], axis=1) / count[:, None]
    d = points - centroid[index]
    cov = np.stack([np.stack([np.bincount(index, d[:, i] * d[:, j]) for j in range(3)], -1) for i in range(3)], -2)
    cov /= count[:, None, None]
    values, vectors = np.linalg.eigh(cov)
    planar = (count >= min_points) & (values[:, 0] <= max_thickness**2 * values[:, 1])
    return centroid[planar], vectors[planar, :, 0], count[planar]


def constrained_basis(points: FloatArray, voxel: float, scale: float, min_ratio: float) -> FloatArray:
    """Orthonormal basis (6, k) of the motion directions ``(scale * rotation, translation)`` the scan constrains.

    The point-to-plane information matrix ``sum n_v J^T J`` with ``J = [p x n, n]`` over
    planar voxels (sensor frame); rotations are scaled by ``scale`` (the scene's range)
    so that both halves are in metres.
    """
    centroid, normal, count = voxel_normals(points, voxel)
    if count.size == 0:
        return np.zeros((6, 0))
    jac = np.concatenate([np.cross(centroid, normal) / scale, normal], axis=1)
    info = (jac * count[:, None]).T @ jac
    values, vectors = np.linalg.eigh(info)
    return vectors[:, values > min_ratio * values[-1]]


def _plausible(correction: FloatArray, sigma: PoseSigma, sigmas: float) -> bool:
    """Whether a correction (rotation vector, translation) is within ``sigmas`` of two poses' prior errors."""
    spread = np.sqrt(2.0) * sigmas
    return bool(np.linalg.norm(correction[:3]) <= spread * sigma.rotation
                and np.linalg.norm(correction[3:]) <= spread * sigma.translation + 0.05)


class ScanAligner:
    """KISS-ICP odometry over one sweep's scans, degeneracy-aware (see the module's steps 2-5)."""

    def __init__(self, config: LidarOnlyConfig, sigma: PoseSigma):
        kiss = kiss_config.KISSConfig()
        kiss.mapping.voxel_size = config.voxel
        kiss.data.deskew = False
        kiss.data.min_range, kiss.data.max_range = config.min_range, config.max_range
        kiss.registration.convergence_criterion = 1e-4
        kiss.registration.max_num_threads = 1
        kiss.adaptive_threshold.fixed_threshold = config.threshold
        self.icp = kiss_pipeline.KissICP(kiss)
        self.config = config
        self.sigma = sigma
        self.anchor: FloatArray | None = None  # the first scan's kinematic pose
        self.fallbacks = 0  # scans whose ICP correction was implausible
        self.degenerate = 0  # scans with at least one unconstrained direction

    def register(self, points: FloatArray, kinematic: Transform) -> Transform:
        """The scan's sensor pose in the site frame."""
        if self.anchor is None:
            self.anchor = _matrix(kinematic)
        guess = np.linalg.inv(self.anchor) @ _matrix(kinematic)
        source, downsampled = self.icp.voxelize(points)
        pose = guess
        if not self.icp.local_map.empty():
            threshold = self.icp.adaptive_threshold.get_threshold()
            fitted = self.icp.registration.align_points_to_map(points=source, voxel_map=self.icp.local_map,
                                                               initial_guess=guess,
                                                               max_correspondance_distance=3.0 * threshold,
                                                               kernel=threshold)
            pose = guess @ self._supported(np.linalg.inv(guess) @ fitted, points)
        self.icp.local_map.update(downsampled, pose)
        self.icp.last_pose = pose
        return _transform(self.anchor @ pose)

    def _supported(self, delta: FloatArray, points: FloatArray) -> FloatArray:
        """ICP's correction ``delta`` (sensor frame) if the scan's geometry constrains every direction, else none."""
        correction = np.concatenate([Rotation.from_matrix(delta[:3, :3]).as_rotvec(), delta[:3, 3]])
        if not _plausible(correction, self.sigma, self.config.max_sigmas):
            self.fallbacks += 1
            return np.eye(4)
        scale = float(np.median(np.linalg.norm(points, axis=1)))
        if constrained_basis(points, self.config.normal_voxel, scale, self.config.min_eigen_ratio).shape[1] < 6:
            self.degenerate += 1
            return np.eye(4)
        return delta


class LidarOnlyInspection(InspectionPlugin):
    """LiDAR scans of the sweep, aligned with KISS-ICP (anchored at the first scan's kinematic pose), gridded."""

    name = "lidar_only"
    Config = LidarOnlyConfig

    def _clean(self, scan: LidarScan) -> FloatArray:
        """The scan's points (sensor frame) off the machine and within the range limits."""
        c: LidarOnlyConfig = self.config  # type: ignore[assignment]
        points = np.asarray(scan.points, dtype=float)
        distance = np.linalg.norm(points, axis=1)
        keep = (distance >= c.min_range) & (distance <= c.max_range)
        boxes = self.machine.body_boxes(scan.q, scan.base)
        keep[keep] &= ~boxes.contains(scan.pose.apply(points[keep]), c.body_margin)
        return points[keep]

    def align(self, scans: Sequence[LidarScan], sigma: PoseSigma = PoseSigma()) -> tuple[list[FloatArray], dict]:
        """Site points of each scan and the aligner's counts."""
        aligner = ScanAligner(self.config, sigma)  # type: ignore[arg-type]
        clouds = []
        for scan in scans:
            points = self._clean(scan)
            if len(points) < 100:
                continue
            clouds.append(aligner.register(points, scan.pose).apply(points))
        return clouds, {"scans": float(len(clouds)), "icp_fallbacks": float(aligner.fallbacks),
                        "degenerate_scans": float(aligner.degenerate)}

    def reconstruct(self, capture: InspectionCapture) -> Reconstruction:
        c: LidarOnlyConfig = self.config  # type: ignore[assignment]
        if not capture.scans:
            raise ValueError("the LiDAR-only inspection needs the sweep's LiDAR scans; the capture has none")
        start = time.perf_counter()
        clouds, info = self.align(capture.scans, capture.pose_sigma)
        aligned = time.perf_counter()
        grid = roi_grid(capture.roi, c.cell, c.margin)
        points = np.concatenate(clouds) if clouds else np.zeros((0, 3))
        stats = cell_stats(points, grid, c.gridding)
        gridded = time.perf_counter()
        poses = [pair.pose_prior for pair in capture.pairs]
        timings = {"align_s": aligned - start, "grid_s": gridded - aligned, "total_s": gridded - start}
        result = reconstruction(stats, poses, timings, info)
        return fill_orthophoto(result, capture.pairs) if capture.pairs else result


__all__ = ["LidarOnlyConfig", "LidarOnlyInspection", "ScanAligner", "constrained_basis", "voxel_normals"]
