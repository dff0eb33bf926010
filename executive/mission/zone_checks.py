"""Checks of a mission's ``zones:`` against the rest of it: a mission that cannot be done without entering a zone
is refused, each message at the zone or the item to change and naming the zone.

* each zone's polygon is a proper polygon (its edges do not cross, it has an area);
* the ROI (with the bucket's half width round it) does not overlap an exclusion zone at the heights
  the bucket works at (from the target up to a bucket length above the initial ground);
* no overhead line's clearance reaches down to that working column over the ROI;
* the target does not cut below a buried service's allowed depth (within the bucket's half width
  of its polygon);
* at every base location the crawler's footprint stays out of every exclusion zone by the
  drive's stopping distance, and the house's tail-swing circle by the house's;
* the dump area (with the bucket's half width) does not overlap an exclusion zone;
* from every base location the arm can swing between its share of the ROI and the dump area one
  way or the other without passing over an exclusion zone (the arm as a strip out to the
  farther of the two, its half width the bucket's, grown by the swing's stopping distance).

Margins are the stopping distances of :mod:`earthcut.model.stopping` at its default
``STOPPING_TIME`` (the swing's and the drive's share; the tick check adds the arm joints').
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from earthcut.model.frames import wrap_angle
from earthcut.model.reach import sample_outline
from earthcut.model.stopping import STOPPING_TIME
from earthcut.model.terrain import heights
from earthcut.model.work_share import work_shares
from earthcut.model.zones import ExclusionZone, polygon_distances, polyline_distances

from . import polygon

if TYPE_CHECKING:
    from .checks import _Checker

#: spacing of the samples of the ROI, the dump area and the swing's strip [m]
SPACING = 0.25
#: swing step of the arcs checked between the work and the dump [rad]
ARC_STEP = math.radians(1.0)


class ZoneChecks:
    """The zone checks of one mission, reporting through its :class:`~.checks._Checker`."""

    def __init__(self, checker: "_Checker"):
        self.c = checker
        self.spec, self.machine = checker.spec, checker.machine
        self.zones = checker.spec.zones.site_zones(checker.spec.site.ground, checker.spec.site.cell)
        self.width = float(self.machine.spec.bucket.width)
        self.reported: set[str] = set()  # zones the ROI or the dump area overlaps (said so; not again for the swing)
        self.bucket = float(self.machine.kinematics.link_lengths[2])
        rates = self.machine.spec
        self.swing_rate = math.radians(rates.swing.max_rate)
        self.drive_margin = STOPPING_TIME * rates.undercarriage.drive_speed

    def run(self) -> None:
        if self.spec.zones.empty or not self.shapes():
            return
        self.roi()
        self.bases()
        self.dump_site()
        self.swings()

    # ------------------------------------------------------------------ shapes

    def shapes(self) -> bool:
        ok = True
        for kind, specs in (("exclusion", self.spec.zones.exclusion), ("buried_services",
                                                                      self.spec.zones.buried_services)):
            for i, zone in enumerate(specs):
                v = np.array(zone.vertices, dtype=float)
                crossing = polygon.self_intersection(v)
                if crossing is not None:
                    self.c.error(("zones", kind, i, "vertices", crossing[1]),
                                 f"zone '{zone.name}': the polygon's edges cross (the edges from vertices[{crossing[0]}] "
                                 f"and vertices[{crossing[1]}]); list the vertices in order around it")
                    ok = False
                elif abs(polygon.area(v)) < 1e-6:
                    self.c.error(("zones", kind, i, "vertices"), f"zone '{zone.name}': the polygon has no area (its "
                                                                 f"vertices lie on one line)")
                    ok = False
        return ok

    # ------------------------------------------------------------------ the ROI

    def roi_samples(self) -> np.ndarray:
        outline, _ = sample_outline(self.c.polygon, SPACING)
        return np.vstack([outline, polygon.grid_inside(self.c.polygon, SPACING).reshape(-1, 2)])

    def roi(self) -> None:
        points = self.roi_samples()
        ground = heights(self.spec.site.ground, points[:, 0], points[:, 1])
        target = heights(self.spec.target, points[:, 0], points[:, 1])
        low, high = float(min(target.min(), ground.min())), float(ground.max()) + self.bucket
        for i, zone in enumerate(self.zones.exclusions):
            if zone.z_low > high or zone.z_high < low:
                continue
            gap = polygon_distances(points, zone.polygon)
            inside = polygon.contains(self.c.polygon, zone.polygon).any()
            if gap.min() < self.width / 2 or inside:
                k = int(np.argmin(gap))
                self.reported.add(zone.name)
                self.c.error(("zones", "exclusion", i),
                             f"the region of interest overlaps exclusion zone '{zone.name}': it comes within "
                             f"{gap[k]:.2f} m of it at ({points[k, 0]:.2f}, {points[k, 1]:.2f}), and the bucket works "
                             f"{self.width / 2:g} m beside the ROI's edge; move the zone or the ROI apart")
        for i, line in enumerate(self.zones.lines):
            flat = polyline_distances(np.column_stack([points, np.zeros(len(points))]),
                                      line.points * np.array([1.0, 1.0, 0.0]))
            near = np.flatnonzero(flat < line.clearance)
            if not near.size:
                continue
            steps = np.linspace(0.0, 1.0, max(int(math.ceil((high - low) / SPACING)), 1) + 1)
            z = target[near, None] + steps[None, :] * (ground[near, None] + self.bucket - target[near, None])
            column = np.concatenate([np.broadcast_to(points[near, None, :], z.shape + (2,)), z[..., None]], axis=-1)
            distance = polyline_distances(column, line.points)  # (N, S)
            worst = np.unravel_index(int(np.argmin(distance)), distance.shape)
            if distance[worst] < line.clearance:
                x, y, zz = column[worst]
                self.c.error(("zones", "overhead_lines", i),
                             f"overhead line '{line.name}' passes {distance[worst]:.2f} m from the work over the "
                             f"region of interest (the bucket at ({x:.2f}, {y:.2f}, {zz:.2f}), between the target and "
                             f"a bucket length above the initial ground); it needs {line.clearance:g} m")
        for i, service in enumerate(self.zones.services):
            near = polygon_distances(points, service.polygon) < self.width / 2
            if not near.any():
                continue
            allowed = service.lowest(points[near, 0], points[near, 1])
            below = allowed - target[near]
            k = int(np.argmax(below))
            if below[k] > 0.0:
                x, y = points[near][k]
                self.c.error(("zones", "buried_services", i),
                             f"the target cuts {below[k]:.2f} m below the depth buried service '{service.name}' allows "
                             f"at ({x:.2f}, {y:.2f}): the target is {target[near][k]:.2f} m there and the bucket "
                             f"may go down to {allowed[k]:.2f} m ({service.depth:g} m below the initial ground); "
                             f"raise the target there or move the ROI")

    # ------------------------------------------------------------------ base locations

    def body_heights(self, link: str) -> tuple[float, float]:
        """Lowest and highest point above track bottom of the boxes on ``link`` (the machine file's drawing)."""
        boxes = self.machine.body_boxes(self.machine.reference_configuration(), links=(link,))
        lo, hi = boxes.bounds()
        return float(lo[:, 2].min()), float(hi[:, 2].max())

    def bases(self) -> None:
        tail = float(self.machine.spec.upper.tail_swing_radius)
        house_margin = STOPPING_TIME * self.swing_rate * tail
        crawler, house = self.body_heights("base"), self.body_heights("cabin")
        for i, b in enumerate(self.c.bases):
            foot = self.c.footprint(b.x, b.y, b.yaw)
            for zone in self.zones.exclusions:
                if _spans(zone, b.z + crawler[0], b.z + crawler[1]):
                    gap = float(polygon_distances(foot, zone.polygon).min())
                    if gap < self.drive_margin:
                        self.c.error(("base_locations", i),
                                     f"the crawler would stand {'in' if gap == 0 else f'{gap:.2f} m from'} exclusion "
                                     f"zone '{zone.name}'; it must keep {self.drive_margin:.2f} m (its stopping "
                                     f"distance); move the base location")
                        continue
                if _spans(zone, b.z + house[0], b.z + house[1]):
                    gap = float(polygon_distances(np.array([[b.x, b.y]]), zone.polygon)[0]) - tail
                    if gap < house_margin:
                        self.c.error(("base_locations", i),
                                     f"exclusion zone '{zone.name}' reaches into the house's tail-swing circle "
                                     f"({tail:.2f} m round the swing axis, upper.tail_swing_radius) grown by its "
                                     f"stopping distance {house_margin:.2f} m: it is {gap + tail:.2f} m from the axis; "
                                     f"move the base location at least {house_margin - gap:.2f} m away from it")

    # ------------------------------------------------------------------ dump site

    def dump_site(self) -> None:
        points = self.c.dump_points
        ground = heights(self.spec.site.ground, points[:, 0], points[:, 1])
        high = float(ground.max()) + self.spec.dump_site.release_height + self.bucket
        for zone in self.zones.exclusions:
            if not _spans(zone, float(ground.min()), high):
                continue
            gap = polygon_distances(points, zone.polygon)
            if gap.min() < self.width / 2 or polygon.contains(self.c.dump_outline, zone.polygon).any():
                k = int(np.argmin(gap))
                self.reported.add(zone.name)
                self.c.error(("dump_site",), f"the dump area overlaps exclusion zone '{zone.name}': it comes within "
                                             f"{gap[k]:.2f} m of it at ({points[k, 0]:.2f}, {points[k, 1]:.2f}) (the "
                                             f"bucket opens {self.width / 2:g} m beside its edge); move the dump site")

    # ------------------------------------------------------------------ the swing to the dump

    def swings(self) -> None:
        if not self.zones.exclusions:
            return
        shares = work_shares(self.c.polygon, self.c.bases, self.width)
        top = float(self.machine.workspace.max_cutting_height)
        dump = np.array(self.c.dump_centre)
        for i, (b, share) in enumerate(zip(self.c.bases, shares)):
            if share.empty:
                continue
            work, _ = sample_outline(share.polygon, SPACING)
            axis = np.array([b.x, b.y])
            dump_angle = math.atan2(dump[1] - b.y, dump[0] - b.x)
            offsets = np.mod(wrap_angle(np.arctan2(work[:, 1] - b.y, work[:, 0] - b.x) - dump_angle), 2 * math.pi)
            reach = float(max(np.linalg.norm(work - axis, axis=1).max(),
                              np.linalg.norm(self.c.dump_points - axis, axis=1).max()))
            zones = [z for z in self.zones.exclusions if _spans(z, b.z, b.z + top) and z.name not in self.reported]
            # from the dump back to the work: anticlockwise, the work's swing to the dump is clockwise (right)
            right = self.arc_blocked(axis, dump_angle, float(offsets.min()), reach, zones)
            left = self.arc_blocked(axis, dump_angle, float(offsets.max()) - 2 * math.pi, reach, zones)
            if left and right:
                self.c.error(("base_locations", i),
                             f"the arm cannot swing between its work and the dump site without passing over an "
                             f"exclusion zone: swinging left (anticlockwise) from the work over '{left}', right over '{right}' (the arm "
                             f"out to {reach:.2f} m, kept {self.width / 2:g} m plus the swing's stopping distance from "
                             f"the zones); move the dump site or the base location")

    def arc_blocked(self, axis: np.ndarray, start: float, sweep: float, reach: float,
                    zones: list[ExclusionZone]) -> str | None:
        """The first zone the arm's strip passes over swinging from ``start`` by ``sweep`` (signed) [rad], or None."""
        if not zones:
            return None
        angles = start + np.linspace(0.0, sweep, max(int(math.ceil(abs(sweep) / ARC_STEP)), 1) + 1)
        radii = np.arange(0.0, reach + SPACING, SPACING)
        lateral = np.array([-1.0, 0.0, 1.0]) * self.width / 2
        a, r, s = np.meshgrid(angles, radii, lateral, indexing="ij")
        points = np.stack([axis[0] + r * np.cos(a) - s * np.sin(a), axis[1] + r * np.sin(a) + s * np.cos(a)], axis=-1)
        margin = STOPPING_TIME * (self.swing_rate * np.hypot(r, s) + self.machine.spec.undercarriage.drive_speed)
        for zone in zones:
            if (polygon_distances(points, zone.polygon) < margin).any():
                return zone.name
        return None


def _spans(zone: ExclusionZone, low: float, high: float) -> bool:
    """Whether the zone's height range overlaps [low, high]."""
    return zone.z_low <= high and zone.z_high >= low


def check_zones(checker: "_Checker") -> None:
    """Every zone check of the checker's mission (its errors go to ``checker.errors``)."""
    ZoneChecks(checker).run()
