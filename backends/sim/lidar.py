"""Rotating multi-beam LiDARs cast against the numpy height grid (not PyBullet).

A scan is an image of ``beams x columns`` rays (elevation x azimuth in the sensor
frame; the spin axis is the sensor's z). It is made in four vectorised passes:

1. **Find the visible surface per ray.** Grid vertices (cell centres, which lie on the
   bilinear surface) are projected into (beam, column) bins and the nearest vertex
   per bin is kept (``np.minimum.at``). Only blocks of 16 x 16 cells that can be in the
   field of view are projected, and far blocks are subsampled (stride 2, 4, 8) down to
   about one vertex per ``LOD_GAP`` columns — near the sensor every vertex counts, far
   away one column is many cells wide. Bins no vertex fell into take the vertex of the
   nearest filled bin along the same beam (up to ``MAX_GAP`` columns).
2. **Exact intersection.** Starting at that vertex's range, Newton steps on
   ``f(t) = z(t) - h(x(t), y(t))`` along the ray's own direction (at most
   ``NEWTON_STEPS``; most rays converge after two) give the intersection with the
   bilinear surface; rays that do not converge to within a millimetre return nothing
   (as real LiDARs drop returns).
3. **The machine itself.** Rays are intersected with the machine's body boxes (only
   rays within a box's outline in elevation and azimuth, and not already stopped nearer,
   are tested; boxes fixed to the sensor's own link are cached); a box nearer than the
   ground wins.
   This is real occlusion: about a third of the cabin LiDAR's rays hit the machine.
4. **Dust and dirt.** Rays through the dust cloud around a digging bucket, and through
   the stream of soil falling from a dumping bucket, return from inside it with a set
   probability. Then range noise, range limits, and points in the sensor frame.

A calibration checkerboard (``board``, :class:`~earthcut.backends.sim.board.PlacedBoard`) is
a thin plane within its outline; the nearest of board, ground and boxes wins, and its points
get the same range noise. Without it nothing changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.bodies import BoxSet
from earthcut.model.frames import Transform
from earthcut.model.machine_file import Lidar

from .board import PlacedBoard, ray_ranges
from .config import LidarSettings
from .terrain import Terrain

FloatArray = NDArray[np.float64]

BLOCK = 16  # cells per block side (divisible by the largest stride)
MAX_LEVEL = 3  # strides 1, 2, 4, 8
MAX_GAP = 6  # columns a bin may borrow its surface vertex from
LOD_GAP = 5.0  # columns between projected vertices that a block's stride may leave
NEWTON_STEPS = 5  # at most; most rays converge after two
TOLERANCE = 1e-3  # m, residual for a valid return


EDGE_SAMPLES = 9  # samples per box edge for footprint bounds
_CORNER_SIGNS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=float) * 2.0 - 1.0
_EDGES = np.array([(i, i | (1 << axis)) for i in range(8) for axis in range(3) if not i & (1 << axis)])


def _slabs(local_d: FloatArray, local_o: FloatArray, half: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Entry and exit distances of rays (directions in the box frame) through a box (slab test)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / local_d
        t1 = (-half - local_o) * inv
        t2 = (half - local_o) * inv
    lo = np.minimum(t1, t2)
    hi = np.maximum(t1, t2)
    t_near = np.maximum(np.maximum(lo[:, 0], lo[:, 1]), lo[:, 2])
    t_far = np.minimum(np.minimum(hi[:, 0], hi[:, 1]), hi[:, 2])
    return t_near, t_far


class TerrainBlocks:
    """Per-block height bounds of a terrain, kept current for view culling."""

    def __init__(self, terrain: Terrain):
        self.terrain = terrain
        self.block = block = BLOCK  # the LiDAR's vertex offsets are laid out for this block size
        self.nby = -(-terrain.ny // block)
        self.nbx = -(-terrain.nx // block)
        self.zmin = np.zeros((self.nby, self.nbx))
        self.zmax = np.zeros((self.nby, self.nbx))
        by, bx = np.mgrid[0:self.nby, 0:self.nbx]
        # block centres and horizontal half-diagonals (clipped blocks at the grid edge are smaller)
        iy0, ix0 = by * block, bx * block
        iy1 = np.minimum(iy0 + block, terrain.ny) - 1
        ix1 = np.minimum(ix0 + block, terrain.nx) - 1
        x0, y0 = terrain.centre(iy0, ix0)
        x1, y1 = terrain.centre(iy1, ix1)
        self.cx, self.cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        self.half_diag = 0.5 * np.hypot(x1 - x0, y1 - y0)
        terrain.subscribe("lidar_blocks", everything=True)
        self.update()

    def update(self) -> None:
        box = self.terrain.take("lidar_blocks")
        if box is None:
            return
        b = self.block
        by0, by1 = box[0] // b, -(-box[1] // b)
        bx0, bx1 = box[2] // b, -(-box[3] // b)
        sub = self.terrain.heights[by0 * b:by1 * b, bx0 * b:bx1 * b]
        pad = ((0, (by1 - by0) * b - sub.shape[0]), (0, (bx1 - bx0) * b - sub.shape[1]))
        if pad[0][1] or pad[1][1]:
            sub = np.pad(sub, pad, mode="edge")
        blocks = sub.reshape(by1 - by0, b, bx1 - bx0, b)
        self.zmin[by0:by1, bx0:bx1] = blocks.min(axis=(1, 3))
        self.zmax[by0:by1, bx0:bx1] = blocks.max(axis=(1, 3))


@dataclass(frozen=True)
class Scatterer:
    """A volume that returns some of the rays crossing it: a sphere (dust) or a box (falling soil)."""

    centre: FloatArray  # (3,) site frame
    fraction: float  # share of crossing rays that return from inside
    radius: float = 0.0  # sphere if > 0
    rotation: FloatArray | None = None  # box axes (columns), site frame
    half_extents: FloatArray | None = None


class LidarSensor:
    """One rotating LiDAR: its ray pattern and the scan renderer."""

    def __init__(self, name: str, spec: Lidar, settings: LidarSettings | None = None):
        settings = settings or LidarSettings()
        self.name = name
        self.beams = settings.beams or spec.beams
        self.columns = settings.columns or spec.columns
        self.rate = settings.rate or spec.rate
        self.min_range = spec.min_range
        self.max_range = settings.max_range or spec.max_range
        self.range_noise = spec.range_noise
        lo, hi = spec.vertical_fov
        self.elevations = np.linspace(lo, hi, self.beams) if self.beams > 1 else np.array([0.5 * (lo + hi)])
        self.beam_step = (hi - lo) / (self.beams - 1) if self.beams > 1 else max(hi - lo, math.radians(1.0))
        self.column_step = 2.0 * math.pi / self.columns
        self.azimuths = -math.pi + np.arange(self.columns) * self.column_step
        ce, se = np.cos(self.elevations)[:, None], np.sin(self.elevations)[:, None]
        ca, sa = np.cos(self.azimuths)[None, :], np.sin(self.azimuths)[None, :]
        self.directions = np.stack(np.broadcast_arrays(ce * ca, ce * sa, se), axis=-1)  # (B, C, 3) sensor frame
        self._flat_dirs = self.directions.reshape(-1, 3)
        self._dirs32 = self._flat_dirs.astype(np.float32)
        self._rigid_key: tuple[int, ...] | None = None
        self._rigid_ranges = np.zeros(0)
        self._cols = np.arange(self.columns)
        self._offsets = {}
        for level in range(MAX_LEVEL + 1):
            s = 1 << level
            oy, ox = np.mgrid[0:BLOCK:s, 0:BLOCK:s]
            self._offsets[level] = (oy.ravel(), ox.ravel())

    # ---------------------------------------------------------------- pass 1: visible vertex per bin

    def _candidate_vertices(self, terrain: Terrain, blocks: TerrainBlocks, origin: FloatArray,
                            rotation: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Row and column indices of the grid vertices worth projecting."""
        cz = 0.5 * (blocks.zmin + blocks.zmax)
        radius = np.hypot(blocks.half_diag, 0.5 * (blocks.zmax - blocks.zmin)) + 1e-6
        rel = np.stack([blocks.cx - origin[0], blocks.cy - origin[1], cz - origin[2]], axis=-1)
        local = rel @ rotation  # sensor frame
        dist = np.linalg.norm(local, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            elev = np.arcsin(np.clip(local[..., 2] / dist, -1.0, 1.0))
            spread = np.arcsin(np.clip(radius / dist, 0.0, 1.0))
        inside = dist <= radius
        near_edge = dist - radius
        lo, hi = self.elevations[0] - 0.5 * self.beam_step, self.elevations[-1] + 0.5 * self.beam_step
        keep = inside | ((near_edge <= self.max_range) & (elev + spread >= lo) & (elev - spread <= hi))
        # stride per block: about LOD_GAP columns between vertices at the block's nearest point
        spacing = np.maximum(near_edge, 1e-3) * self.column_step * LOD_GAP / terrain.cell
        level = np.clip(np.floor(np.log2(np.maximum(spacing, 1.0))), 0, MAX_LEVEL).astype(int)
        level[inside] = 0
        rows, cols = [], []
        nx, ny = terrain.nx, terrain.ny
        for lv in range(MAX_LEVEL + 1):
            by, bx = np.nonzero(keep & (level == lv))
            if by.size == 0:
                continue
            oy, ox = self._offsets[lv]
            iy = (by * BLOCK)[:, None] + oy[None, :]
            ix = (bx * BLOCK)[:, None] + ox[None, :]
            ok = (iy < ny) & (ix < nx)
            rows.append(iy[ok])
            cols.append(ix[ok])
        if not rows:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        return np.concatenate(rows), np.concatenate(cols)

    def _nearest_vertex(self, terrain: Terrain, iy: NDArray[np.intp], ix: NDArray[np.intp], origin: FloatArray,
                        rotation: FloatArray) -> NDArray[np.intp]:
        """Per bin: flat index of the nearest projected vertex (-1 if none)."""
        nx = terrain.nx
        flat = iy * nx + ix
        xs = (terrain.x_first - origin[0] + np.arange(terrain.nx) * terrain.cell).astype(np.float32)
        ys = (terrain.y_first - origin[1] + np.arange(terrain.ny) * terrain.cell).astype(np.float32)
        rel = np.empty((flat.size, 3), dtype=np.float32)
        rel[:, 0] = xs[ix]
        rel[:, 1] = ys[iy]
        rel[:, 2] = terrain.heights.ravel()[flat] - origin[2]
        local = rel @ rotation.astype(np.float32)
        x, y, z = local[:, 0], local[:, 1], local[:, 2]
        rho2 = x * x + y * y
        rng = np.sqrt(rho2 + z * z)
        elev = np.arctan2(z, np.sqrt(rho2))
        beam_f = (elev - np.float32(self.elevations[0])) * np.float32(1.0 / self.beam_step) + np.float32(0.5)
        beam = beam_f.astype(np.int32)  # truncation: beam_f >= 0 is checked below
        col_f = (np.arctan2(y, x) + np.float32(math.pi)) * np.float32(1.0 / self.column_step) + np.float32(0.5)
        col = col_f.astype(np.int32)
        col[col >= self.columns] -= self.columns
        ok = (beam_f >= 0.0) & (beam < self.beams) & (rng >= self.min_range) & (rng <= self.max_range)
        bins = beam[ok] * self.columns + col[ok]
        rng = rng[ok]
        best = np.full(self.beams * self.columns, np.inf, dtype=np.float32)
        np.minimum.at(best, bins, rng)
        winner = rng == best[bins]
        vid = np.full(self.beams * self.columns, -1, dtype=np.intp)
        vid[bins[winner]] = flat[ok][winner]
        return vid.reshape(self.beams, self.columns)

    def _fill_gaps(self, vid: NDArray[np.intp]) -> NDArray[np.intp]:
        """Empty bins borrow the vertex of the nearest filled bin along their beam (within MAX_GAP)."""
        filled = vid >= 0
        cols = self._cols[None, :]
        left = np.maximum.accumulate(np.where(filled, cols, -10 * self.columns), axis=1)
        right = np.minimum.accumulate(np.where(filled, cols, 10 * self.columns)[:, ::-1], axis=1)[:, ::-1]
        gap_l, gap_r = cols - left, right - cols
        src = np.where(gap_l <= gap_r, left, right)
        gap = np.minimum(gap_l, gap_r)
        usable = ~filled & (gap <= MAX_GAP)
        out = vid.copy()
        rows = np.nonzero(usable)
        out[rows] = vid[rows[0], src[rows]]
        return out

    # ---------------------------------------------------------------- pass 2: exact intersection

    def _intersect(self, terrain: Terrain, vid: FloatArray, origin: FloatArray, rotation: FloatArray,
                   skip: NDArray[np.bool_] | None = None) -> FloatArray:
        """Ranges of all rays, by flat ray id (inf where a bin has no vertex or the ray did not converge).

        ``skip`` marks rays known to hit the sensor's own link first (not intersected).
        """
        has = vid.ravel() >= 0
        rays = np.flatnonzero(has if skip is None else has & ~skip)
        ranges = np.full(self.beams * self.columns, np.inf)
        if rays.size == 0:
            return ranges
        v = vid.ravel()[rays]
        iy = v // terrain.nx
        ix = v - iy * terrain.nx
        vx, vy = terrain.centre(iy, ix)
        d = self._flat_dirs[rays] @ rotation.T  # site frame
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        # start at the range of the bin's vertex: it lies on the surface, next to the ray
        rx, ry, rz = vx - origin[0], vy - origin[1], terrain.heights.ravel()[v] - origin[2]
        t = np.sqrt(rx * rx + ry * ry + rz * rz)
        active = np.arange(rays.size)
        for _ in range(NEWTON_STEPS + 1):
            ta = t[active]
            px, py = origin[0] + ta * dx[active], origin[1] + ta * dy[active]
            h, hx, hy = terrain.sample_grad(px, py)
            f = origin[2] + ta * dz[active] - h
            done = np.abs(f) < TOLERANCE
            good = done & (ta > 0.0) & terrain.inside(px, py)
            ranges[rays[active[good]]] = ta[good]
            active, f, hx, hy = active[~done], f[~done], hx[~done], hy[~done]
            if active.size == 0:
                break
            fp = dz[active] - hx * dx[active] - hy * dy[active]
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.where(fp < -1e-6, f / fp, 0.0)
            t[active] -= np.minimum(np.maximum(step, -2.0), 2.0)
        return ranges

    # ---------------------------------------------------------------- pass 3 and 4: boxes and scatterers

    def _cone_rays(self, centre: FloatArray, radius: float) -> NDArray[np.intp] | None:
        """Flat ids of rays that can pass within ``radius`` of ``centre`` (sensor frame); None = all."""
        dist = float(np.linalg.norm(centre))
        if dist <= radius * 1.01:
            return None
        spread = math.asin(radius / dist)
        elev = math.asin(centre[2] / dist)
        b0 = max(int(math.floor((elev - spread - self.elevations[0]) / self.beam_step)), 0)
        b1 = min(int(math.ceil((elev + spread - self.elevations[0]) / self.beam_step)), self.beams - 1)
        if b1 < b0:
            return np.zeros(0, dtype=np.intp)
        if abs(elev) + spread >= 0.5 * math.pi - 1e-3:
            cols = self._cols
        else:
            half = math.asin(min(1.0, math.sin(spread) / math.cos(elev)))
            if half >= math.pi - self.column_step:
                cols = self._cols
            else:
                az = math.atan2(centre[1], centre[0])
                c0 = int(math.floor((az - half + math.pi) / self.column_step))
                c1 = int(math.ceil((az + half + math.pi) / self.column_step))
                cols = np.arange(c0, c1 + 1) % self.columns
        beams = np.arange(b0, b1 + 1)
        return (beams[:, None] * self.columns + cols[None, :]).ravel()

    def _box_hits(self, ranges: FloatArray, boxes: BoxSet, origin: FloatArray, rotation: FloatArray,
                  rigid: tuple[int, ...] = ()) -> None:
        """Lower ``ranges`` where a body box is nearer (in place).

        Boxes in ``rigid`` are fixed to the sensor's own link: their hits are the same
        every scan, so they are computed once and reused.
        """
        centres = (boxes.centres - origin) @ rotation  # sensor frame
        axes = np.einsum("ji,bjk->bik", rotation, boxes.rotations)  # box axes in the sensor frame
        if rigid:
            np.minimum(ranges, self._rigid(boxes, origin, rotation, rigid), out=ranges)
        self._box_loop(ranges, boxes, centres, axes, tuple(b for b in range(len(boxes.names)) if b not in rigid))

    def _rigid(self, boxes: BoxSet, origin: FloatArray, rotation: FloatArray, rigid: tuple[int, ...]) -> FloatArray:
        """Ranges to the boxes fixed to the sensor's link (computed on first use)."""
        if self._rigid_key != rigid:
            centres = (boxes.centres - origin) @ rotation
            axes = np.einsum("ji,bjk->bik", rotation, boxes.rotations)
            static = np.full(self.beams * self.columns, np.inf)
            self._box_loop(static, boxes, centres, axes, rigid)
            self._rigid_key, self._rigid_ranges = rigid, static
        return self._rigid_ranges

    def _box_loop(self, ranges: FloatArray, boxes: BoxSet, centres: FloatArray, axes: FloatArray,
                  which: tuple[int, ...]) -> None:
        if not which:
            return
        index = np.array(which)
        footprints = self._footprints(centres[index], axes[index], boxes.half_extents[index])
        for b, rays in zip(which, footprints):
            half = boxes.half_extents[b]
            local_o = -centres[b] @ axes[b]
            if np.all(np.abs(local_o) <= half):
                continue  # the sensor sits inside this box's bounds: it cannot see it
            if rays is not None and rays.size == 0:
                continue
            # rays already stopped nearer than the box cannot reach it
            near = float(np.linalg.norm(np.maximum(np.abs(local_o) - half, 0.0)))
            rays = np.flatnonzero(ranges > near) if rays is None else rays[ranges[rays] > near]
            if rays.size == 0:
                continue
            t_near, t_far = _slabs(self._dirs32[rays] @ axes[b].astype(np.float32), local_o.astype(np.float32),
                                   half.astype(np.float32))
            hit = (t_far >= t_near) & (t_near > 0.0)
            idx = rays[hit]
            ranges[idx] = np.minimum(ranges[idx], t_near[hit])

    def _footprints(self, centres: FloatArray, axes: FloatArray, halves: FloatArray) -> list[NDArray[np.intp] | None]:
        """Rays that can hit each box (sensor frame), from the box's outline in (elevation, azimuth).

        The outline is sampled along the twelve edges (great-circle arcs between corner
        directions bulge by less than the one-beam, one-column margin at this sampling).
        None means every ray (the box surrounds the spin axis or the sensor).
        """
        t = np.linspace(0.0, 1.0, EDGE_SAMPLES)
        a, b = _CORNER_SIGNS[_EDGES[:, 0]], _CORNER_SIGNS[_EDGES[:, 1]]  # (12, 3) unit-cube corners
        unit = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 3)  # (12 S, 3)
        points = centres[:, None, :] + np.einsum("bij,bkj->bki", axes, unit[None, :, :] * halves[:, None, :])
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        rho = np.hypot(x, y)
        elev = np.arctan2(z, rho)
        az = np.arctan2(y, x)
        out: list[NDArray[np.intp] | None] = []
        e0 = self.elevations[0]
        for k in range(centres.shape[0]):
            b0 = max(int(math.floor((elev[k].min() - e0) / self.beam_step)) - 1, 0)
            b1 = min(int(math.ceil((elev[k].max() - e0) / self.beam_step)) + 1, self.beams - 1)
            if b1 < b0:
                out.append(np.zeros(0, dtype=np.intp))
                continue
            # the box's azimuth span: the complement of the largest gap between sample azimuths
            ring = np.sort(az[k])
            gaps = np.diff(np.concatenate([ring, ring[:1] + 2.0 * math.pi]))
            widest = int(np.argmax(gaps))
            if gaps[widest] < math.pi / 2 or rho[k].min() < 1e-3:
                out.append(None if b0 == 0 and b1 == self.beams - 1 else self._beam_rows(b0, b1, self._cols))
                continue
            start = ring[(widest + 1) % ring.size]
            span = 2.0 * math.pi - gaps[widest]
            c0 = int(math.floor((start + math.pi) / self.column_step)) - 1
            c1 = int(math.ceil((start + span + math.pi) / self.column_step)) + 1
            out.append(self._beam_rows(b0, b1, np.arange(c0, c1 + 1) % self.columns))
        return out

    def _beam_rows(self, b0: int, b1: int, cols: NDArray[np.intp]) -> NDArray[np.intp]:
        return (np.arange(b0, b1 + 1)[:, None] * self.columns + cols[None, :]).ravel()

    def _scatter(self, ranges: FloatArray, scatterer: Scatterer, origin: FloatArray, rotation: FloatArray,
                 rng: np.random.Generator) -> None:
        """Some rays crossing a dust cloud or soil stream return from inside it (in place)."""
        centre = (scatterer.centre - origin) @ rotation
        if scatterer.radius > 0.0:
            reach = scatterer.radius
        else:
            reach = float(np.linalg.norm(scatterer.half_extents))
        rays = self._cone_rays(centre, reach)
        if rays is not None and rays.size == 0:
            return
        if rays is None:
            rays = np.arange(ranges.size)
        dirs = self._flat_dirs[rays]
        if scatterer.radius > 0.0:
            tc = dirs @ centre
            miss2 = float(centre @ centre) - tc * tc
            crossing = miss2 < scatterer.radius**2
            chord = np.sqrt(np.maximum(scatterer.radius**2 - miss2, 0.0))
            t_in, t_out = tc - chord, tc + chord
        else:
            axes = rotation.T @ scatterer.rotation
            t_in, t_out = _slabs(dirs @ axes, -centre @ axes, scatterer.half_extents)
            crossing = t_out >= t_in
        t_in = np.maximum(t_in, self.min_range)
        crossing &= (t_out > t_in) & (t_in < ranges[rays])
        chosen = crossing & (rng.random(rays.size) < scatterer.fraction)
        if not chosen.any():
            return
        t_hit = t_in[chosen] + rng.random(int(chosen.sum())) * (np.minimum(t_out, ranges[rays])[chosen] - t_in[chosen])
        ranges[rays[chosen]] = t_hit

    # ---------------------------------------------------------------- the scan

    def scan(self, terrain: Terrain, blocks: TerrainBlocks, pose: Transform, boxes: BoxSet | None,
             rng: np.random.Generator, noise_scale: float = 1.0,
             scatterers: tuple[Scatterer, ...] = (), rigid_boxes: tuple[int, ...] = (),
             board: PlacedBoard | None = None) -> FloatArray:
        """One revolution from ``pose`` (sensor -> site): points (N, 3) in the sensor frame (``board``: a
        checkerboard held in view, a thin plane)."""
        blocks.update()
        origin = np.asarray(pose.translation, dtype=float)
        rotation = np.asarray(pose.rotation, dtype=float)
        iy, ix = self._candidate_vertices(terrain, blocks, origin, rotation)
        vid = self._nearest_vertex(terrain, iy, ix, origin, rotation)
        vid = self._fill_gaps(vid)
        occluded = None
        if boxes is not None and rigid_boxes:
            occluded = self._rigid(boxes, origin, rotation, rigid_boxes) < np.inf
        ranges = self._intersect(terrain, vid, origin, rotation, skip=occluded)
        if boxes is not None:
            self._box_hits(ranges, boxes, origin, rotation, rigid_boxes)
        if board is not None:
            np.minimum(ranges, ray_ranges(board, pose, self._flat_dirs), out=ranges)
        for scatterer in scatterers:
            self._scatter(ranges, scatterer, origin, rotation, rng)
        sigma = self.range_noise * noise_scale
        valid = np.flatnonzero(np.isfinite(ranges))
        r = ranges[valid]
        if sigma > 0.0:
            r = r + sigma * rng.standard_normal(r.size, dtype=np.float32)
        keep = (r >= self.min_range) & (r <= self.max_range)
        return self._flat_dirs[valid[keep]] * r[keep, None]
