"""Oriented boxes enclosing the machine's parts at a configuration.

The landscape estimator drops LiDAR points that fall inside any box (the machine
seeing itself); the planners check the boxes against the height grid; the
simulator's LiDAR sees them as obstacles. Boxes come from the machine file: boxes
fixed to the crawler or upper structure, and boxes around segments of the boom,
stick and bucket drawn at the reference pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frames import Transform, rot_y
from .geometry import ArmGeometry
from .machine_file import BoxBody, MachineSpec, SegmentBody

FloatArray = NDArray[np.float64]

# Unit-cube corners in the order (x, y, z) bits.
_CORNERS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=float) * 2.0 - 1.0


@dataclass(frozen=True)
class BoxSet:
    """A batch of oriented boxes in one frame (usually the site frame)."""

    names: tuple[str, ...]
    centres: FloatArray  # (..., B, 3)
    rotations: FloatArray  # (..., B, 3, 3); columns are the box axes
    half_extents: FloatArray  # (B, 3)

    def corners(self) -> FloatArray:
        """Box corners, (..., B, 8, 3)."""
        offsets = _CORNERS * self.half_extents[:, None, :]  # (B, 8, 3)
        return np.einsum("...bij,bkj->...bki", self.rotations, offsets) + self.centres[..., None, :]

    def bounds(self, margin: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounds ``(lo, hi)`` of each box grown by ``margin``, each ``(..., B, 3)``."""
        reach = (np.abs(self.rotations) @ (self.half_extents + margin)[..., None])[..., 0]
        return self.centres - reach, self.centres + reach

    def contains(self, points: ArrayLike, margin: float = 0.0, raster: float = 0.25) -> NDArray[np.bool_]:
        """Which points (N, 3) lie inside any box grown by ``margin`` (single configuration).

        Most points of a LiDAR scan are far from the machine, and those near it lie under
        only one or two boxes, so the exact box-frame test runs only on candidates that
        pass two cheap pre-checks: inside the boxes' common axis-aligned bounds, then
        within the height span of the boxes over a coarse 2D raster of their footprints —
        and each candidate meets the exact test only of the boxes whose footprint covers
        its raster cell. About 4x faster than testing every point against every box's
        bounds.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        x, y, z = np.ascontiguousarray(points.T)  # coordinate rows: comparisons on contiguous data
        return self.contains_xyz(x, y, z, margin, raster)

    def contains_xyz(self, x: FloatArray, y: FloatArray, z: FloatArray, margin: float = 0.0,
                     raster: float = 0.25) -> NDArray[np.bool_]:
        """:meth:`contains` for points given as coordinate arrays (what a point-cloud pipeline holds)."""
        if self.centres.ndim != 2:
            raise ValueError("contains() takes the boxes of one configuration")
        if len(self.names) > 64:
            raise ValueError("the footprint raster tracks at most 64 boxes")
        inside = np.zeros(len(x), dtype=bool)
        lo, hi = self.bounds(margin)
        glo, ghi = lo.min(axis=0), hi.max(axis=0)
        candidates = np.flatnonzero((x >= glo[0]) & (x <= ghi[0]) & (y >= glo[1]) & (y <= ghi[1])
                                    & (z >= glo[2]) & (z <= ghi[2]))
        if candidates.size == 0:
            return inside
        # footprint raster: which boxes cover each cell (bit b for box b), and their height span there
        shape = (int((ghi[1] - glo[1]) / raster) + 1, int((ghi[0] - glo[0]) / raster) + 1)
        z_lo, z_hi = np.full(shape, np.inf), np.full(shape, -np.inf)
        owners = np.zeros(shape, dtype=np.uint64)
        first = ((lo[:, :2] - glo[:2]) / raster).astype(int)
        last = ((hi[:, :2] - glo[:2]) / raster).astype(int) + 1
        for b in range(len(self.names)):  # a handful of boxes
            window = (slice(first[b, 1], last[b, 1]), slice(first[b, 0], last[b, 0]))
            np.minimum(z_lo[window], lo[b, 2], out=z_lo[window])
            np.maximum(z_hi[window], hi[b, 2], out=z_hi[window])
            owners[window] |= np.uint64(1 << b)
        cx, cy, cz = x[candidates], y[candidates], z[candidates]
        cell = (((cy - glo[1]) / raster).astype(np.intp) * shape[1] + ((cx - glo[0]) / raster).astype(np.intp))
        under = np.flatnonzero((cz >= z_lo.ravel()[cell]) & (cz <= z_hi.ravel()[cell]))
        candidates, cx, cy, cz = candidates[under], cx[under], cy[under], cz[under]
        bits = owners.ravel()[cell[under]]
        half = self.half_extents + margin
        for b in range(len(self.names)):
            mine = np.flatnonzero(bits & np.uint64(1 << b))
            if mine.size == 0:
                continue
            ok = in_box(cx[mine], cy[mine], cz[mine], self.centres[b], self.rotations[b], half[b])
            inside[candidates[mine[ok]]] = True
        return inside


def in_box(x: FloatArray, y: FloatArray, z: FloatArray, centre: FloatArray, rotation: FloatArray,
           half: FloatArray) -> NDArray[np.bool_]:
    """Which points lie in one oriented box (its axes the columns of ``rotation``: local = R^T (p - c)), by
    coordinate arrays: :meth:`BoxSet.contains_xyz`'s exact test, and on its own where one box needs no raster."""
    dx, dy, dz = x - centre[0], y - centre[1], z - centre[2]
    inside = np.abs(dx * rotation[0, 0] + dy * rotation[1, 0] + dz * rotation[2, 0]) <= half[0]
    inside &= np.abs(dx * rotation[0, 1] + dy * rotation[1, 1] + dz * rotation[2, 1]) <= half[1]
    inside &= np.abs(dx * rotation[0, 2] + dy * rotation[1, 2] + dz * rotation[2, 2]) <= half[2]
    return inside


@dataclass(frozen=True)
class BodyModel:
    """Per-link box definitions, in each link's 3D frame."""

    names: tuple[str, ...]
    links: tuple[str, ...]
    local: Transform  # (B,) box frame in its link frame
    half_extents: FloatArray  # (B, 3)

    @staticmethod
    def from_spec(spec: MachineSpec, geometry: ArmGeometry) -> "BodyModel":
        names, links, rotations, centres, halves = [], [], [], [], []
        absolute = np.cumsum(geometry.reference_angles)  # link angles at the reference pose
        link_pose = {
            "boom": (geometry.boom_foot, absolute[0]),
            "stick": (np.asarray(spec.pins.stick_pin, float), absolute[1]),
            "bucket": (np.asarray(spec.pins.bucket_pin, float), absolute[2]),
        }
        for body in spec.bodies:
            names.append(body.name)
            links.append(body.link)
            if isinstance(body, BoxBody):
                lo, hi = np.asarray(body.min, float), np.asarray(body.max, float)
                centres.append((lo + hi) / 2.0)
                halves.append((hi - lo) / 2.0)
                rotations.append(np.eye(3))
            else:
                assert isinstance(body, SegmentBody)
                origin, angle = link_pose[body.link]
                c, s = np.cos(angle), np.sin(angle)
                to_link = np.array([[c, s], [-s, c]])
                start = to_link @ (np.asarray(body.start, float) - origin)
                end = to_link @ (np.asarray(body.end, float) - origin)
                axis = end - start
                length = float(np.hypot(*axis))
                direction = axis / length
                normal = np.array([-direction[1], direction[0]])
                mid = (start + end) / 2.0 + body.offset * normal
                # link-frame 3D: planar x -> x, planar "up" -> z, lateral -> y
                centres.append(np.array([mid[0], 0.0, mid[1]]))
                rotations.append(rot_y(-np.arctan2(direction[1], direction[0])))
                halves.append(np.array([length / 2.0, body.width / 2.0, body.thickness / 2.0]))
        return BodyModel(tuple(names), tuple(links), Transform(np.array(rotations), np.array(centres)),
                         np.array(halves))

    def boxes(self, link_frames: dict[str, Transform]) -> BoxSet:
        """Boxes in the site frame for link frames from :meth:`ArmKinematics.link_transforms`."""
        rotations, centres = [], []
        for index, link in enumerate(self.links):
            frame = link_frames[link]
            box = frame @ Transform(self.local.rotation[index], self.local.translation[index])
            rotations.append(box.rotation)
            centres.append(box.translation)
        return BoxSet(self.names, np.stack(centres, axis=-2), np.stack(rotations, axis=-3), self.half_extents)

    def select(self, links: tuple[str, ...]) -> "BodyModel":
        """Only the boxes on the given links (e.g. the arm, for ground-contact checks)."""
        keep = [i for i, link in enumerate(self.links) if link in links]
        return BodyModel(tuple(self.names[i] for i in keep), tuple(self.links[i] for i in keep),
                         self.local[np.array(keep)], self.half_extents[keep])
