"""People and vehicles in the machine's way: LiDAR points in its swing envelope and travel path the map does not explain.

The **envelope** (:func:`watch_envelope`) is a capsule in plan view round the swing axis: the circle
the machine sweeps when it swings at its current reach (the farthest corner of any body box from the
swing axis: the arm's reach, or the counterweight's tail swing, whichever is farther), along the
crawler's travel from where it stands to where it drives (a base move), enlarged by

    margin = (t_detect + t_stop) * (v_parts + v_approach) + clearance

where ``v_parts`` is the fastest any body box moves at the joints' *current* rates and the current
travel speed (:func:`earthcut.model.stopping.part_speed_bounds` at those rates), ``t_detect`` how
long a detection takes (``persist`` scans at 10 Hz), ``t_stop`` the stopping time from the neutral
command to rest, ``v_approach`` the speed a person or vehicle is assumed to come at, and
``clearance`` the distance the machine must still keep from them once stopped. A part decelerating
evenly covers half its speed times its stopping time, so the bound holds while the stopping time is
at most twice ``t_stop`` (the sim's swing, 30 deg/s^2: rates up to 60 deg/s at ``t_stop`` = 1 s). Up to ``height`` above the highest box corner.

A point of a scan (site frame) **is not explained** (:func:`unexplained`) when it lies in the
envelope, more than ``above_ground`` above the ground reference (the mapped ground, see below), not
inside a body box grown by ``body_margin``, not inside the bucket's box grown by ``bucket_margin``
(its load), while the edge cuts (it is within ``cut_height`` of the ground reference, and
``dust_time`` after) not in the **dust cloud** it raises (a ball of ``dust_radius`` round the point
``dust_lift`` above the middle of the cutting edge) and, while the bucket spills or dumps (its opening
beyond the spill angle, and ``fall_time`` after), not in the column under it (falling soil).
Vectorised over points, no loop over them.

The dust cloud is its own volume because the bucket's grown box does not hold it: the edge is at the
box's end and at one face, and the cloud rises above it. Tip grading close to the cab (the flat
landscape, 125.5 s) has the bucket's back to the cab and the cloud on the cab's side of the edge and
above it: its returns lay 1.0-1.3 m from the bucket's box, and a cloud that hangs round the edge as
long as it cuts (the bucket settling into the cut while held keeps cutting) persists in the same
columns like a person standing there. The cloud is left out only round the edge while it is at the
ground: nothing is left out round a bucket in the air.

The points left are binned into ``cell``-sized columns of a site-fixed grid; connected occupied
cells (8-neighbours, :func:`scipy.ndimage.label`) are **clusters**. A cluster counts when it has
``min_points`` points and rises ``min_height`` above the ground, and *persists*: a per-cell count of
consecutive updates in which it (or a neighbour, so a walking person keeps the count) was occupied
reaches ``persist`` somewhere in it. Falling dirt and stray dust are scattered and move: they do not
persist in the same cells, or hold too few points (the cloud round a cutting edge stays where the edge
is: it is left out, above).

**The ground reference** (:class:`GroundReference`) is the map, but not a map that has absorbed a
person: the elevation estimate takes a box standing still as new ground within a few updates
(docs/mapping.md, change detection). So the reference takes the map's cells as they change only
where the change is a fall, a rise under ``rise_limit``, or where the bucket has been over the cell
within the last ``settle_time`` (digging, dumping, spilling); a rise the machine did not make is not
taken. While a detection stands (the machine held), the reference does not change at all.
Cells never mapped take the nearest mapped cell's height (refreshed every 5 s).

:class:`IntrusionWatch` holds the state (the reference, the persistence counts, when the bucket last
spilled); ``earthcut.behaviours.intrusion`` (``AreaClear?``) runs it every tick.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bodies import BoxSet, in_box
from .frames import BasePose
from .grid import GridSpec, HeightMap
from .lazy import LazyModule
from .machine import Machine
from .stopping import part_speed_bounds

FloatArray = NDArray[np.float64]

ndimage = LazyModule("scipy.ndimage")

#: never-mapped cells are filled from their nearest mapped cell at most this often [s of machine time]
FILL_EVERY = 5.0
#: the machine's body parts that carry soil (their box grown by ``bucket_margin``)
BUCKET = "bucket"


@dataclass(frozen=True)
class WatchSettings:
    """What the intrusion check watches and how (every figure a parameter of ``AreaClear?``)."""

    stopping_time: float = 1.0  #: stopping time from the neutral command to rest the envelope covers [s] (docs)
    approach_speed: float = 2.0  #: speed a person or vehicle is assumed to come at [m/s]
    clearance: float = 1.0  #: distance to keep from them once stopped [m]
    height: float = 1.0  #: the envelope reaches this far above the highest box corner [m]
    above_ground: float = 0.5  #: a point this far above the ground reference is not ground [m]
    body_margin: float = 0.3  #: the machine's own boxes grown by this [m]
    bucket_margin: float = 1.0  #: the bucket's box grown by this: its load, the dust at the edge [m]
    dust_radius: float = 1.5  #: the dust cloud round a cutting edge: a ball this big (the sim's 1.2 m and noise) [m]
    dust_lift: float = 0.4  #: ... round the point this far above the middle of the edge [m]
    cut_height: float = 0.25  #: the edge cuts (raises dust) while within this above the ground reference [m]
    dust_time: float = 1.0  #: the cloud is left out this long after the edge last cut [s]
    fall_margin: float = 0.75  #: the falling-soil column: the bucket's plan outline grown by this [m]
    fall_time: float = 2.0  #: the column is left out this long after the bucket last spilled [s]
    cell: float = 0.5  #: cluster grid cell [m]
    min_points: int = 6  #: points a cluster needs
    min_height: float = 0.6  #: a cluster's highest point at least this above the ground [m]
    persist: int = 3  #: consecutive updates a cluster must be seen in
    rise_limit: float = 0.4  #: a map rise above this the machine did not make is not taken as ground [m]
    settle_time: float = 5.0  #: cells the bucket was over this recently take the map as it is [s]
    settle_margin: float = 2.0  #: ... within this of the bucket's plan outline [m]

    @property
    def detect_time(self) -> float:
        """Time a detection takes at a 10 Hz scan rate: ``persist`` updates."""
        return 0.1 * self.persist


@dataclass(frozen=True)
class Envelope:
    """A capsule in plan view (``start`` to ``end``, ``radius``) up to ``z_top``; ``reach`` and ``margin`` its parts."""

    start: FloatArray  # (2,) swing axis now
    end: FloatArray  # (2,) swing axis at the end of the travel (== start without a move)
    radius: float
    z_top: float
    reach: float
    margin: float

    def distances(self, xy: ArrayLike) -> FloatArray:
        """Plan distance of points (..., 2) from the capsule's axis segment [m]."""
        p = np.asarray(xy, dtype=float)
        ab = self.end - self.start
        length2 = float(ab @ ab)
        dx, dy = p[..., 0] - self.start[0], p[..., 1] - self.start[1]
        t = np.clip((dx * ab[0] + dy * ab[1]) / length2, 0.0, 1.0) if length2 > 1e-12 else 0.0
        return np.hypot(dx - t * ab[0], dy - t * ab[1])

    def inside(self, x: FloatArray, y: FloatArray) -> NDArray[np.bool_]:
        """Whether plan points (coordinate arrays) lie within ``radius`` of the axis segment (squared distances)."""
        ab = self.end - self.start
        length2 = float(ab @ ab)
        dx, dy = x - self.start[0], y - self.start[1]
        if length2 > 1e-12:
            t = np.clip((dx * ab[0] + dy * ab[1]) * (1.0 / length2), 0.0, 1.0)
            dx, dy = dx - t * ab[0], dy - t * ab[1]
        return dx * dx + dy * dy <= self.radius * self.radius

    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the capsule."""
        lo = np.minimum(self.start, self.end) - self.radius
        hi = np.maximum(self.start, self.end) + self.radius
        return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def watch_envelope(machine: Machine, q: ArrayLike, base: BasePose, settings: WatchSettings,
                   rates: ArrayLike | None = None, travel_to: BasePose | None = None,
                   boxes: BoxSet | None = None, frames: dict | None = None) -> Envelope:
    """The envelope at configuration ``q`` and crawler pose ``base``, the joints at ``rates`` (rad/s; None: at rest),
    ``travel_to`` the pose a base move under way drives to (None: standing)."""
    q = np.asarray(q, dtype=float)
    frames = frames if frames is not None else machine.link_transforms(q, base)
    boxes = boxes if boxes is not None else machine.bodies.boxes(frames)
    corners = boxes.corners().reshape(-1, 3)
    axis = np.asarray(frames["cabin"].translation, dtype=float)[:2]
    reach = float(np.hypot(corners[:, 0] - axis[0], corners[:, 1] - axis[1]).max())
    moving = travel_to is not None
    speeds = part_speed_bounds(machine, q, base, boxes, rates=np.zeros(4) if rates is None else rates,
                               drive_speed=float(machine.spec.undercarriage.drive_speed) if moving else 0.0,
                               frames=frames)
    reaction = settings.stopping_time + settings.detect_time
    margin = reaction * (float(np.max(speeds)) + settings.approach_speed) + settings.clearance
    end = axis.copy()
    if moving:
        end = axis + np.array([travel_to.x - base.x, travel_to.y - base.y])
    return Envelope(axis, end, reach + margin, float(corners[:, 2].max()) + settings.height, reach, margin)


# ----------------------------------------------------------------------------- the ground reference


class GroundReference:
    """The ground the check compares points with: the map, without the rises the machine did not make (module doc)."""

    def __init__(self, settings: WatchSettings):
        self.settings = settings
        self.grid: GridSpec | None = None
        self.heights: FloatArray | None = None  # (ny, nx), NaN filled from the nearest mapped cell
        self._mapped: NDArray[np.bool_] | None = None
        self._bucket_seen: FloatArray | None = None  # per cell: machine time the bucket was last over it
        self._filled_at = -np.inf  # machine time of the last fill of never-mapped cells (a distance transform)

    def update(self, estimate: HeightMap, time: float, bucket: BoxSet | None, frozen: bool) -> None:
        """Take the map's changes the machine explains (``frozen``: none; a detection stands)."""
        s = self.settings
        if self.grid != estimate.grid:  # the first map, or a new grid: start from it as it is
            self.grid = estimate.grid
            self.heights = np.array(estimate.heights, dtype=float)
            self._mapped = np.isfinite(self.heights)
            self._bucket_seen = np.full(self.grid.shape, -np.inf)
            self._fill()
            self._filled_at = time
            return
        assert self.heights is not None and self._mapped is not None and self._bucket_seen is not None
        if bucket is not None:
            lo, hi = bucket.bounds(s.settle_margin)
            _, window = self.grid.crop((float(lo[..., 0].min()), float(hi[..., 0].max())),
                                       (float(lo[..., 1].min()), float(hi[..., 1].max())))
            self._bucket_seen[window] = time
        if frozen:
            return
        new = np.asarray(estimate.heights, dtype=float)
        known = np.isfinite(new)
        near_bucket = time - self._bucket_seen <= s.settle_time
        take = known & (~self._mapped | near_bucket | (new - self.heights <= s.rise_limit))
        if take.any():
            first_seen = take & ~self._mapped
            self.heights[take] = new[take]
            self._mapped |= first_seen
            # the cells still never mapped keep the fill they had; it is redone now and then (it costs 10-90 ms)
            if first_seen.any() and time - self._filled_at >= FILL_EVERY:
                self._fill()
                self._filled_at = time

    def _fill(self) -> None:
        """Never-mapped cells take the height of the nearest mapped one (what the check compares them with)."""
        assert self.heights is not None and self._mapped is not None
        if self._mapped.all() or not self._mapped.any():
            return
        _, (iy, ix) = ndimage.distance_transform_edt(~self._mapped, return_indices=True)
        self.heights = np.where(self._mapped, self.heights, self.heights[iy, ix])

    def floor(self, envelope: Envelope) -> float:
        """The lowest reference height under the envelope's bounds (-inf before the first map)."""
        if self.grid is None or self.heights is None:
            return -np.inf
        x0, x1, y0, y1 = envelope.bounds()
        _, window = self.grid.crop((x0, x1), (y0, y1))
        under = self.heights[window]
        return float(np.nanmin(under)) if under.size and np.isfinite(under).any() else -np.inf

    def at(self, xy: FloatArray) -> FloatArray:
        """Ground height at site points (N, 2); the nearest edge cell's off the grid; NaN before the first map."""
        if self.grid is None or self.heights is None:
            return np.full(len(xy), np.nan)
        g = self.grid
        ix = np.clip(((xy[:, 0] - g.origin[0]) / g.cell).astype(np.intp), 0, g.shape[1] - 1)
        iy = np.clip(((xy[:, 1] - g.origin[1]) / g.cell).astype(np.intp), 0, g.shape[0] - 1)
        return self.heights[iy, ix]


# ----------------------------------------------------------------------------- points


def unexplained(points: FloatArray, envelope: Envelope, ground: FloatArray | Callable[[FloatArray], FloatArray],
                boxes: BoxSet, settings: WatchSettings, falling: bool, floor: float = -np.inf,
                dust: ArrayLike | None = None) -> NDArray[np.bool_]:
    """Which site points (N, 3) the map and the machine do not explain (module doc); ``ground`` their ground
    heights (N,), or a function of plan points (M, 2) giving them (evaluated only where needed); ``floor`` a lower
    bound of the ground in the envelope (a first cut that drops most ground points before the exact test);
    ``falling``: soil may be falling from the bucket (its column is left out); ``dust``: the centre (3,) of the
    dust cloud of a cutting edge (points within ``dust_radius`` of it are left out), None while it does not cut."""
    z = points[:, 2]
    keep = np.zeros(len(points), dtype=bool)
    idx = np.flatnonzero((z <= envelope.z_top) & (z > floor + settings.above_ground))
    idx = idx[envelope.inside(points[idx, 0], points[idx, 1])]
    if idx.size:
        heights = ground(points[idx, :2]) if callable(ground) else np.asarray(ground)[idx]
        idx = idx[z[idx] > heights + settings.above_ground]
    if idx.size == 0:
        return keep
    keep[idx] = True
    px, py, pz = points[idx, 0], points[idx, 1], points[idx, 2]
    own = boxes.contains_xyz(px, py, pz, settings.body_margin)
    if BUCKET in boxes.names:
        b = boxes.names.index(BUCKET)
        rest = np.flatnonzero(~own)  # the bucket's grown box only where no body box holds the point
        own[rest] = in_box(px[rest], py[rest], pz[rest], boxes.centres[b], boxes.rotations[b],
                            boxes.half_extents[b] + settings.bucket_margin)
        if falling:  # the column under the bucket, ground to the bucket's top
            bucket = BoxSet((BUCKET,), boxes.centres[b:b + 1], boxes.rotations[b:b + 1], boxes.half_extents[b:b + 1])
            corners = bucket.corners()[0]
            centre = corners[:, :2].mean(axis=0)
            reach = float(np.hypot(*(corners[:, :2] - centre).T).max()) + settings.fall_margin
            own |= (np.hypot(px - centre[0], py - centre[1]) <= reach) & (pz <= corners[:, 2].max())
    if dust is not None:  # the cloud a cutting edge raises (module doc)
        c = np.asarray(dust, dtype=float)
        own |= (px - c[0]) ** 2 + (py - c[1]) ** 2 + (pz - c[2]) ** 2 <= settings.dust_radius ** 2
    keep[idx[own]] = False
    return keep


# ----------------------------------------------------------------------------- clusters


@dataclass(frozen=True)
class Cluster:
    """A group of unexplained points that has persisted: where it is and how near the machine."""

    centre: FloatArray  # (3,) mean of its points, site frame
    nearest: FloatArray  # (3,) its point nearest the machine's body boxes
    distance: float  #: plan distance of ``nearest`` from the machine's nearest body box [m]
    points: int
    height: float  #: its highest point above the ground [m]
    extent: float  #: its larger plan side [m]
    scans: int  #: consecutive updates it has been seen in

    def sentence(self) -> str:
        c = self.centre
        return (f"{self.points} unexplained LiDAR points at ({c[0]:.1f}, {c[1]:.1f}) m, {self.height:.1f} m tall, "
                f"{self.distance:.1f} m from the machine, seen in {self.scans} scans")


def box_plan_distances(points: FloatArray, boxes: BoxSet) -> FloatArray:
    """Plan distance of points (N, >=2) to the nearest box's footprint (its plan bounding rectangle) [m]."""
    lo, hi = boxes.bounds()
    p = np.asarray(points, dtype=float)[:, None, :2]
    gap = np.maximum(np.maximum(lo[None, :, :2] - p, p - hi[None, :, :2]), 0.0)
    return np.hypot(gap[..., 0], gap[..., 1]).min(axis=1)


@dataclass
class IntrusionWatch:
    """The check's state over time; :meth:`update` once per tick with the tick's scans (site-frame points)."""

    machine: Machine
    settings: WatchSettings = field(default_factory=WatchSettings)
    reference: GroundReference = field(init=False)
    last_spill: float = field(init=False, default=-math.inf)
    last_cut: float = field(init=False, default=-math.inf)  #: machine time the edge was last at the ground [s]
    dust: FloatArray | None = field(init=False, default=None)  #: the dust cloud's centre left out now (None: none)
    _grid: GridSpec | None = field(init=False, default=None)
    _counts: NDArray[np.int32] | None = field(init=False, default=None)
    last_envelope: Envelope | None = field(init=False, default=None)
    candidates: int = field(init=False, default=0)  #: unexplained points in the last update
    _last: list[Cluster] = field(init=False, default_factory=list)  # the clusters of the last scanned update

    def __post_init__(self) -> None:
        self.reference = GroundReference(self.settings)

    def update(self, time: float, points: FloatArray, q: ArrayLike, base: BasePose, rates: ArrayLike | None,
               estimate: HeightMap | None, travel_to: BasePose | None = None, held: bool = False,
               scanned: bool = True) -> list[Cluster]:
        """The persisting clusters (nearest the machine first) of this update's ``points`` (N, 3, site frame)
        at the machine's pose; ``held``: a detection stands (the ground reference does not change);
        ``scanned``: whether new scans came (without, the counts are kept as they are)."""
        s = self.settings
        q = np.asarray(q, dtype=float)
        frames = self.machine.link_transforms(q, base)  # once: the boxes, the swing axis, the parts' speeds
        boxes = self.machine.bodies.boxes(frames)
        b = boxes.names.index(BUCKET) if BUCKET in boxes.names else None
        bucket = None if b is None else BoxSet((BUCKET,), boxes.centres[b:b + 1], boxes.rotations[b:b + 1],
                                               boxes.half_extents[b:b + 1])
        if estimate is not None:
            self.reference.update(estimate, time, bucket, frozen=held)
        if not bool(self.machine.holds_soil(q)):
            self.last_spill = time
        self.dust = self._dust_cloud(time, frames)
        envelope = watch_envelope(self.machine, q, base, s, rates, travel_to, boxes, frames)
        self.last_envelope = envelope
        if not scanned:
            return self._clusters_now(boxes)
        if self.reference.heights is None:
            return []
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        falling = time - self.last_spill <= s.fall_time
        mask = unexplained(points, envelope, self.reference.at, boxes, s, falling, self.reference.floor(envelope),
                           self.dust)
        self.candidates = int(mask.sum())
        kept = points[mask]
        return self._cluster(kept, self.reference.at(kept[:, :2]), envelope, boxes)

    def _dust_cloud(self, time: float, frames: dict) -> FloatArray | None:
        """The centre of the dust cloud of the cutting edge (module doc), or None when it has not cut for
        ``dust_time``: the edge cuts while within ``cut_height`` of the ground reference under it. The edge's
        middle is the bucket link's end (``tip_position``, from the link frames the update has)."""
        s = self.settings
        tip = frames["bucket"].apply(np.array([self.machine.kinematics.link_lengths[2], 0.0, 0.0]))
        ground = float(self.reference.at(tip[None, :2])[0])
        if np.isfinite(ground) and tip[2] <= ground + s.cut_height:
            self.last_cut = time
        if time - self.last_cut > s.dust_time:
            return None
        return tip + np.array([0.0, 0.0, s.dust_lift])

    # -- the persistence grid: site-fixed cells round the envelope
    def _grid_for(self, envelope: Envelope) -> GridSpec:
        x0, x1, y0, y1 = envelope.bounds()
        g = self._grid
        cell = self.settings.cell
        if g is None or x0 < g.origin[0] or y0 < g.origin[1] or x1 > g.extent[1] or y1 > g.extent[3]:
            pad = 10.0
            ox = math.floor((x0 - pad) / cell) * cell
            oy = math.floor((y0 - pad) / cell) * cell
            new = GridSpec.covering((ox, x1 + pad), (oy, y1 + pad), cell)
            counts = np.zeros(new.shape, dtype=np.int32)
            if g is not None and self._counts is not None:  # carry the counts over where the grids overlap
                iy0, ix0 = int(round((g.origin[1] - oy) / cell)), int(round((g.origin[0] - ox) / cell))
                src = self._counts
                ys = slice(max(iy0, 0), min(iy0 + src.shape[0], new.shape[0]))
                xs = slice(max(ix0, 0), min(ix0 + src.shape[1], new.shape[1]))
                counts[ys, xs] = src[ys.start - iy0:ys.stop - iy0, xs.start - ix0:xs.stop - ix0]
            self._grid, self._counts = new, counts
        return self._grid

    def _cluster(self, points: FloatArray, ground: FloatArray, envelope: Envelope, boxes: BoxSet) -> list[Cluster]:
        s = self.settings
        grid = self._grid_for(envelope)
        assert self._counts is not None
        occupied = np.zeros(grid.shape, dtype=bool)
        labels = None
        keep_labels: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        if len(points):
            flat, _ = grid.flat_index(points[:, :2], outside=0)
            cell_points = np.bincount(flat, minlength=grid.size).reshape(grid.shape)
            occupied = cell_points > 0
            labels, count = ndimage.label(occupied, structure=np.ones((3, 3), dtype=bool))
            point_label = labels.ravel()[flat]
            sizes = np.bincount(point_label, minlength=count + 1)
            heights = np.full(count + 1, -np.inf)
            np.maximum.at(heights, point_label, points[:, 2] - ground)
            keep_labels = np.flatnonzero((sizes >= s.min_points) & (heights >= s.min_height))
            keep_labels = keep_labels[keep_labels > 0]
            occupied = np.isin(labels, keep_labels)
        # consecutive updates seen, a neighbour's count carried (a walking person moves a cell or so per scan)
        carried = ndimage.maximum_filter(self._counts, size=3, mode="constant", cval=0)
        self._counts = np.where(occupied, carried + 1, 0).astype(np.int32)
        if labels is None or keep_labels.size == 0:
            self._last = []
            return []
        found = []
        best = ndimage.maximum(self._counts, labels, keep_labels)
        for label, seen in zip(keep_labels, np.atleast_1d(best)):  # a handful of clusters, not points
            if seen < s.persist:
                continue
            mine = point_label == label
            p, g = points[mine], ground[mine]
            distances = box_plan_distances(p, boxes)
            k = int(np.argmin(distances))
            span = p[:, :2].max(axis=0) - p[:, :2].min(axis=0)
            found.append(Cluster(p.mean(axis=0), p[k].copy(), float(distances[k]), int(mine.sum()),
                                 float((p[:, 2] - g).max()), float(span.max()), int(seen)))
        found.sort(key=lambda c: c.distance)
        self._last = found
        return found

    def _clusters_now(self, boxes: BoxSet) -> list[Cluster]:
        """No new scans this tick: the clusters of the last update (their distances at the pose now)."""
        out = []
        for c in self._last:
            d = float(box_plan_distances(c.nearest[None], boxes)[0])
            out.append(Cluster(c.centre, c.nearest, d, c.points, c.height, c.extent, c.scans))
        return out


__all__ = ["Cluster", "Envelope", "GroundReference", "IntrusionWatch", "WatchSettings", "box_plan_distances",
           "unexplained", "watch_envelope"]
