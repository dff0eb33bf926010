"""Clearance of the machine above the elevation map, in numpy, for the A* phases.

The ground is resampled around the swing axis into *columns*, one per lattice swing
angle: for each radius bin and each part of the arm (boom, stick, bucket) the
highest ground across that part's width, and for the swinging upper structure the
highest ground under its footprint. A configuration's clearance is then the lowest
height of its sample points (box edges of boom and stick, the bucket shell) above
the column value of their radius bin — a gather per point instead of a geometry
query. Columns are built lazily, so a search pays only for the swing angles it
visits, and the field of a changed map (:meth:`CollisionField.with_heights`) takes
over the columns the change cannot reach. Unobserved cells count as the nearest
observed height plus a margin.
"""

from __future__ import annotations

import copy

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.lazy import lazy_module

from .arm import PARTS, ArmModel, ArmPose

ndimage = lazy_module("scipy.ndimage")  # imported on first use: a mission check never loads it (model/lazy.py)

FloatArray = NDArray[np.float64]


def filled_heights(current: HeightMap, unknown_margin: float) -> FloatArray | None:
    """Heights with unobserved cells replaced by the nearest observed height + ``unknown_margin``.

    None when nothing at all is observed.
    """
    heights = np.array(current.heights, dtype=float)
    known = current.known()
    if known.all():
        return heights
    if not known.any():
        return None
    _, (iy, ix) = ndimage.distance_transform_edt(~known, return_indices=True)
    filled = heights[iy, ix] + unknown_margin
    return np.where(known, heights, filled)


def clear_footprint(heights: FloatArray, grid: GridSpec, base: BasePose, length: float, width: float,
                    margin: float) -> FloatArray:
    """Heights with the cells under the crawler (``length`` x ``width`` at the base pose, ``margin`` around it)
    set to the ground it stands on, ``base.z``.

    Nothing but the machine is there; what the map shows there (ghost cells of the tracks that
    the mapper's self-filter missed) would otherwise be spread under the house by the
    collision field and block every plan at its start. A copy when anything changes.
    """
    half = np.array([length, width]) / 2.0 + margin
    reach = float(np.hypot(*half))
    (x0, y0), cell = grid.origin, grid.cell
    ny, nx = grid.shape
    ix = slice(max(int(np.floor((base.x - reach - x0) / cell)), 0), min(int(np.ceil((base.x + reach - x0) / cell)), nx))
    iy = slice(max(int(np.floor((base.y - reach - y0) / cell)), 0), min(int(np.ceil((base.y + reach - y0) / cell)), ny))
    if ix.start >= ix.stop or iy.start >= iy.stop:
        return heights
    cx = x0 + (np.arange(ix.start, ix.stop) + 0.5) * cell - base.x
    cy = y0 + (np.arange(iy.start, iy.stop) + 0.5) * cell - base.y
    c, s = np.cos(base.yaw), np.sin(base.yaw)
    along = c * cx[None, :] + s * cy[:, None]  # cell centres in the crawler frame
    across = -s * cx[None, :] + c * cy[:, None]
    inside = (np.abs(along) <= half[0]) & (np.abs(across) <= half[1])
    if not inside.any():
        return heights
    out = np.array(heights, dtype=float)
    window = out[iy, ix]
    window[inside] = base.z
    return out


def sample_clamped(grid: GridSpec, values: FloatArray, x: FloatArray, y: FloatArray) -> FloatArray:
    """Bilinear heights at site points; points off the grid take the nearest border value."""
    ny, nx = grid.shape
    fx = np.clip((x - grid.origin[0]) / grid.cell - 0.5, 0.0, nx - 1.0)
    fy = np.clip((y - grid.origin[1]) / grid.cell - 0.5, 0.0, ny - 1.0)
    x0 = np.minimum(fx.astype(np.intp), max(nx - 2, 0))
    y0 = np.minimum(fy.astype(np.intp), max(ny - 2, 0))
    tx, ty = fx - x0, fy - y0
    # flat gathers of the four corners (cheaper than 2-D fancy indexing; the same values)
    flat = np.ravel(values)
    i00 = y0 * nx + x0
    dx = np.minimum(x0 + 1, nx - 1) - x0
    dy = (np.minimum(y0 + 1, ny - 1) - y0) * nx
    sx, sy = 1 - tx, 1 - ty
    return flat[i00] * sx * sy + flat[i00 + dx] * tx * sy + flat[i00 + dy] * sx * ty + flat[i00 + dy + dx] * tx * ty


def _sample_clamped_into(grid: GridSpec, values: FloatArray, x: FloatArray, y: FloatArray) -> FloatArray:
    """:func:`sample_clamped` for the column builds: the same values bit for bit (the same operations in the
    same order), computed in place in ``x`` and ``y`` (overwritten) on a grid of at least 2 x 2 cells.

    There the corner offsets are always one cell (``dx = 1``, ``dy = nx``), so the four corners are gathered
    from shifted views with one index array; with few temporaries this is several times faster on the
    hundreds of thousands of points a search's columns sample.
    """
    ny, nx = grid.shape
    if nx < 2 or ny < 2:
        return sample_clamped(grid, values, x, y)
    (x0, y0), cell = grid.origin, grid.cell
    fx, fy = x, y
    for f, origin, n in ((fx, x0, nx), (fy, y0, ny)):
        f -= origin
        f /= cell
        f -= 0.5
        np.maximum(f, 0.0, out=f)
        np.minimum(f, n - 1.0, out=f)
    ix = np.minimum(fx.astype(np.intp), nx - 2)
    index = np.minimum(fy.astype(np.intp), ny - 2)
    tx, ty = np.subtract(fx, ix, out=fx), np.subtract(fy, index, out=fy)
    index *= nx
    index += ix
    sx, sy = 1 - tx, 1 - ty
    flat = np.ravel(values)
    out = np.take(flat, index)
    out *= sx
    out *= sy
    corner = np.take(flat[1:], index)
    corner *= tx
    corner *= sy
    out += corner
    np.take(flat[nx:], index, out=corner)
    corner *= sx
    corner *= ty
    out += corner
    np.take(flat[nx + 1:], index, out=corner)
    corner *= tx
    corner *= ty
    out += corner
    return out


class CollisionField:
    """Polar ground columns around one base pose, on a swing lattice ``swing0 + k dswing``."""

    def __init__(self, grid: GridSpec, heights: FloatArray, base: BasePose, arm: ArmModel, swing0: float,
                 dswing: float, r_max: float = 13.5, dr: float = 0.1, lateral_spacing: float = 0.25):
        self.grid, self.heights, self.base, self.arm = grid, heights, base, arm
        self.swing0, self.dswing, self.dr = float(swing0), float(dswing), float(dr)
        self.n_bins = int(np.ceil(r_max / dr))
        self.radii = np.arange(2 * self.n_bins + 1) * (dr / 2.0)
        self.lateral = []
        for part in PARTS:
            h = arm.half_width[part]
            n = max(int(np.ceil(2.0 * h / lateral_spacing)) + 1, 3)
            self.lateral.append(np.linspace(-h, h, n) + arm.machine.spec.arm_offset)
        house = arm.house
        hr = np.arange(house.r_range[0], house.r_range[1] + 1e-9, lateral_spacing)
        hy = np.arange(house.y_range[0], house.y_range[1] + 1e-9, lateral_spacing)
        self.house_r, self.house_y = (a.ravel() for a in np.meshgrid(hr, hy))
        self.house_bottom = house.bottom
        #: part index (into :data:`PARTS`) of each sample point of :meth:`points_of`
        counts = [len(arm.outline_local) if part == "bucket" else len(arm.link_points[part]) for part in PARTS]
        self.point_part = np.repeat(np.arange(len(PARTS)), counts)
        self._columns: dict[int, FloatArray] = {}
        self._house: dict[int, float] = {}

    def with_heights(self, heights: FloatArray) -> "CollisionField":
        """The field of other heights on the same grid and lattice (e.g. the map with a cut applied).

        Columns already built here whose samples cannot reach a changed cell are taken over as
        they are: a cut changes the ground in one lane, and every other swing angle of the
        sweep to the dump would otherwise be resampled from the same heights.
        """
        other = copy.copy(self)
        other.heights = heights
        other._columns, other._house = {}, {}
        changed = heights != self.heights
        if not changed.any():
            other._columns, other._house = dict(self._columns), dict(self._house)
            return other
        iy, ix = np.nonzero(changed)
        ny, nx = self.grid.shape
        if ix.min() <= 1 or iy.min() <= 1 or ix.max() >= nx - 2 or iy.max() >= ny - 2:
            return other  # points off the grid take border values: no cheap bound, nothing taken over
        # a bilinear sample reads the cells around it: it sees a changed cell only if it lies within a
        # cell of the changed cells' centres (a little more here)
        (x0, y0), cell = self.grid.origin, self.grid.cell
        box = (x0 + (ix.min() - 0.51) * cell, x0 + (ix.max() + 1.51) * cell,
               y0 + (iy.min() - 0.51) * cell, y0 + (iy.max() + 1.51) * cell)
        along = (min(0.0, float(self.house_r.min())), max(float(self.radii[-1]), float(self.house_r.max())))
        across = (min(float(self.house_y.min()), min(float(lat.min()) for lat in self.lateral)),
                  max(float(self.house_y.max()), max(float(lat.max()) for lat in self.lateral)))
        for k in self._columns.keys() | self._house.keys():
            if _disjoint(box, self.base, self.base.yaw + self.swing0 + k * self.dswing, along, across):
                if k in self._columns:
                    other._columns[k] = self._columns[k]
                if k in self._house:
                    other._house[k] = self._house[k]
        return other

    # ------------------------------------------------------------------ columns

    def _site(self, heading: float | FloatArray, r: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Site coordinates of column-frame points ``(r, y)`` at ``heading`` (arrays broadcast)."""
        c, s = np.cos(heading), np.sin(heading)
        return self.base.x + c * r - s * y, self.base.y + s * r + c * y

    def column(self, k: int) -> FloatArray:
        """Highest ground per part and radius bin at swing index ``k``: ``(3, n_bins)``, plane heights."""
        col = self._columns.get(k)
        if col is None:
            heading = self.base.yaw + self.swing0 + k * self.dswing
            col = np.empty((len(PARTS), self.n_bins))
            for i, lateral in enumerate(self.lateral):
                x, y = self._site(heading, self.radii[:, None], lateral[None, :])
                h = sample_clamped(self.grid, self.heights, x, y).max(axis=1) - self.base.z
                col[i] = np.maximum(np.maximum(h[0:-1:2], h[1::2]), h[2::2])
            self._columns[k] = col
        return col

    def house_clearance(self, k: int) -> float:
        """Height of the upper structure's underside above the highest ground under it at swing index ``k``."""
        value = self._house.get(k)
        if value is None:
            heading = self.base.yaw + self.swing0 + k * self.dswing
            x, y = self._site(heading, self.house_r, self.house_y)
            value = self.house_bottom - float(sample_clamped(self.grid, self.heights, x, y).max() - self.base.z)
            self._house[k] = value
        return value

    def _tables(self, keys: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
        """Columns ``(U, 3, n_bins)`` and house clearances ``(U,)`` of swing indices ``keys``."""
        self._build([int(k) for k in keys])
        return (np.stack([self._columns[int(k)] for k in keys]),
                np.array([self._house[int(k)] for k in keys]))

    def _build(self, keys: list[int]) -> None:
        """Columns and house clearances of all swing indices ``keys`` not built yet, in one vectorised pass.

        The same per-sample arithmetic as :meth:`column` and :meth:`house_clearance`, so the values are
        identical; batching (and sampling in place, :func:`_sample_clamped_into`) only saves numpy overhead
        (a search visits dozens of columns).
        """
        cols = sorted({k for k in keys if k not in self._columns})
        if cols:
            heading = (self.base.yaw + self.swing0 + np.array(cols, dtype=float) * self.dswing)[None, :, None]
            out = np.empty((len(cols), len(PARTS), self.n_bins))
            for i, lateral in enumerate(self.lateral):
                # lateral samples first: the maximum across the width is then one over contiguous slabs
                x, y = self._site(heading, self.radii[None, None, :], lateral[:, None, None])
                h = _sample_clamped_into(self.grid, self.heights, x, y).max(axis=0) - self.base.z
                out[:, i] = np.maximum(np.maximum(h[:, 0:-1:2], h[:, 1::2]), h[:, 2::2])
            for k, col in zip(cols, out):
                self._columns[k] = col
        houses = sorted({k for k in keys if k not in self._house})
        if houses:
            heading = (self.base.yaw + self.swing0 + np.array(houses, dtype=float) * self.dswing)[:, None]
            x, y = self._site(heading, self.house_r[None, :], self.house_y[None, :])
            ground = _sample_clamped_into(self.grid, self.heights, x, y).max(axis=1) - self.base.z
            for k, g in zip(houses, ground.tolist()):
                self._house[k] = self.house_bottom - g

    def _bin(self, r: FloatArray) -> NDArray[np.intp]:
        """Radius bin of arm-plane radii (clamped to the field)."""
        return np.minimum((np.maximum(r, 0.0) * (1.0 / self.dr)).astype(np.intp), self.n_bins - 1)

    def points_of(self, pose: ArmPose) -> tuple[FloatArray, FloatArray]:
        """Sample points ``(r, z)`` of all parts, ``(N, P)`` each, in the order of :attr:`point_part`."""
        parts = [self.arm.part_points(pose, part) for part in PARTS]
        return np.concatenate([r for r, _ in parts], axis=1), np.concatenate([z for _, z in parts], axis=1)

    def clearance_of_points(self, swing_index: NDArray[np.intp], r: FloatArray, z: FloatArray) -> FloatArray:
        """:meth:`clearance` for integer swing indices and points from :meth:`points_of`: one gather."""
        keys, rows = np.unique(swing_index, return_inverse=True)
        table, house = self._tables(keys)
        ground = table[rows[:, None], self.point_part[None, :], self._bin(r)]
        return np.minimum(house[rows], (z - ground).min(axis=1))

    def point_bins(self, r: FloatArray) -> NDArray[np.intp]:
        """Flat column indices ``part * n_bins + bin`` of points from :meth:`points_of`, ``(N, P)``.

        Fixed per arm configuration, so a search computes them once per cylinder node and reuses them
        at every swing angle (:meth:`clearance_of_bins`).
        """
        return self.point_part[None, :] * self.n_bins + self._bin(r)

    def clearance_of_bins(self, swing_index: NDArray[np.intp], bins: NDArray[np.intp], z: FloatArray) -> FloatArray:
        """:meth:`clearance_of_points` for points given by :meth:`point_bins` and heights ``z``: one flat gather."""
        keys, rows = np.unique(swing_index, return_inverse=True)
        table, house = self._tables(keys)
        flat = bins + (rows * (len(PARTS) * self.n_bins))[:, None]
        return np.minimum(house[rows], (z - np.take(table, flat)).min(axis=1))

    def clears_bins(self, swing_index: NDArray[np.intp], node: NDArray[np.intp], bins: NDArray[np.intp],
                    z: FloatArray, z_low: FloatArray, margin: FloatArray) -> NDArray[np.bool_]:
        """Whether :meth:`clearance_of_bins` ``>= margin``, decided exactly but gathering only where needed.

        ``bins``, ``z`` ``(M, P)`` and ``z_low`` ``(M, 3)`` (each part's lowest sample point) are per arm
        pose; configuration ``i`` has swing index ``swing_index[i]`` and arm pose ``node[i]``. A part clears its column's highest ground by
        at least ``z_low - max(column)``, so configurations whose bound already reaches the margin are free
        without the per-point gather; the rest get the full check. Same answers, far fewer gathers away from
        obstacles.
        """
        keys, rows = np.unique(swing_index, return_inverse=True)
        table, house = self._tables(keys)
        bound = np.minimum(house[rows], (z_low[node] - table.max(axis=2)[rows]).min(axis=1))
        ok = bound >= margin
        todo = np.flatnonzero(~ok)
        if todo.size:
            flat = bins[node[todo]] + (rows[todo] * (len(PARTS) * self.n_bins))[:, None]
            clear = np.minimum(house[rows[todo]], (z[node[todo]] - np.take(table, flat)).min(axis=1))
            ok[todo] = clear >= margin[todo]
        return ok

    def swing_index(self, swing: FloatArray) -> FloatArray:
        return (np.asarray(swing, dtype=float) - self.swing0) / self.dswing

    # ------------------------------------------------------------------ clearance

    def clearance(self, swing_index: FloatArray, pose: ArmPose) -> FloatArray:
        """Lowest clearance of the machine above the ground, per configuration.

        ``swing_index`` may be fractional: the two neighbouring columns are both checked.
        """
        f = np.asarray(swing_index, dtype=float)
        lo = np.floor(f + 1e-9).astype(np.intp)
        hi = np.ceil(f - 1e-9).astype(np.intp)
        keys = np.unique(np.concatenate([lo, hi]))
        table, house = self._tables(keys)
        rows_lo, rows_hi = np.searchsorted(keys, lo), np.searchsorted(keys, hi)
        on_lattice = np.array_equal(lo, hi)  # lattice swing angles: one column per configuration
        clear = house[rows_lo] if on_lattice else np.minimum(house[rows_lo], house[rows_hi])
        for i, part in enumerate(PARTS):
            r, z = self.arm.part_points(pose, part)
            b = self._bin(r)
            ground = table[rows_lo[:, None], i, b]
            if not on_lattice:
                ground = np.maximum(ground, table[rows_hi[:, None], i, b])
            clear = np.minimum(clear, (z - ground).min(axis=1))
        return clear


def _disjoint(box: tuple[float, float, float, float], base: BasePose, heading: float, along: tuple[float, float],
              across: tuple[float, float]) -> bool:
    """Whether a site box ``(x0, x1, y0, y1)`` and the rectangle ``along`` x ``across`` of the column frame at
    ``heading`` (origin at the swing axis) are disjoint: one of the four axes separates them."""
    c, s = np.cos(heading), np.sin(heading)
    bx = np.array([box[0], box[1], box[1], box[0]]) - base.x
    by = np.array([box[2], box[2], box[3], box[3]]) - base.y
    u, v = c * bx + s * by, -s * bx + c * by  # the box's corners in the column frame
    if u.max() < along[0] or u.min() > along[1] or v.max() < across[0] or v.min() > across[1]:
        return True
    ra = np.array([along[0], along[1], along[1], along[0]])
    ry = np.array([across[0], across[0], across[1], across[1]])
    x, y = base.x + c * ra - s * ry, base.y + s * ra + c * ry  # the rectangle's corners on the site
    return bool(x.max() < box[0] or x.min() > box[1] or y.max() < box[2] or y.min() > box[3])
