"""Relocalisation of the crawler after a move: scan registration with a degenerate-geometry fallback.

Track odometry drifts on every move (slip: a few per cent of the distance, 1-2 deg per
turn), and the scans after the move are posed from it. :func:`relocalise` registers the
cabin LiDAR's scans taken after the move to what was seen before it (the scans just
before the move and, if given, the elevation map, both posed correctly) and returns the
:class:`~earthcut.model.localisation.BaseCorrection` to compose on top of the prior
(``prior.then(result.correction)``), or the identity and why odometry was kept.

1. **Ground points.** Range limits in the sensor frame, then the points inside the
   machine's body boxes at the scan's configuration and base (:mod:`.rejection`, the
   crawler's boxes turned through the swing's uncertainty as :mod:`.kalman_grid` does).
   About a third of the cabin LiDAR's points hit the machine; they move with it and pull
   a fit toward "no motion".
2. **Coarse: KISS-ICP.** The before-points fill a KISS-ICP voxel map; the after-points,
   downsampled, are aligned to it by KISS-ICP's point-to-point Gauss-Newton (Geman-McClure
   kernel) one iteration at a time, each result projected onto x, y, z and yaw about the
   crawler's odometry position: the fitted rotation is replaced by the nearest rotation
   about z. Roll and pitch come from the IMU, which does not drift.
3. **Fine: point-to-surface.** Point-to-point ICP slides along weakly constrained
   directions: on the slope45 bank, which is uniform along y, only the ground's 5 cm bumps
   fix y, the nearest target point lies on the nearest LiDAR ring rather than on the
   surface, and KISS-ICP stops 14-18 cm off there. So the result is polished by Gauss-Newton
   on x, y, z and yaw of the after-points' normal distances to a 2.5D surface: the
   before-points and the map's known cells rasterised at ``surface_cell`` (each cell's
   mean moved to its centre along the local gradient), bilinear, normals from its
   gradient. KISS-ICP first still matters: from odometry alone this stage's reach is about
   half as large (bumps 1.5 m apart).
4. **Checks.** Odometry is kept (identity correction) when too few points survive, when
   the geometry cannot fix x, y and yaw, when the fit is poor (inlier rms, inlier share)
   or did not converge, or when the correction is larger than odometry can be wrong.
   Observability: the information ``J^T J / n`` of the inliers' normal distances with
   ``J = [n_x, n_y, n_z, (q x n)_z / L]`` (``n`` the surface normal, ``q`` the point's
   horizontal offset from the crawler, ``L`` their rms length), ``z`` eliminated (Schur
   complement: a shift along x on an inclined plane is a shift in z). Its eigenvalues are
   shares of a unit normal's information per point, between 0 and 1: 0 for any direction
   that flat ground, one plane or a smooth bank cannot tell.

Vectorised over points; loops run over scans and iterations.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.lazy import lazy_module
from earthcut.model.localisation import BaseCorrection
from earthcut.model.machine import Machine
from earthcut.model.messages import LidarScan

from .config import RelocalisationConfig
from .rejection import boxes_at, range_mask, swing_turned

# KISS-ICP's parts, imported on first use: a mission check never loads them (model/lazy.py)
kiss_mapping = lazy_module("kiss_icp.mapping")
kiss_registration = lazy_module("kiss_icp.registration")
kiss_voxels = lazy_module("kiss_icp.voxelization")

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Relocalisation:
    """The outcome of one relocalisation: the correction to compose on top of the prior and how it was found."""

    correction: BaseCorrection  # identity when odometry is kept
    method: Literal["scan_registration", "partial_registration", "odometry"]
    reason: str  # one line for the operator: what was done, or why odometry was kept
    rms_m: float  # inliers' rms normal distance to the target surface at the fit (NaN if no fit)
    points: int  # after-points on the target surface that the fit used
    observability: tuple[float, float, float]  # normalised eigenvalues for x, y, yaw, ascending (0 if no fit)
    iterations: int  # KISS-ICP plus Gauss-Newton iterations
    time_s: float  # wall time
    inlier_share: float = 0.0  # of the after-points on the surface, the share within inlier_distance
    candidate: BaseCorrection | None = None  # what registration found, also when it was refused

    @property
    def accepted(self) -> bool:
        return self.method in ("scan_registration", "partial_registration")


# ------------------------------------------------------------------ points


def ground_points(scans: Sequence[LidarScan], machine: Machine | None,
                  config: RelocalisationConfig) -> FloatArray:
    """Site points ``(n, 3)`` of the scans within the range limits and off the machine (if one is given)."""
    scans = list(scans)
    boxes = boxes_at(machine, [np.asarray(s.q, dtype=float) for s in scans], [s.base for s in scans]) \
        if machine is not None else [None] * len(scans)
    fixed = np.array([link == "base" for link in machine.bodies.links]) if machine is not None else None
    parts = [np.zeros((0, 3))]
    for scan, box in zip(scans, boxes):
        points = np.asarray(scan.points, dtype=float).reshape(-1, 3)
        keep = np.empty(len(points), dtype=bool)
        range_mask(points, config.min_range, config.max_range, keep, np.empty(len(points)), np.empty(len(points)))
        site = scan.pose.apply(points[keep])
        if box is not None:
            x, y, z = np.ascontiguousarray(site.T)
            on = box.contains_xyz(x, y, z, config.body_margin)
            turned = swing_turned(box, fixed, scan.base, _swing_tolerance(machine, scan.sensor, config),
                                  config.body_margin)
            if turned is not None:
                on = turned.contains_xyz(x, y, z, on)
            site = site[~on]
        parts.append(site)
    return np.concatenate(parts)


def _swing_tolerance(machine: Machine, sensor: str, config: RelocalisationConfig) -> float:
    """Swing offset [rad] through which the crawler's boxes are turned: 0 for a sensor on the crawler."""
    try:
        link = machine.mount(sensor).link  # type: ignore[union-attr]
    except (AttributeError, KeyError):
        link = "cabin"
    return 0.0 if link == "base" else config.swing_sigmas * machine.spec.sensors.swing_encoder.sigma


# ------------------------------------------------------------------ the target surface


def rasterise(points: FloatArray, cell: float, grid: GridSpec | None = None) -> HeightMap:
    """A 2.5D surface from site points: per-cell mean height moved to the cell centre along the local gradient.

    The gradient is the central difference of the raw means; a cell's mean lies at its
    points' mean offset from the centre, so ``h = mean z - g . mean offset`` (NaN where empty).
    """
    if grid is None:
        lo, hi = points[:, :2].min(axis=0) - cell, points[:, :2].max(axis=0) + cell
        grid = GridSpec.covering((float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])), cell)
    index, inside = grid.flat_index(points[:, :2])
    index, pts = index[inside], points[inside]
    size = grid.size
    count = np.bincount(index, minlength=size).astype(float)
    seen = count > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_z = np.bincount(index, pts[:, 2], size) / count
        xs, ys = grid.centres()
        off_x = np.bincount(index, pts[:, 0] - xs.ravel()[index], size) / count
        off_y = np.bincount(index, pts[:, 1] - ys.ravel()[index], size) / count
    h = mean_z.reshape(grid.shape)
    gx, gy = np.zeros(grid.shape), np.zeros(grid.shape)
    gx[:, 1:-1] = (h[:, 2:] - h[:, :-2]) / (2.0 * cell)
    gy[1:-1, :] = (h[2:, :] - h[:-2, :]) / (2.0 * cell)
    gx, gy = np.nan_to_num(gx, nan=0.0), np.nan_to_num(gy, nan=0.0)
    heights = np.where(seen, mean_z - gx.ravel() * off_x - gy.ravel() * off_y, np.nan).reshape(grid.shape)
    return HeightMap(grid, heights)


def map_points(surface: HeightMap, centre: FloatArray, reach: float, max_std: float) -> FloatArray:
    """The known, confident cells of a height map within ``reach`` of ``centre`` as site points (cell centres)."""
    x0, y0 = float(centre[0]), float(centre[1])
    sub, (rows, cols) = surface.grid.crop((x0 - reach, x0 + reach), (y0 - reach, y0 + reach))
    heights = surface.heights[rows, cols]
    ok = np.isfinite(heights)
    if surface.variance is not None:
        ok &= surface.variance[rows, cols] <= max_std**2
    xs, ys = sub.centres()
    return np.column_stack([xs[ok], ys[ok], heights[ok]])


def sample_surface(surface: HeightMap, x: FloatArray, y: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """Bilinear height and its x/y slopes at site points, and where all four neighbouring cells are known."""
    grid, values = surface.grid, surface.heights
    ny, nx = grid.shape
    fx = (x - grid.origin[0]) / grid.cell - 0.5
    fy = (y - grid.origin[1]) / grid.cell - 0.5
    ok = (fx >= 0.0) & (fx < nx - 1) & (fy >= 0.0) & (fy < ny - 1)
    ix = np.where(ok, np.floor(fx), 0.0).astype(np.intp)
    iy = np.where(ok, np.floor(fy), 0.0).astype(np.intp)
    tx, ty = np.where(ok, fx - ix, 0.0), np.where(ok, fy - iy, 0.0)
    flat = values.ravel()
    k = iy * nx + ix
    h00, h01, h10, h11 = flat[k], flat[k + 1], flat[k + nx], flat[k + nx + 1]
    a, b, d = h01 - h00, h10 - h00, h00 - h01 - h10 + h11
    h = h00 + a * tx + b * ty + d * (tx * ty)
    ok &= np.isfinite(h)
    return h, (a + d * ty) / grid.cell, (b + d * tx) / grid.cell, ok


# ------------------------------------------------------------------ motion about the crawler


def _rotate(x: FloatArray, offsets: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Horizontal offsets from the pivot turned by the estimate's yaw."""
    c, s = math.cos(x[3]), math.sin(x[3])
    return c * offsets[:, 0] - s * offsets[:, 1], s * offsets[:, 0] + c * offsets[:, 1]


def correction_of(x: FloatArray, pivot: FloatArray) -> BaseCorrection:
    """The site-frame correction of a motion ``x = (dx, dy, dz, yaw)`` about ``pivot``: ``p' = Rz (p - c) + c + t``."""
    c, s = math.cos(x[3]), math.sin(x[3])
    return BaseCorrection(float(pivot[0] + x[0] - (c * pivot[0] - s * pivot[1])),
                          float(pivot[1] + x[1] - (s * pivot[0] + c * pivot[1])), float(x[2]), float(x[3]))


def _about_z(pose: FloatArray) -> FloatArray:
    """The 4x4 pose with its rotation replaced by the nearest rotation about z (roll and pitch dropped)."""
    yaw = math.atan2(pose[1, 0] - pose[0, 1], pose[0, 0] + pose[1, 1])
    out = np.eye(4)
    out[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    out[:3, 3] = pose[:3, 3]
    return out


# ------------------------------------------------------------------ the two stages


def kiss_align(target: FloatArray, source: FloatArray, config: RelocalisationConfig,
               lever: float) -> tuple[FloatArray, int]:
    """KISS-ICP registration of ``source`` to ``target`` (both pivot-centred) restricted to x, y, z, yaw.

    Returns ``(dx, dy, dz, yaw)`` and the iterations run. KISS-ICP's own Gauss-Newton runs
    one iteration per call from the last projected pose, so its 6-DOF step never carries
    roll or pitch into the next correspondence search.
    """
    if config.kiss_iterations == 0:
        return np.zeros(4), 0
    voxel_map = kiss_mapping.VoxelHashMap(config.voxel, 4.0 * config.max_range, config.max_points_per_voxel)
    voxel_map.add_points(target)
    points = kiss_voxels.voxel_down_sample(source, config.source_voxel)
    registration = kiss_registration.Registration(max_num_iterations=1, convergence_criterion=0.0, max_num_threads=config.threads)
    pose = np.eye(4)
    iterations = 0
    for iterations in range(1, config.kiss_iterations + 1):
        fitted = _about_z(registration.align_points_to_map(points, voxel_map, pose, config.max_correspondence,
                                                           config.kernel))
        step = np.linalg.inv(pose) @ fitted
        pose = fitted
        if np.linalg.norm(step[:3, 3]) + lever * abs(math.atan2(step[1, 0], step[0, 0])) < config.convergence:
            break
    return np.array([pose[0, 3], pose[1, 3], pose[2, 3], math.atan2(pose[1, 0], pose[0, 0])]), iterations


@dataclass(frozen=True)
class _Terms:
    """Normal distances of the points to the surface at an estimate and their Jacobian (rows where ``ok``)."""

    residual: FloatArray  # (k,)
    jacobian: FloatArray  # (k, 4): d residual / d (dx, dy, dz, yaw)
    lever_x: FloatArray  # (k,) turned offsets from the pivot
    lever_y: FloatArray
    total: int  # points with a surface sample


def _terms(surface: HeightMap, source: FloatArray, offsets: FloatArray, pivot: FloatArray, x: FloatArray,
           max_distance: float) -> _Terms:
    qx, qy = _rotate(x, offsets)
    h, gx, gy, ok = sample_surface(surface, qx + pivot[0] + x[0], qy + pivot[1] + x[1])
    inv = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
    residual = (source[:, 2] + x[2] - h) * inv
    total = int(np.count_nonzero(ok))
    ok &= np.abs(residual) < max_distance
    inv, gx, gy, qx, qy = inv[ok], gx[ok], gy[ok], qx[ok], qy[ok]
    jacobian = np.column_stack([-gx * inv, -gy * inv, inv, (gx * qy - gy * qx) * inv])
    return _Terms(residual[ok], jacobian, qx, qy, total)


def refine(surface: HeightMap, source: FloatArray, pivot: FloatArray, start: FloatArray,
           config: RelocalisationConfig, lever: float, basis: FloatArray | None = None) -> tuple[FloatArray, int, bool]:
    """Robust Gauss-Newton on the normal distances of ``source`` (site points) to ``surface``, from ``start``.

    Returns ``(dx, dy, dz, yaw)`` about ``pivot``, the iterations run and whether it converged.
    ``basis`` (4, m): the steps are confined to its columns' span (the directions the geometry
    observes; the others keep ``start``'s value) — the normal equations solved in those
    coordinates, not a full step projected afterwards.
    """
    basis = np.eye(4) if basis is None else basis
    x = np.array(start, dtype=float)
    offsets = source[:, :2] - pivot[:2]
    k2 = config.fine_kernel**2
    for iteration in range(1, config.fine_iterations + 1):
        terms = _terms(surface, source, offsets, pivot, x, config.fine_max_distance)
        if terms.residual.size < 4:
            return x, iteration, False
        weight = (k2 / (k2 + terms.residual**2)) ** 2  # Geman-McClure
        jacobian = terms.jacobian @ basis
        weighted = jacobian * weight[:, None]
        normal = weighted.T @ jacobian
        normal[np.diag_indices(len(normal))] += 1e-9 * np.trace(normal)
        step = basis @ -np.linalg.solve(normal, weighted.T @ terms.residual)
        x += step
        if np.linalg.norm(step[:3]) + lever * abs(step[3]) < config.convergence:
            return x, iteration, True
    return x, config.fine_iterations, False


def observability(terms: _Terms) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (ascending) and eigenvectors of the per-point information of x, y and yaw, z eliminated.

    ``terms`` are the inliers' rows: unit normals and ``(q x n)_z``, the latter divided by the
    rms lever arm ``L`` (so 1 rad of yaw counts as a shift of ``L``, and every eigenvalue is at
    most 1); the Schur complement removes what a shift in z could explain instead (on an
    inclined plane, a shift along it).
    """
    jacobian = terms.jacobian
    if len(jacobian) < 4:
        return np.zeros(3), np.eye(3)
    lever = float(np.sqrt(np.mean(terms.lever_x**2 + terms.lever_y**2)))
    scaled = jacobian / np.array([1.0, 1.0, 1.0, max(lever, 1e-6)])
    info = scaled.T @ scaled / len(scaled)
    keep = [0, 1, 3]
    schur = info[np.ix_(keep, keep)] - np.outer(info[keep, 2], info[2, keep]) / max(info[2, 2], 1e-12)
    return np.linalg.eigh(schur)


# ------------------------------------------------------------------ relocalisation


def relocalise(before: Sequence[LidarScan], after: Sequence[LidarScan], machine: Machine | None = None,
               surface: HeightMap | None = None,
               config: RelocalisationConfig | None = None) -> Relocalisation:
    """The correction to compose on top of the prior so that the ``after`` scans line up with ``before`` (and the map).

    ``before``: scans taken just before the move, posed correctly; ``after``: scans taken
    after it, posed from odometry (with the prior correction applied). ``machine`` enables
    body-box rejection (without it every point is taken as ground). ``surface``: the
    current elevation map, an extra target for the fine stage.
    """
    cfg = config or RelocalisationConfig()
    start = time.perf_counter()
    after = list(after)

    def odometry(reason: str, **fields: object) -> Relocalisation:
        defaults: dict[str, object] = dict(rms_m=math.nan, points=0, observability=(0.0, 0.0, 0.0), iterations=0)
        return Relocalisation(BaseCorrection(), "odometry", f"kept odometry: {reason}",
                              time_s=time.perf_counter() - start, **(defaults | fields))  # type: ignore[arg-type]

    if not after:
        return odometry("no scans after the move")
    target = ground_points(before, machine, cfg)
    source = ground_points(after, machine, cfg)
    if min(len(target), len(source)) < cfg.min_points:
        return odometry(f"too few ground points ({len(target)} before the move, {len(source)} after; "
                        f"{cfg.min_points} needed)", points=min(len(target), len(source)))
    pivot = np.mean([[s.base.x, s.base.y, s.base.z] for s in after], axis=0)
    lever = float(np.sqrt(np.mean(np.sum((source[:, :2] - pivot[:2]) ** 2, axis=1))))

    # coarse: KISS-ICP, projected onto x, y, z, yaw
    coarse, kiss_iterations = kiss_align(target - pivot, source - pivot, cfg, lever)

    # fine: point-to-surface on the before-points and the map's confident cells
    if surface is not None:
        target = np.vstack([target, map_points(surface, pivot, cfg.max_range, cfg.map_max_std)])
    plane = rasterise(target, cfg.surface_cell)
    fine = kiss_voxels.voxel_down_sample(source, cfg.fine_voxel)
    x, fine_iterations, converged = refine(plane, fine, pivot, coarse, cfg, lever)
    iterations = kiss_iterations + fine_iterations
    candidate = correction_of(x, pivot)

    # checks, at the fit: the inliers' residuals and information
    terms = _terms(plane, fine, fine[:, :2] - pivot[:2], pivot, x, cfg.inlier_distance)
    rms = float(np.sqrt(np.mean(terms.residual**2))) if terms.residual.size else math.nan
    share = terms.residual.size / max(terms.total, 1)
    values, vectors = observability(terms)
    eigen = (float(values[0]), float(values[1]), float(values[2]))
    shift, turn = math.hypot(x[0], x[1]), math.degrees(abs(x[3]))
    found = dict(rms_m=rms, points=terms.total, observability=eigen, iterations=iterations, inlier_share=share,
                 candidate=candidate)
    if terms.total < cfg.min_points:
        return odometry(f"too few points after the move fall on the ground seen before it ({terms.total}; "
                        f"{cfg.min_points} needed)", **found)
    weak = values < cfg.min_observability
    partial = ""
    if weak.all():
        return odometry(f"the ground seen is too smooth (flat or one plane) to fix the position: "
                        f"{_weakest(vectors[:, 0])} is not observable (information {values[0]:.2g} < "
                        f"{cfg.min_observability:.2g})", **found)
    if weak.any():
        # solution remapping: fit again with the steps confined to the directions the ground fixes; along the
        # others (a face uniform along y) odometry stands — its error there moves nothing the map can see
        basis = observable_basis(vectors[:, ~weak], lever)
        start_x = basis @ np.linalg.lstsq(basis * _scale(lever)[:, None], coarse * _scale(lever), rcond=None)[0]
        x, more, converged = refine(plane, fine, pivot, start_x, cfg, lever, basis)
        iterations += more
        candidate = correction_of(x, pivot)
        terms = _terms(plane, fine, fine[:, :2] - pivot[:2], pivot, x, cfg.inlier_distance)
        rms = float(np.sqrt(np.mean(terms.residual**2))) if terms.residual.size else math.nan
        share = terms.residual.size / max(terms.total, 1)
        shift, turn = math.hypot(x[0], x[1]), math.degrees(abs(x[3]))
        found.update(rms_m=rms, points=terms.total, iterations=iterations, inlier_share=share, candidate=candidate)
        kept = " and ".join(_weakest(vectors[:, i]) for i in np.flatnonzero(weak))
        partial = f"; {kept} kept from odometry (not observable: information {values[0]:.2g})"
    if not converged:
        return odometry(f"the registration did not converge in {cfg.fine_iterations} iterations", **found)
    if not rms <= cfg.max_rms or share < cfg.min_inlier_share:  # NaN: no inliers
        return odometry(f"poor fit (rms {100 * rms:.1f} cm, {100 * share:.0f} % inliers; limits "
                        f"{100 * cfg.max_rms:.1f} cm, {100 * cfg.min_inlier_share:.0f} %)", **found)
    if math.hypot(shift, x[2]) > cfg.max_translation or turn > cfg.max_yaw_deg:
        return odometry(f"implausible correction ({shift:.2f} m, {x[2]:+.2f} m in z, {turn:.1f} deg; limits "
                        f"{cfg.max_translation:.2f} m, {cfg.max_yaw_deg:.1f} deg)", **found)
    reason = (f"scan registration moved the crawler {shift:.2f} m and turned it {math.degrees(x[3]):+.2f} deg from "
              f"odometry (rms {100 * rms:.1f} cm, {100 * share:.0f} % inliers, {terms.total} points, "
              f"weakest direction {_weakest(vectors[:, 0])} at {values[0]:.2g}){partial}")
    method = "partial_registration" if partial else "scan_registration"
    return Relocalisation(candidate, method, reason, time_s=time.perf_counter() - start,
                          **found)  # type: ignore[arg-type]


def _scale(lever: float) -> FloatArray:
    """Per-parameter scale of (dx, dy, dz, yaw) in which the observability is measured (yaw as a shift at ``lever``)."""
    return np.array([1.0, 1.0, 1.0, max(lever, 1e-6)])


def observable_basis(vectors: FloatArray, lever: float) -> FloatArray:
    """(4, m + 1) directions in (dx, dy, dz, yaw) for observable eigenvectors ``vectors`` (3, m) of
    :func:`observability` (x, y, yaw at the lever arm), and z, which the ground always fixes."""
    directions = np.zeros((4, vectors.shape[1] + 1))
    directions[[0, 1, 3], :-1] = vectors / np.array([1.0, 1.0, max(lever, 1e-6)])[:, None]
    directions[2, -1] = 1.0
    return directions


def _weakest(vector: FloatArray) -> str:
    """Name of an (x, y, yaw) direction for the operator."""
    names = ("sliding along site x", "sliding along site y", "the heading")
    return names[int(np.argmax(np.abs(vector)))]
