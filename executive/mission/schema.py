"""The mission file: what a person writes to give earthcut a job.

Pydantic models of every section. Units: metres and seconds; angles in degrees in
the file (radians once loaded, see :mod:`earthcut.model.units`). Site frame: x
forward from the first base location, z up. Checks that need more than one field
or the machine model (reach, spacing, files) are in :mod:`.checks`; this module
checks each value on its own.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationInfo, field_validator,
                      model_validator)

from earthcut.model.dump_area import PILE_CLEARANCE
from earthcut.model.georeference import Georeference
from earthcut.model.machine_file import MachineSpec
from earthcut.model.terrain import TerrainSpec
from earthcut.model.units import degrees, to_radians

from .zones import Zones

Point2 = tuple[float, float]
Positive = Annotated[float, Field(gt=0)]

#: the crawler headings a file may give [deg]: up to a whole turn either way, like the ROI's heading;
#: outside it a value is a mistake (400 for 40), not a heading worth normalising
YAW_RANGE = (-360.0, 360.0)
#: most vertices of a polygon (the ROI, a dump area): the edge-crossing check compares every pair
MAX_VERTICES = 200


def _yaw_in_range(value: float) -> float:
    """A heading in degrees within :data:`YAW_RANGE`, with a message that gives the range."""
    lo, hi = YAW_RANGE
    if not lo <= value <= hi:
        raise ValueError(f"a heading is from {lo:g} to {hi:g} deg (got {value:g})")
    return value


#: a crawler heading: degrees in the file within YAW_RANGE, radians once loaded
Yaw = Annotated[float, Field(json_schema_extra={"unit": "deg", "minimum": YAW_RANGE[0], "maximum": YAW_RANGE[1]}),
                AfterValidator(_yaw_in_range), AfterValidator(to_radians)]

#: radius of a dump area a mission does not size [m]: a 1.27 m^3 bucket's load piles about 1.1 m wide at
#: the angle of repose, so this holds two or three loads; size it for the mission's cut
DEFAULT_DUMP_RADIUS = 1.5


class _Strict(BaseModel):
    # allow_inf_nan: a NaN or infinite coordinate or size would pass every range check and the
    # geometry checks would fail on it with a traceback instead of a located message
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


def _name_or_mapping(value: Any) -> str:
    return "inline" if isinstance(value, dict) else "name"


# ----------------------------------------------------------------------------- site and target


class SiteArea(_Strict):
    """The rectangle of the site that the backend models (ground, soil, sensors)."""

    x: tuple[float, float] = Field(description="[min, max] along site x [m]")
    y: tuple[float, float] = Field(description="[min, max] along site y [m]")

    @field_validator("x", "y")
    @classmethod
    def _ordered(cls, value: tuple[float, float]) -> tuple[float, float]:
        if value[0] >= value[1]:
            raise ValueError(f"must be [min, max] with min < max (got [{value[0]:g}, {value[1]:g}])")
        return value


class Site(_Strict):
    """The site as it is before the mission: its extent and its initial ground."""

    area: SiteArea
    cell: float = Field(0.1, gt=0, le=1.0, description="grid spacing the backend models the ground with [m]")
    ground: TerrainSpec = Field(description="initial terrain (plane, slope, slope_crater, uneven, heightmap or "
                                            "landxml)")
    georeference: Georeference | None = Field(
        None, description="where the site frame lies in the projected coordinate system the LandXML files (landxml "
                          "terrains) are written in; leave out when they are in site coordinates")


# ----------------------------------------------------------------------------- region of interest


class RectangleRoi(_Strict):
    """A rectangle in the site frame: ``depth`` along ``heading`` (away from the machine), ``width`` across."""

    kind: Literal["rectangle"]
    centre: Point2 = Field(description="site [x, y] of the centre [m]")
    depth: Positive = Field(description="extent along the heading [m]")
    width: Positive = Field(description="extent across the heading [m]")
    heading: degrees(ge=-360, le=360) = Field(0.0, description="direction of the depth axis from site +x [deg]")


class PolygonRoi(_Strict):
    """A simple polygon in the site frame, vertices in order (either way round)."""

    kind: Literal["polygon"]
    vertices: list[Point2] = Field(min_length=3, max_length=MAX_VERTICES,
                                   description=f"site [x, y] of each vertex [m], 3 to {MAX_VERTICES}")


Roi = Annotated[RectangleRoi | PolygonRoi, Field(discriminator="kind")]


# ----------------------------------------------------------------------------- tolerances


class InspectionCriteria(_Strict):
    """When an inspection passes: statistics of |reconstruction - target| over the ROI."""

    max_mean_abs_error: Positive = Field(0.10, description="mean absolute elevation error [m]")
    max_error_std: Positive = Field(0.10, description="standard deviation of the absolute error [m]")
    min_coverage: float = Field(0.9, gt=0, le=1, description="share of ROI cells the reconstruction covers")


class Tolerances(_Strict):
    final: Positive = Field(description="digging at a base location ends when |error| <= final over `fraction` of "
                                        "its share of the ROI, on the map [m]")
    fraction: float = Field(0.95, gt=0, le=1,
                            description="share of the base location's ROI cells that must be within `final` on the "
                                        "map (the map's own error on untouched ground puts a few cells past a tight "
                                        "tolerance; see docs/missions.md)")
    final_mean: Positive | None = Field(
        None, description="digging at a base location also needs the mean |error| over its share on the map at most "
                          "this [m] (a finish: `final` bounds each cell, this the whole surface), unless the planner "
                          "has nothing more it can dig there; default: no mean criterion")
    final_p95: Positive | None = Field(
        None, description="digging at a base location also needs the 95th percentile of |error| over its share on "
                          "the map at most this [m] (a narrow strip, a toe, left high within `final` counts), unless "
                          "the planner has nothing more it can dig there; default: no percentile criterion")
    tip_grading_threshold: Positive = Field(
        description="switch from normal digging to tip grading once the remaining |error| is below this [m]")
    inspection: InspectionCriteria = Field(default_factory=InspectionCriteria)

    @field_validator("final_mean", "final_p95")
    @classmethod
    def _below_final(cls, value: float | None, info: ValidationInfo) -> float | None:
        final = info.data.get("final")
        if value is not None and final is not None and value > final:
            raise ValueError(f"must be at most the final tolerance ({final:g} m), got {value:g} m")
        return value

    @field_validator("tip_grading_threshold")
    @classmethod
    def _above_final(cls, value: float, info: ValidationInfo) -> float:
        final = info.data.get("final")
        if final is not None and value <= final:
            raise ValueError(f"must be larger than the final tolerance ({final:g} m), got {value:g} m")
        return value


# ----------------------------------------------------------------------------- places


class BaseLocation(_Strict):
    """Where the crawler stands to work: the swing axis position and the crawler heading."""

    x: float = Field(description="[m]")
    y: float = Field(description="[m]")
    yaw: Yaw = Field(0.0, description="crawler heading from site +x [deg], -360 to 360")
    z: float | None = Field(None, description="track-bottom height [m]; default: the initial ground there")


class DumpSite(_Strict):
    """Where the bucket is emptied: an area of the site that the spoil pile fills, load by load — a disc
    (``x``, ``y``, ``radius``) or a polygon (``vertices``)."""

    x: float | None = Field(None, description="centre of a round dump area [m]")
    y: float | None = Field(None, description="centre of a round dump area [m]")
    radius: float | None = Field(None, gt=0, le=50, description="radius of a round dump area [m]; default "
                                                                f"{DEFAULT_DUMP_RADIUS:g} m")
    vertices: list[Point2] | None = Field(None, min_length=3, max_length=MAX_VERTICES,
                                          description="corners of a polygonal dump area, in order (either way round) "
                                                      f"[m], 3 to {MAX_VERTICES}; instead of x, y and radius")
    release_height: float = Field(1.5, gt=0, le=8, description="height of the cutting edge above the original ground "
                                                               "when dumping [m] (higher where the pile, as the map "
                                                               "sees it, would come within the clearance)")
    max_pile_height: float | None = Field(None, gt=0, description="highest the pile may rise above the original "
                                                                  "ground [m]; default: release_height less "
                                                                  f"{PILE_CLEARANCE:g} m; below release_height")

    @field_validator("max_pile_height")
    @classmethod
    def _below_release(cls, value: float | None, info: ValidationInfo) -> float | None:
        release = info.data.get("release_height")
        if release is None:
            return value
        if value is None and release - PILE_CLEARANCE <= 0.0:
            raise ValueError(f"release_height {release:g} m leaves no room for a pile {PILE_CLEARANCE:g} m below it; "
                             f"give max_pile_height")
        if value is not None and value >= release:
            raise ValueError(f"must be below the release height ({release:g} m), got {value:g} m")
        return value

    @model_validator(mode="after")
    def _disc_or_polygon(self) -> "DumpSite":
        disc = (self.x, self.y, self.radius)
        if self.vertices is not None and any(v is not None for v in disc):
            raise ValueError("give either x, y (and radius) for a round dump area or vertices for a polygon, not both")
        if self.vertices is None and (self.x is None or self.y is None):
            raise ValueError("give x and y (the centre of a round dump area, with radius) or vertices (a polygon)")
        return self

    @property
    def is_disc(self) -> bool:
        return self.vertices is None

    @property
    def disc_radius(self) -> float:
        """``radius``, or its default."""
        return self.radius if self.radius is not None else DEFAULT_DUMP_RADIUS

    @property
    def pile_limit(self) -> float:
        """``max_pile_height``, or its default."""
        return self.max_pile_height if self.max_pile_height is not None else self.release_height - PILE_CLEARANCE


class InspectionSettings(_Strict):
    """The inspection sweep: swing-only motion at a fixed boom angle while capturing stereo pairs."""

    swing_range: degrees(gt=0, le=360) = Field(60.0, description="total swing of the sweep, centred on the ROI [deg]")
    boom_angle: degrees(ge=-90, le=90) = Field(20.0, description="boom angle held during the sweep [deg]")
    stereo_pairs: int = Field(12, ge=2, le=500, description="stereo pairs captured over the sweep")


# ----------------------------------------------------------------------------- plugins and backend


class PluginChoice(_Strict):
    """A plugin by name with its own config section (validated against the plugin's ``Config``)."""

    name: str
    config: dict[str, Any] = Field(default_factory=dict)


PluginRef = Annotated[
    Annotated[str, Tag("name")] | Annotated[PluginChoice, Tag("inline")],
    Discriminator(_name_or_mapping),
    Field(description="a plugin name, or {name: ..., config: {...}}"),
]


class Plugins(_Strict):
    """Which plugin fills each slot."""

    mapping: PluginRef
    planning: PluginRef
    mpc: PluginRef
    inspection: PluginRef | None = Field(
        None, description="optional: 'none' (or leaving it out) means no inspection plugin is chosen")


class BackendChoice(BaseModel):
    """The backend by ``kind``; every other key is its config (validated against the backend's ``Config``)."""

    model_config = ConfigDict(extra="allow", frozen=True, validate_default=True)

    kind: str = Field(description="entry-point name of the backend, e.g. sim or can")

    @property
    def config(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


# ----------------------------------------------------------------------------- executive and tree


class OperatorStationSettings(_Strict):
    """The remote all-stop, pause and resume (docs/site-safety.md): UDP datagrams on 127.0.0.1."""

    port: int = Field(0, ge=0, le=65535, description="UDP port on 127.0.0.1 the run listens on (0: any free one; "
                                                     "the run writes the port it took into operator.json in its "
                                                     "run folder)")
    heartbeat: bool = Field(True, description="need a heartbeat from the operator station: the machine does not "
                                              "move before the first, and stops when one is overdue; false: the "
                                              "run only takes STOP, PAUSE and RESUME")
    heartbeat_timeout_s: float = Field(0.5, gt=0, le=10, description="a heartbeat overdue by this much wall time "
                                                                     "stops the machine [s]")
    connect_timeout_s: float = Field(30.0, gt=0, le=3600, description="stop the run when no first heartbeat "
                                                                      "comes within this much wall time of its "
                                                                      "start [s]")


class ExecutiveSettings(_Strict):
    tick_rate_hz: float = Field(10.0, gt=0, le=100, description="tree ticks per second of machine time [Hz]")
    max_duration_s: float = Field(4 * 3600.0, gt=0, description="stop the mission after this much machine time [s]")
    max_dig_cycles: int = Field(80, ge=1, description="failed dig cycles in one round of digging at a base location "
                                                      "before the round fails (each re-dig after a failed "
                                                      "inspection, and the revisit, is a new round)")
    max_inspections: int = Field(3, ge=1, description="inspections (and re-digs) per visit of a base location before "
                                                      "giving up")
    operator_station: OperatorStationSettings | None = Field(
        None, description="listen for an operator station's heartbeat, STOP, PAUSE and RESUME (earthcut stop, "
                          "pause, resume-run, operator); leave out for none")
    area_watch: bool = Field(True, description="the default tree's AreaClear? guard: LiDAR points in the swing "
                                               "envelope the map does not explain (a person, a vehicle) hold the "
                                               "machine until the area is clear and an operator confirms "
                                               "(docs/site-safety.md); without an operator station a hold lasts to "
                                               "the end of the run; false turns it off (a site kept clear of people "
                                               "by other means)")


class Calibration(_Strict):
    """Where the sensor extrinsics come from (checked by the tree's CalibrationLoaded?)."""

    file: str | None = Field(None, description="calibration file, relative to the mission file: what earthcut "
                                               "calibrate writes (calibration.yaml), or YAML sensor -> {xyz, rpy} "
                                               "(m, deg; mounts in their link frames); the sensor poses the mapping "
                                               "and inspection use come from it. Leave out for the machine file's "
                                               "nominal mounts")
    allow_nominal: bool | None = Field(None, description="whether the machine file's nominal extrinsics may be used "
                                                         "without a calibration file; default: yes in simulation, "
                                                         "no on a real machine")


class TreeSection(_Strict):
    """A task tree written in the file, or in a BehaviorTree.CPP XML file (see docs/missions.md, 'tree'); checked
    node by node at load."""

    root: Any = Field(None, description="the root node: {NodeType: {name: ..., ...}}")
    subtrees: dict[str, Any] = Field(default_factory=dict, description="named subtrees, referenced by {Subtree: NAME}")
    file: str | None = Field(None, description="a BehaviorTree.CPP v4 XML tree file, relative to this file, instead "
                                               "of root and subtrees")

    @model_validator(mode="after")
    def _root_or_file(self) -> "TreeSection":
        if self.file is not None and (self.root is not None or self.subtrees):
            raise ValueError("give either file (an XML tree) or root and subtrees, not both")
        if self.file is None and self.root is None:
            raise ValueError("a tree needs its root node (root:), or an XML tree file (file:)")
        return self


# ----------------------------------------------------------------------------- the mission


MachineRef = Annotated[
    Annotated[str, Tag("name")] | Annotated[MachineSpec, Tag("inline")],
    Discriminator(_name_or_mapping),
    Field(description="built-in machine name (hx300), a machine file path relative to this file, or the machine "
                      "inline"),
]


class Mission(_Strict):
    """A whole mission file."""

    name: str = Field(min_length=1)
    description: str = ""
    machine: MachineRef = "hx300"
    site: Site
    target: TerrainSpec = Field(description="target landscape in the ROI (same kinds as the site ground)")
    roi: Roi
    tolerances: Tolerances
    base_locations: list[BaseLocation] = Field(min_length=1, description="visited in order; the first is the start")
    dump_site: DumpSite
    inspection: InspectionSettings | None = Field(
        None, description="inspection after digging at each base location; leave out for none")
    plugins: Plugins
    backend: BackendChoice = Field(default_factory=lambda: BackendChoice(kind="sim"))
    executive: ExecutiveSettings = Field(default_factory=ExecutiveSettings)
    calibration: Calibration = Field(default_factory=Calibration)
    tree: TreeSection | None = Field(None, description="the task tree; leave out for the default excavation tree")
    zones: Zones = Field(default_factory=Zones, description="exclusion zones, overhead lines and buried services "
                                                            "the machine keeps out of (docs/missions.md, 'Zones'); "
                                                            "leave out for none")

    @model_validator(mode="before")
    @classmethod
    def _none_plugin(cls, data: Any) -> Any:
        """``plugins.inspection: none`` means no inspection plugin."""
        if isinstance(data, dict) and isinstance(data.get("plugins"), dict):
            if str(data["plugins"].get("inspection", "")).lower() == "none":
                plugins = dict(data["plugins"])
                plugins["inspection"] = None
                data = {**data, "plugins": plugins}
        return data
