"""Checks of a mission that need the machine or more than one field.

Each failing check points at the exact item (``base_locations[2]``, ``roi.vertices[1]``,
``dump_site``) and says what would have to change:

* the site grid is of a size the backend can model (at most 25 million cells),
* the ROI is a proper polygon inside the site area, and of a size that can be checked (at
  most :data:`MAX_ROI_EXTENT` across, a polygonal dump area :data:`MAX_DUMP_EXTENT`): the
  checks below sample them every few decimetres, so a mistyped size (``width: 2e9``) would
  otherwise take the loader's memory and time,
* the ground and the target have a finite height wherever the checks below look; a LandXML
  surface, ground or target, covers the site area (the backend models every cell of the ground, and
  the planners look at the target all along an excavation plane, not only in the ROI),
* every point of the ROI (its outline, sampled every half metre, and a grid inside)
  can be worked from at least one base location — at the height of both the initial
  ground (to cut it) and the target (to grade it),
* base locations lie in the site area, no two at the same place, with the crawler's
  footprint (and a working margin) off the ROI where it stands and all along the straight
  drive from one base location to the next — one machine stands at them one at a time, so
  lanes a bucket width apart along a face are fine,
* the dump area (a disc or a polygon) is in the site area, off the ROI by a bucket width, within
  dump reach of every base location at its release height and everywhere within reach of some
  base location, and outside every base location's tail-swing envelope (the house's
  ``upper.tail_swing_radius``) by ``SWING_CLEARANCE``,
* the target needs no fill beyond the tip-grading threshold (earthcut only cuts),
* the inspection's boom angle is one the boom can hold,
* the mission's zones can be kept out of (:mod:`.zone_checks`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from earthcut.model.dump_area import SWING_CLEARANCE, can_dump_over, envelope_clearance, polygon_centroid
from earthcut.model.frames import BasePose
from earthcut.model.reach import reach, sample_outline
from earthcut.model.machine import Machine
from earthcut.model.georeference import IDENTITY
from earthcut.model.terrain import heights, landxml_heights, landxml_of
from earthcut.model.yamlfile import DataPath, Located, LocatedData

from . import polygon
from .loader import base_poses, dump_outline, roi_polygon
from .schema import Mission, PolygonRoi
from .zone_checks import check_zones

#: spacing of the reach samples along the ROI outline and inside it [m]
SAMPLE_SPACING = 0.5

#: clearance kept between the crawler's footprint and the ROI [m]: the cut beyond the ROI's edge (the
#: planner's region margin, where a face meets the ground with a batter) must not reach under the tracks
FOOTPRINT_MARGIN = 1.0
#: base locations closer than this are the same place twice [m]
SAME_PLACE = 0.1

#: largest site grid (rows x columns) a mission may ask for: 500 m x 500 m at 0.1 m
MAX_SITE_CELLS = 25e6
#: largest extent of the ROI along site x or y that is checked [m]: a machine reaches about 11 m from a
#: base location, so 200 m takes dozens of them; the checks sample the ROI every 0.25 m
MAX_ROI_EXTENT = 200.0
#: largest extent of a polygonal dump area along site x or y [m]: the largest disc's diameter
MAX_DUMP_EXTENT = 100.0
#: points per block when measuring distances to a polygon (an array of points x vertices per block)
_BLOCK = 20_000


def check_mission(spec: Mission, machine: Machine, located: LocatedData) -> list[Located]:
    """Located messages for every failing check (empty when the mission holds together)."""
    checker = _Checker(spec, machine, located)
    # a coordinate of 1e300 overflows a distance to inf: the checks compare it and say so; numpy need not warn
    with np.errstate(over="ignore", invalid="ignore"):
        checker.run()
    return checker.errors


class _Checker:
    def __init__(self, spec: Mission, machine: Machine, located: LocatedData):
        self.spec, self.machine, self.located = spec, machine, located
        self.errors: list[Located] = []
        self.polygon = roi_polygon(spec)
        self.bases = base_poses(spec)
        self.polygon_roi = isinstance(spec.roi, PolygonRoi)

    def error(self, path: DataPath, message: str) -> None:
        self.errors.append(self.located.locate(path, message=message))

    def run(self) -> None:
        if not self.site_size():
            return  # every other check samples the site: not at this size
        roi_ok = self.roi_shape()
        self.in_site_area()
        self.distinct_bases()
        if roi_ok and self.extents_checkable():
            self.crawler_off_roi()
            if self.terrain_defined():
                self.roi_reach()
                self.dump_site()
                self.target_is_a_cut()
                check_zones(self)
        self.inspection()

    # ------------------------------------------------------------------ site

    def site_size(self) -> bool:
        """The site grid must fit in memory (the backend models every cell)."""
        site = self.spec.site
        # per axis first: cell**2 underflows to 0 for a cell of 1e-200 m
        cells = (site.area.x[1] - site.area.x[0]) / site.cell * ((site.area.y[1] - site.area.y[0]) / site.cell)
        if cells > MAX_SITE_CELLS:
            count = f"{cells / 1e6:.3g} million" if math.isfinite(cells) else "more than 1e308"
            self.error(("site", "cell"), f"the site area is {count} cells at {site.cell:g} m; at most "
                                         f"{MAX_SITE_CELLS / 1e6:g} million (a larger cell or a smaller area)")
            return False
        return True

    # ------------------------------------------------------------------ ROI

    def vertex_path(self, index: int) -> DataPath:
        return ("roi", "vertices", index) if self.polygon_roi else ("roi",)

    def roi_shape(self) -> bool:
        if not self.polygon_roi:
            return True
        v = self.polygon
        crossing = polygon.self_intersection(v)
        if crossing is not None:
            i, j = crossing
            self.error(("roi", "vertices", j), f"the polygon's edges cross: the edge from vertices[{i}] and the edge "
                                               f"from vertices[{j}] intersect; list the vertices in order around it")
            return False
        if abs(polygon.area(v)) < 1e-6:
            self.error(("roi", "vertices"), "the polygon has no area (its vertices lie on one line)")
            return False
        return True

    def in_site_area(self) -> None:
        area = self.spec.site.area
        (x0, x1), (y0, y1) = area.x, area.y

        def inside(x: float, y: float) -> bool:
            return x0 <= x <= x1 and y0 <= y <= y1

        box = f"x {x0:g}..{x1:g}, y {y0:g}..{y1:g}"
        for i, (x, y) in enumerate(self.polygon):
            if not inside(x, y):
                what = f"vertex ({x:.2f}, {y:.2f})" if self.polygon_roi else f"corner ({x:.2f}, {y:.2f})"
                self.error(self.vertex_path(i), f"ROI {what} lies outside the site area ({box})")
                if not self.polygon_roi:
                    break
        for i, b in enumerate(self.spec.base_locations):
            if not inside(b.x, b.y):
                self.error(("base_locations", i), f"base location ({b.x:g}, {b.y:g}) lies outside the site area "
                                                  f"({box})")
        d = self.spec.dump_site
        if not d.is_disc:
            for i, (x, y) in enumerate(self.dump_outline):
                if not inside(x, y):
                    self.error(("dump_site", "vertices", i), f"dump area vertex ({x:.2f}, {y:.2f}) lies outside the "
                                                             f"site area ({box})")
        elif not inside(d.x, d.y):
            self.error(("dump_site",), f"the dump site ({d.x:g}, {d.y:g}) lies outside the site area ({box})")
        elif not (x0 <= d.x - d.disc_radius and d.x + d.disc_radius <= x1 and y0 <= d.y - d.disc_radius
                  and d.y + d.disc_radius <= y1):
            room = min(d.x - x0, x1 - d.x, d.y - y0, y1 - d.y)
            self.error(("dump_site", "radius"), f"the dump area (radius {d.disc_radius:g} m round ({d.x:g}, {d.y:g})) "
                                                f"reaches out of the site area ({box}); at most {room:.2f} m here")

    def extents_checkable(self) -> bool:
        """The ROI and a polygonal dump area are small enough to sample (every check below samples them)."""
        areas = [(("roi",), "the ROI", self.polygon, MAX_ROI_EXTENT)]
        if not self.spec.dump_site.is_disc:
            areas.append((("dump_site", "vertices"), "the dump area", self.dump_outline, MAX_DUMP_EXTENT))
        ok = True
        for path, what, outline, limit in areas:
            with np.errstate(over="ignore", invalid="ignore"):  # 1e308 - (-1e308) is inf: too large
                extent = outline.max(axis=0) - outline.min(axis=0)
            if not (np.all(np.isfinite(extent)) and extent.max() <= limit):
                self.error(path, f"{what} spans {extent[0]:.4g} m along x and {extent[1]:.4g} m along y; at most "
                                 f"{limit:g} m either way can be checked")
                ok = False
        return ok

    # ------------------------------------------------------------------ base locations

    def distinct_bases(self) -> None:
        for j, b in enumerate(self.bases):
            for i in range(j):
                a = self.bases[i]
                if math.hypot(b.x - a.x, b.y - a.y) < SAME_PLACE:
                    self.error(("base_locations", j), f"is the same place as base_locations[{i}] ({a.x:g}, {a.y:g}); "
                                                      f"list each base location once")
                    break

    def footprint(self, x: float, y: float, yaw: float, step: float = 0.25) -> np.ndarray:
        """Points covering the crawler's footprint (its outline and inside) at a pose, every ``step``."""
        under = self.machine.spec.undercarriage
        u = np.linspace(-under.length / 2, under.length / 2, max(int(math.ceil(under.length / step)), 1) + 1)
        v = np.linspace(-under.width / 2, under.width / 2, max(int(math.ceil(under.width / step)), 1) + 1)
        uu, vv = (a.ravel() for a in np.meshgrid(u, v))
        c, s = math.cos(yaw), math.sin(yaw)
        return np.column_stack([x + c * uu - s * vv, y + s * uu + c * vv])

    def on_roi(self, points: np.ndarray) -> np.ndarray | None:
        """The first of ``points`` within :data:`FOOTPRINT_MARGIN` of the ROI, or None."""
        near = polygon.distances_to_polygon(points, self.polygon) < FOOTPRINT_MARGIN
        hit = np.flatnonzero(near)
        return points[hit[0]] if hit.size else None

    def drive_samples(self, a: BasePose, b: BasePose, step: float = 0.5) -> np.ndarray:
        """Where along the drive from ``a`` to ``b`` (0..1, every ``step`` metres, ends left out) the footprint is
        looked at: only the samples near enough to the ROI for the footprint to come within the margin of it.

        The same samples as every ``step`` all along the drive, where they can matter: a drive of
        kilometres (a mistyped coordinate) costs no more than one past the ROI.
        """
        steps = math.hypot(b.x - a.x, b.y - a.y) / step
        if not math.isfinite(steps):  # coordinates of 1e308 (outside the site area: said so already)
            return np.zeros(0)
        k = max(int(math.ceil(steps)), 1)
        under = self.machine.spec.undercarriage
        grow = math.hypot(under.length, under.width) / 2 + FOOTPRINT_MARGIN + step
        span = _clip((a.x, a.y), (b.x - a.x, b.y - a.y), self.polygon.min(axis=0) - grow,
                     self.polygon.max(axis=0) + grow)
        if span is None:
            return np.zeros(0)
        first, last = max(math.floor(span[0] * k), 1), min(math.ceil(span[1] * k), k - 1)
        if last < first:
            return np.zeros(0)
        return (np.arange(last - first + 1, dtype=float) + float(first)) * (1.0 / k)  # as np.linspace(0, 1, k + 1)

    def crawler_off_roi(self) -> None:
        """The tracks stand clear of the ROI and of the cut at its edge, at each base location and on the way."""
        for i, b in enumerate(self.bases):
            hit = self.on_roi(self.footprint(b.x, b.y, b.yaw))
            if hit is not None:
                self.error(("base_locations", i),
                           f"the crawler would stand on or next to the region of interest: its footprint reaches "
                           f"({hit[0]:.2f}, {hit[1]:.2f}), within {FOOTPRINT_MARGIN:g} m of it (the cut at the ROI's "
                           f"edge); move the base location away from the ROI")
                continue
            if i == 0:
                continue
            a = self.bases[i - 1]
            for t in self.drive_samples(a, b):
                hit = self.on_roi(self.footprint(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), a.yaw))
                if hit is not None:
                    self.error(("base_locations", i),
                               f"the drive from base_locations[{i - 1}] crosses the region of interest (the crawler "
                               f"passes ({hit[0]:.2f}, {hit[1]:.2f})); add a base location to drive round it")
                    break

    # ------------------------------------------------------------------ terrain

    def terrain_defined(self) -> bool:
        """The ground and the target have a finite height wherever the reach and cut checks look.

        A NaN there (a NaN parameter, a hole in a height map) would otherwise slip through
        every comparison below or break the reach table's lookup.
        """
        spec = self.spec
        if not self.landxml_covers():
            return False
        points = np.vstack([self.cut_points, [[b.x, b.y] for b in spec.base_locations], self.dump_points])
        ok = True
        for path, terrain in ((("site", "ground"), spec.site.ground), (("target",), spec.target)):
            z = heights(terrain, points[:, 0], points[:, 1])
            bad = np.flatnonzero(~np.isfinite(z))
            if len(bad):
                x, y = points[bad[0]]
                self.error(path, f"has no finite height at ({x:.2f}, {y:.2f}) (a NaN or infinite parameter or "
                                 f"height-map value)")
                ok = False
        return ok

    def landxml_covers(self) -> bool:
        """A LandXML ground or target covers the site area: its cells' centres (at most 400 a side, the outermost
        always) and the ROI (its outline every 0.25 m and a grid inside); located at the terrain's file."""
        spec = self.spec
        ok = True
        points: np.ndarray | None = None  # made only for a LandXML terrain: tens of thousands of points
        for path, terrain in ((("site", "ground"), spec.site.ground), (("target",), spec.target)):
            surface = landxml_of(terrain)
            if surface is None:
                continue
            if points is None:
                points = np.vstack([self.site_points, self.roi_points])
            z = heights(terrain, points[:, 0], points[:, 1])
            bad = np.flatnonzero(~np.isfinite(z))
            if not bad.size:
                continue
            x, y = points[bad[0]]
            georeference = surface.georeference or IDENTITY
            e, n = georeference.to_grid(x, y)
            e0, e1, n0, n1 = landxml_heights(surface.file, surface.surface).bounds  # type: ignore[attr-defined]
            name = f"surface {surface.surface!r}" if surface.surface else "the surface"
            self.error(path + ("file",) if terrain is surface else path + ("base", "file"),
                       f"{name} of {surface.file.name} does not cover the site area: no height at site ({x:.2f}, "
                       f"{y:.2f}) "
                       f"= grid E {e:.2f}, N {n:.2f} (the surface spans E {e0:.2f} to {e1:.2f}, N {n0:.2f} to "
                       f"{n1:.2f}; see site.georeference)")
            ok = False
        return ok

    @functools.cached_property
    def site_points(self) -> np.ndarray:
        """Centres of the site's cells, at most 400 along each axis (the first and last always)."""
        area, cell = self.spec.site.area, self.spec.site.cell
        axes = []
        for lo, hi in (area.x, area.y):
            count = max(int(round((hi - lo) / cell)), 1)
            index = np.unique(np.linspace(0, count - 1, min(count, 400)).round())
            axes.append(lo + (index + 0.5) * (hi - lo) / count)
        xx, yy = np.meshgrid(*axes)
        return np.column_stack([xx.ravel(), yy.ravel()])

    @functools.cached_property
    def roi_points(self) -> np.ndarray:
        """The ROI's outline every 0.25 m and the cut points inside it."""
        return np.vstack([sample_outline(self.polygon, 0.25)[0], self.cut_points])

    # ------------------------------------------------------------------ reach

    def roi_reach(self) -> None:
        outline, owners = sample_outline(self.polygon, SAMPLE_SPACING)
        inside = polygon.grid_inside(self.polygon, SAMPLE_SPACING)
        points = np.vstack([outline, inside]) if len(inside) else outline
        z = np.stack([heights(self.spec.site.ground, points[:, 0], points[:, 1]),
                      heights(self.spec.target, points[:, 0], points[:, 1])], axis=-1)
        r = reach(self.machine.reach_table, self.bases, points, z)
        missing = np.flatnonzero(~r.covered)
        reported: set[int] = set()
        for p in missing:
            owner = int(owners[p]) if p < len(outline) else -1
            if owner in reported or (not self.polygon_roi and reported):
                continue
            reported.add(owner)
            x, y = points[p]
            b = r.nearest_base(p)
            limits = (f"the tip works between {r.near[p, b]:.2f} and {r.far[p, b]:.2f} m there"
                      if np.isfinite(r.far[p, b]) else "the tip cannot reach that height from there")
            what = _point_name(owner, bool(np.allclose(points[p], self.polygon[max(owner, 0)])), self.polygon_roi)
            path = self.vertex_path(owner) if owner >= 0 else ("roi",)
            self.error(path, f"{what} ({x:.2f}, {y:.2f}) is out of reach of every base location (nearest: "
                             f"base_locations[{b}] at {r.distance[p, b]:.2f} m; {limits})")

    @functools.cached_property
    def dump_outline(self) -> np.ndarray:
        return dump_outline(self.spec)

    @functools.cached_property
    def dump_points(self) -> np.ndarray:
        """The dump area's centre, its outline every 0.25 m and a grid inside it (N, 2)."""
        outline, _ = sample_outline(self.dump_outline, 0.25)
        inside = polygon.grid_inside(self.dump_outline, SAMPLE_SPACING / 2)
        return np.vstack([[self.dump_centre], outline, inside.reshape(-1, 2)])

    @functools.cached_property
    def dump_centre(self) -> tuple[float, float]:
        d = self.spec.dump_site
        return (d.x, d.y) if d.is_disc else polygon_centroid(self.dump_outline)

    def dump_path(self) -> DataPath:
        """Where a message about the dump area's extent points: its radius, or its vertices."""
        return ("dump_site", "radius") if self.spec.dump_site.is_disc else ("dump_site", "vertices")

    def dump_shape(self) -> bool:
        """A polygonal dump area's edges do not cross and it has an area."""
        if self.spec.dump_site.is_disc:
            return True
        v = self.dump_outline
        crossing = polygon.self_intersection(v)
        if crossing is not None:
            i, j = crossing
            self.error(("dump_site", "vertices", j), f"the dump area's edges cross: the edge from vertices[{i}] and "
                                                     f"the edge from vertices[{j}] intersect; list the vertices in "
                                                     f"order around it")
            return False
        if abs(polygon.area(v)) < 1e-6:
            self.error(("dump_site", "vertices"), "the dump area has no area (its vertices lie on one line)")
            return False
        return True

    def dump_site(self) -> None:
        """The dump area: off the ROI, within reach everywhere, outside the tail-swing envelope (each base)."""
        if not self.dump_shape():
            return
        width = self.machine.spec.bucket.width
        points = self.dump_points
        gap = min(float(polygon.distances_to_polygon(points[i:i + _BLOCK], self.polygon).min())
                  for i in range(0, len(points), _BLOCK))  # in blocks: an array of points x vertices each
        if gap < width or polygon.contains(self.dump_outline, self.polygon).any():
            self.error(("dump_site",), f"the dump site is on (or within a bucket width of) the region of interest: "
                                       f"the dump area comes within {gap:.2f} m of it; keep {width:g} m between them")
            return
        self.dump_in_reach()
        self.dump_off_swing_envelope()

    def dump_limits(self, edge_height: float) -> tuple[float, float]:
        """Nearest and farthest distance from the swing axis the bucket can be held over at an edge height
        above track bottom (NaN, NaN: none)."""
        radii = np.arange(0.0, 15.0, 0.05)
        ok = can_dump_over(self.machine.kinematics, radii, edge_height)
        return (float(radii[ok].min()), float(radii[ok].max())) if ok.any() else (math.nan, math.nan)

    def dump_in_reach(self) -> None:
        """Each base location can dump on the area, and every part of it can be dumped on from some base location:
        the bucket can be held over the point with a load, its opened edge at the release height there. (A base
        location fills the part it reaches; a part no base location reaches would never be filled.)"""
        d = self.spec.dump_site
        points = self.dump_points
        edge = heights(self.spec.site.ground, points[:, 0], points[:, 1]) + d.release_height
        axes = np.array([[b.x, b.y] for b in self.bases])
        distance = np.linalg.norm(points[:, None, :] - axes[None, :, :], axis=-1)  # (P, B)
        ok = can_dump_over(self.machine.kinematics, distance, edge[:, None] - np.array([b.z for b in self.bases]))
        for i in np.flatnonzero(~ok.any(axis=0)):
            near, far = self.dump_limits(float(edge[0] - self.bases[i].z))
            limits = (f"it can dump between {near:.2f} and {far:.2f} m at that height" if np.isfinite(far)
                      else "it cannot lift the bucket that high there")
            self.error(("dump_site",), f"the dump site is out of reach from base_locations[{i}] "
                                       f"({distance[0, i]:.2f} m away; {limits})")
        if not ok.any(axis=0).all():
            return
        lost = np.flatnonzero(~ok.any(axis=1))
        if lost.size:
            worst = int(lost[np.argmax(distance[lost].min(axis=1))])
            i = int(np.argmin(distance[worst]))
            near, far = self.dump_limits(float(edge[worst] - self.bases[i].z))
            limits = (f"which can dump between {near:.2f} and {far:.2f} m at that height" if np.isfinite(far)
                      else "which cannot lift the bucket that high there")
            x, y = points[worst]
            self.error(self.dump_path(), f"part of the dump area is out of reach from every base location: "
                                         f"({x:.2f}, {y:.2f}) is {distance[worst, i]:.2f} m from the nearest, "
                                         f"base_locations[{i}], {limits}; make the area smaller or move it")

    def dump_off_swing_envelope(self) -> None:
        """The pile must not stand where the house and counterweight swing, at any base location."""
        d = self.spec.dump_site
        tail = self.machine.spec.upper.tail_swing_radius
        clear = envelope_clearance(self.dump_points, self.bases, tail)  # (P, B) outside each tail-swing circle
        for i in np.flatnonzero(clear.min(axis=0) < SWING_CLEARANCE):
            nearest = int(np.argmin(clear[:, i]))
            x, y = self.dump_points[nearest]
            short = SWING_CLEARANCE - clear[nearest, i]
            room = clear[0, i] - SWING_CLEARANCE  # how large a disc round the centre may be
            if d.is_disc and room > 0:
                fix, path = f"make the radius at most {room:.2f} m or move the area {short:.2f} m farther away", \
                    ("dump_site", "radius")
            elif d.is_disc:
                fix, path = f"move the area at least {short:.2f} m farther away", ("dump_site",)
            else:
                fix, path = f"move its edge at least {short:.2f} m farther away", ("dump_site", "vertices")
            self.error(path, f"the dump area comes within {clear[nearest, i] + tail:.2f} m of base_locations[{i}]'s "
                             f"swing axis (at ({x:.2f}, {y:.2f})), into the machine's tail-swing envelope: the house "
                             f"swings out to {tail:.2f} m (upper.tail_swing_radius) and the pile must stay "
                             f"{SWING_CLEARANCE:g} m clear of it; {fix}")

    # ------------------------------------------------------------------ target

    @functools.cached_property
    def cut_points(self) -> np.ndarray:
        """The ROI's vertices and a grid inside it at half the reach spacing (where fill is looked for)."""
        return np.vstack([self.polygon, polygon.grid_inside(self.polygon, SAMPLE_SPACING / 2)])

    def target_is_a_cut(self) -> None:
        points = self.cut_points
        fill = heights(self.spec.target, points[:, 0], points[:, 1]) - heights(
            self.spec.site.ground, points[:, 0], points[:, 1])
        worst = int(np.argmax(fill))
        threshold = self.spec.tolerances.tip_grading_threshold
        if fill[worst] > threshold:
            x, y = points[worst]
            self.error(("target",), f"the target lies {fill[worst]:.2f} m above the initial ground at ({x:.2f}, "
                                    f"{y:.2f}); earthcut only cuts, and fills at most the tip-grading threshold "
                                    f"({threshold:g} m)")

    # ------------------------------------------------------------------ inspection

    def inspection(self) -> None:
        settings = self.spec.inspection
        if settings is None:
            return
        lo, hi = self.machine.kinematics.angle_min[0], self.machine.kinematics.angle_max[0]
        if not lo <= settings.boom_angle <= hi:
            self.error(("inspection", "boom_angle"),
                       f"the boom cannot hold {math.degrees(settings.boom_angle):g} deg; its range is "
                       f"{math.degrees(lo):.1f} to {math.degrees(hi):.1f} deg")


__all__ = ["check_mission"]


def _clip(start: tuple[float, float], direction: tuple[float, float], lo: np.ndarray,
          hi: np.ndarray) -> tuple[float, float] | None:
    """The part ``(t0, t1)`` of the segment ``start + t * direction`` (0 <= t <= 1) inside the box [lo, hi]."""
    t0, t1 = 0.0, 1.0
    for axis in range(2):
        p, d = start[axis], direction[axis]
        if d == 0.0:
            if not lo[axis] <= p <= hi[axis]:
                return None
            continue
        ta, tb = (lo[axis] - p) / d, (hi[axis] - p) / d
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    return (t0, t1) if t0 <= t1 else None


def _point_name(owner: int, at_vertex: bool, polygon_roi: bool) -> str:
    """How a reach sample is named in a message: a vertex or corner, a point on an edge, or inside."""
    if owner < 0:
        return "point inside the ROI"
    if polygon_roi:
        return f"vertex {owner}" if at_vertex else f"point on the edge from vertex {owner}"
    return "ROI corner" if at_vertex else "point on the ROI's edge"
