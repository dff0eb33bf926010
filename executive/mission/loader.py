"""Loading a mission file: YAML -> schema -> files and machine -> plugins -> tree -> semantic checks.

Every mistake comes back as a located message (``FILE:LINE:COL: field.path: message``)
in one :class:`ConfigError` — all of them at once where the earlier steps allow it.
Things that are not the author's mistake but limit what can be checked (a plugin that
is installed but fails to import, so its config cannot be validated) are warnings.

The map covers the site: a mapping plugin whose config has ``x_range`` and ``y_range``
gets them from ``site.area`` where the mission leaves them out, and an extent the
mission gives must cover the ROI (see :func:`_site_extent`, :func:`_check_map_extent`).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pydantic

from earthcut.model import machine as machine_module
from earthcut.model.dump_area import DumpArea
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.machine import Machine, build_machine, load_machine
from earthcut.model.georeference import Georeference
from earthcut.model.terrain import (HeightMapTerrain, LandXmlTerrain, TerrainSpec, UnevenTerrain, heights,
                                    landxml_heights, rasterize)
from earthcut.model.zones import SiteZones
from earthcut.model.yamlfile import (ConfigError, DataPath, Located, LocatedData,
                                     read_yaml, validate)

from ..registry import PLUGIN_FAMILIES, Entry, LoadFailed, Registry, UnknownEntry, default_registry
from ..tree.declared import plugin_users
from ..tree.default import default_tree_document
from ..tree.parse import located_at, parse_tree, prefixed
from ..tree.spec import NodeSpec
from ..tree.source import tree_file, tree_source
from ..tree.wiring import check_wiring
from .schema import Mission, PluginChoice, RectangleRoi

if TYPE_CHECKING:
    from earthcut.behaviours.context import MissionContext

#: name under which a default tree is reported (it has no file)
DEFAULT_TREE_FILE = "<default tree>"

#: a mapping plugin's config fields for its grid's site-frame extent, by site axis
MAP_EXTENT_FIELDS = {"x_range": "x", "y_range": "y"}


class Selection:
    """A plugin or backend chosen by the mission, with its validated config.

    ``cls`` is the member's class, imported when first asked for: checking a mission needs
    only its config (:meth:`Entry.config_model`), so ``earthcut validate`` never imports a
    solver. It is None when the class fails to load, and ``load_error`` says why.

    ``config`` is the class's Config instance. For one of earthcut's own members that the
    mission gives no config section, it is the Config's defaults, made when first asked for:
    checking such a mission imports no config module (every built-in member's defaults
    validate; tests/test_executive_registry.py checks).
    """

    __slots__ = ("family", "name", "_config", "_cls", "_load_error", "_entry", "_defaults_of")

    def __init__(self, family: str, name: str, config: Any, cls: Any = None, load_error: str | None = None, *,
                 entry: Entry | None = None, defaults_of: Entry | None = None):
        self.family, self.name = family, name
        self._config = config  # the class's Config instance; the raw mapping when its config could not be loaded
        self._defaults_of = defaults_of  # the entry whose Config's defaults ``config`` is, until first asked for
        self._cls, self._load_error = cls, load_error
        self._entry = entry if cls is None and load_error is None else None  # loads cls on first use

    @property
    def config(self) -> Any:
        if self._defaults_of is not None:
            entry, self._defaults_of = self._defaults_of, None
            self._config = entry.config_model()()
        return self._config

    @config.setter
    def config(self, value: Any) -> None:
        self._config, self._defaults_of = value, None

    def _resolve(self) -> None:
        if self._entry is not None:
            entry, self._entry = self._entry, None
            self._cls = entry.try_load()
            self._load_error = entry.error

    @property
    def cls(self) -> Any:
        self._resolve()
        return self._cls

    @property
    def load_error(self) -> str | None:
        self._resolve()
        return self._load_error

    def __repr__(self) -> str:
        cls = "not loaded yet" if self._entry is not None else self._cls
        config = "its defaults, not made yet" if self._defaults_of is not None else repr(self._config)
        return f"Selection({self.family!r}, {self.name!r}, {config}, cls={cls!r})"


@dataclass
class LoadedMission:
    """A mission that passed every check: the schema, the machine, its plugins and its tree."""

    path: Path
    spec: Mission
    machine: Machine
    located: LocatedData
    plugins: dict[str, Selection | None]
    backend: Selection
    tree: NodeSpec
    tree_is_default: bool
    warnings: list[Located] = field(default_factory=list)
    #: per base location, the ROI points its planner can finish (None: the planner cannot tell)
    finishable: Any = None
    #: the BehaviorTree.CPP XML file the tree is read from (``tree: {file:}``), None for a YAML or default tree:
    #: ``earthcut run`` builds it with py_trees' XML parser (:mod:`earthcut.executive.tree.xml_pytrees`)
    tree_file: Path | None = None

    @property
    def name(self) -> str:
        return self.spec.name

    def base_poses(self) -> list[BasePose]:
        return base_poses(self.spec)

    def roi_polygon(self) -> np.ndarray:
        return roi_polygon(self.spec)

    def limits(self) -> dict[str, int]:
        """The ``executive`` limits a tree's decorators may count by name (``num_failures: max_dig_cycles``)."""
        e = self.spec.executive
        return {"max_dig_cycles": e.max_dig_cycles, "max_inspections": e.max_inspections}

    def context(self) -> MissionContext:
        """A fresh context for this mission's tree: its machine and limits (the runner binds a backend later)."""
        from earthcut.behaviours.context import MissionContext  # noqa: PLC0415 - a run's, not a check's

        return MissionContext(machine=self.machine, limits=self.limits())

    def dump_point(self) -> tuple[float, float, float]:
        """The dump area's centre at its release height above the initial ground."""
        area = self.dump_area()
        x, y = area.centre
        return x, y, float(heights(self.spec.site.ground, x, y)) + area.release_height

    def dump_area(self) -> DumpArea:
        """The dump area, with the initial ground under it on the site's cell (:mod:`earthcut.model.dump_area`)."""
        return dump_area(self.spec)

    def site_zones(self) -> SiteZones:
        """The mission's zones (:mod:`earthcut.model.zones`); none when it has no ``zones:`` section."""
        return site_zones(self.spec)


# ----------------------------------------------------------------------------- geometry helpers


def roi_polygon(spec: Mission) -> np.ndarray:
    """ROI vertices (N, 2) in the site frame."""
    roi = spec.roi
    if isinstance(roi, RectangleRoi):
        c, s = np.cos(roi.heading), np.sin(roi.heading)
        along, across = np.array([c, s]), np.array([-s, c])
        centre = np.array(roi.centre)
        return np.array([centre + a * roi.depth / 2 * along + b * roi.width / 2 * across
                         for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return np.array(roi.vertices, dtype=float)


def dump_outline(spec: Mission) -> np.ndarray:
    """The dump area's polygon (N, 2): its vertices, or the disc's (:meth:`DumpArea.disc`)."""
    d = spec.dump_site
    if d.is_disc:
        return DumpArea.disc(d.x, d.y, d.disc_radius, d.release_height, d.pile_limit).outline
    return np.array(d.vertices, dtype=float)


def dump_area(spec: Mission) -> DumpArea:
    """The mission's dump area; its floor is the initial ground over the area (and a cell around it). Its
    ``keep_out`` is the mission's exclusion zones and overhead lines, which the swing to and from it must not pass
    over or near."""
    d, cell = spec.dump_site, spec.site.cell
    outline = dump_outline(spec)
    (x0, y0), (x1, y1) = outline.min(axis=0) - cell, outline.max(axis=0) + cell
    grid = GridSpec.covering((float(x0), float(x1)), (float(y0), float(y1)), cell)
    floor = HeightMap(grid, rasterize(spec.site.ground, grid))
    zones = site_zones(spec)
    return DumpArea(outline, d.release_height, d.pile_limit, floor, keep_out=zones.exclusions + zones.lines)


def site_zones(spec: Mission) -> SiteZones:
    """The mission's ``zones:`` as :class:`SiteZones` (a buried service's ground: the initial ground, on the site's
    cell)."""
    return spec.zones.site_zones(spec.site.ground, spec.site.cell)


def base_poses(spec: Mission) -> list[BasePose]:
    """Base locations as poses; a missing z is the initial ground height there."""
    poses = []
    for b in spec.base_locations:
        z = b.z if b.z is not None else float(heights(spec.site.ground, b.x, b.y))
        poses.append(BasePose(b.x, b.y, z, b.yaw))
    return poses


# ----------------------------------------------------------------------------- loading


def load_mission(path: str | Path, registry: Registry | None = None) -> LoadedMission:
    """Load and check a mission file; :class:`ConfigError` lists every located mistake."""
    registry = registry or default_registry()
    path = Path(path)
    located = read_yaml(path)
    if not isinstance(located.data, dict):
        raise ConfigError([located.locate((), message="a mission file is a mapping of sections (name:, site:, ...)")])
    spec = validate(Mission, located)
    errors: list[Located] = []
    warnings: list[Located] = []

    spec = _resolve_terrain_files(spec, located, path.parent, errors)
    machine = _machine(spec, located, path.parent, errors)
    if machine is not None:
        _check_calibration_file(spec, located, path.parent, machine, errors)
    plugins = {family: _plugin(spec, located, family, registry, errors, warnings) for family in PLUGIN_FAMILIES}
    backend = _backend(spec, located, registry, errors, warnings)
    tree, is_default = _tree(spec, located, registry, errors)

    if machine is not None and not errors:
        from .checks import check_mission  # noqa: PLC0415 - checks imports this module

        errors.extend(check_mission(spec, machine, located))
    finish = None
    if machine is not None and not errors and plugins.get("planning") is not None:
        from .achievable import check_finishable  # noqa: PLC0415 - asks the planning plugin

        planning = plugins["planning"]
        if planning.cls is not None:  # the planner itself, loaded only now: the other checks need its config alone
            found, finish = check_finishable(planning.cls(machine, planning.config), spec.target, roi_polygon(spec),
                                             base_poses(spec), located)
            errors.extend(found)
        elif isinstance(planning.config, pydantic.BaseModel):  # its config loaded, the planner not: say so here
            failed = LoadFailed("planning", planning.name, str(planning.load_error))
            where = ("plugins", "planning", "name") if _exists(located, ("plugins", "planning", "name")) \
                else ("plugins", "planning")
            warnings.append(located.locate(where, message=f"warning: {failed}; what the base locations can finish "
                                                          f"was not checked"))
    if tree is not None and not errors:
        warnings.extend(_unchosen_plugins(tree, plugins, located))
    if spec.inspection is not None and spec.plugins.inspection is None and is_default:
        warnings.append(located.locate(("inspection",), message="warning: an inspection sweep is set but no "
                                                                 "inspection plugin is chosen (plugins.inspection); "
                                                                 "the task will not inspect"))
    if errors:
        raise ConfigError(sorted(errors, key=lambda m: (m.file != str(path), m.file, m.line, m.column)))
    assert machine is not None and tree is not None and backend is not None
    return LoadedMission(path, spec, machine, located, plugins, backend, tree, is_default, warnings, finish,
                         None if is_default else tree_file(located))


# ----------------------------------------------------------------------------- files


def _resolve_terrain_files(spec: Mission, located: LocatedData, base_dir: Path, errors: list[Located]) -> Mission:
    georeference = spec.site.georeference
    ground = _resolve_terrain(spec.site.ground, ("site", "ground"), located, base_dir, errors, georeference)
    target = _resolve_terrain(spec.target, ("target",), located, base_dir, errors, georeference)
    return spec.model_copy(update={"site": spec.site.model_copy(update={"ground": ground}), "target": target})


def _resolve_terrain(terrain: TerrainSpec, path: DataPath, located: LocatedData, base_dir: Path,
                     errors: list[Located], georeference: Georeference | None = None) -> TerrainSpec:
    if isinstance(terrain, UnevenTerrain):
        base = _resolve_terrain(terrain.base, path + ("base",), located, base_dir, errors, georeference)
        return terrain.model_copy(update={"base": base})
    if isinstance(terrain, LandXmlTerrain):
        return _resolve_landxml(terrain, path, located, base_dir, errors, georeference)
    if not isinstance(terrain, HeightMapTerrain):
        return terrain
    file = terrain.file if terrain.file.is_absolute() else base_dir / terrain.file
    where = path + ("file",)
    if not _is_file(file):
        errors.append(located.locate(where, message=f"height-map file not found: {file}"))
        return terrain
    if file.suffix not in (".npy", ".csv"):
        errors.append(located.locate(where, message=f"a height map is a .npy or .csv file (got {file.name})"))
        return terrain
    resolved = terrain.model_copy(update={"file": file})
    try:
        heights(resolved, np.zeros(1), np.zeros(1))
    except (OSError, ValueError, EOFError) as exc:  # EOFError: an empty .npy file
        errors.append(located.locate(where, message=f"cannot read height map {file}: {exc}"))
    return resolved


def _resolve_landxml(terrain: LandXmlTerrain, path: DataPath, located: LocatedData, base_dir: Path,
                     errors: list[Located], georeference: Georeference | None) -> LandXmlTerrain:
    """A LandXML terrain with its file relative to the mission's folder and the site's georeference, read once here
    (and cached): a mistake in the file is located in it, with a pointer at the terrain's ``file``; a surface the
    file lacks is located at ``surface``; a file naming another EPSG code than ``site.georeference.crs`` is refused."""
    from earthcut.model.landxml import LandXmlError  # noqa: PLC0415 - only for a mission with a LandXML terrain

    file = terrain.file if terrain.file.is_absolute() else base_dir / terrain.file
    where = path + ("file",)
    if not _is_file(file):
        errors.append(located.locate(where, message=f"LandXML file not found: {file}"))
        return terrain
    resolved = terrain.model_copy(update={"file": file, "georeference": terrain.georeference or georeference})
    try:
        surface = landxml_heights(file, terrain.surface).surface  # type: ignore[attr-defined]
    except LandXmlError as exc:
        if exc.kind == "surface":
            at = path + ("surface",) if _exists(located, path + ("surface",)) else where
            errors.append(located.locate(at, message=f"{exc.message} ({exc.file}:{exc.line})"))
        else:
            errors.append(located.locate(where, message=f"the LandXML file {file} has a mistake (below)"))
            errors.append(Located(exc.file, exc.line, exc.column, exc.element, exc.message))
        return resolved
    except (OSError, UnicodeError) as exc:
        errors.append(located.locate(where, message=f"cannot read LandXML file {file}: {exc}"))
        return resolved
    given = resolved.georeference
    if surface.epsg is not None and given is not None and given.epsg() is not None and given.epsg() != surface.epsg:
        crs_path = ("site", "georeference", "crs") if terrain.georeference is None else path + ("georeference", "crs")
        errors.append(located.locate(crs_path, message=f"{given.crs!r} is not the coordinate system of {file} "
                                                       f"(EPSG:{surface.epsg})"))
    return resolved


def _check_calibration_file(spec: Mission, located: LocatedData, base_dir: Path, machine: Machine,
                            errors: list[Located]) -> None:
    """A referenced calibration file must exist, parse, name every sensor and belong to the mission's machine: the
    mission's ``calibration.file``, or where it names none the machine file's ``calibration`` (located there)."""
    name = spec.calibration.file
    where: DataPath = ("calibration", "file")
    if name is None:
        file = machine.calibration_path()
        if file is None:
            return
        if isinstance(spec.machine, str):  # a machine file: its own line
            located, where = read_yaml(Path(machine.source)), ("calibration",)
        else:  # inline: the mission's machine: section
            where = ("machine", "calibration")
    else:
        file = Path(name) if Path(name).is_absolute() else base_dir / name
    if not _is_file(file):
        errors.append(located.locate(where, message=f"calibration file not found: {file}"))
        return
    from earthcut.model.calibration.extrinsics import ExtrinsicsError, load_extrinsics  # noqa: PLC0415 - one file

    try:
        load_extrinsics(file, machine)
    except ExtrinsicsError as problem:
        errors.append(located.locate(where, message=f"calibration file {file}: {problem}"))


def _is_file(path: Path) -> bool:
    """Whether ``path`` is a file; a name the system cannot look up (too long, say) is not one."""
    try:
        return path.is_file()
    except (OSError, ValueError):  # ENAMETOOLONG is raised, not answered False
        return False


def builtin_machines() -> dict[str, Path]:
    """Machine files shipped with earthcut, by name (``hx300``)."""
    folder = machine_module.default_machine_path().parent
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


@functools.lru_cache(maxsize=16)
def _load_machine_file(resolved: str, mtime_ns: int, given: str) -> Machine:
    return load_machine(given)


def load_machine_file(path: str | Path) -> Machine:
    """A machine file, loaded once per file version (missions share machines); errors name ``path`` as given."""
    resolved = Path(path).resolve()
    return _load_machine_file(str(resolved), resolved.stat().st_mtime_ns, str(path))


def _machine(spec: Mission, located: LocatedData, base_dir: Path, errors: list[Located]) -> Machine | None:
    ref = spec.machine
    if not isinstance(ref, str):  # inline: its mistakes are located in the mission file
        try:
            return build_machine(ref, located.sub(("machine",)))
        except ConfigError as exc:
            errors.extend(prefixed(exc.messages, ("machine",)))
            return None
    builtin = builtin_machines()
    file = builtin.get(ref) or (Path(ref) if Path(ref).is_absolute() else base_dir / ref)
    if not _is_file(file):
        errors.append(located.locate(("machine",), message=f"machine file not found: {file} (built-in machines: "
                                                           f"{', '.join(builtin) or 'none'})"))
        return None
    try:
        return load_machine_file(file)
    except ConfigError as exc:  # located in the machine file; say so at the mission's machine: too
        count = len(exc.messages)
        errors.append(located.locate(("machine",), message=f"the machine file {file} has {count} "
                                                           f"mistake{'s' if count != 1 else ''} (below)"))
        errors.extend(exc.messages)
        return None


# ----------------------------------------------------------------------------- plugins and backend


def _validate_config(model: Any, owner: Any, data: dict[str, Any], path: DataPath, located: LocatedData,
                     errors: list[Located], filled_note: str = "") -> Any:
    """``data`` validated against the member's Config ``model``; ``owner`` names the member in messages."""
    if not (isinstance(model, type) and issubclass(model, pydantic.BaseModel)):
        errors.append(located.locate(path, message=f"{owner!r} has no pydantic Config model"))
        return None
    try:
        if _exists(located, path):
            return validate(model, located_at(located, path, data))
        return model.model_validate(data)
    except ConfigError as exc:
        for message in prefixed(exc.messages, path):  # the note only where a field of the section is not to blame
            blamed = tuple(message.path[len(path):len(path) + 1])
            errors.append(message if blamed else dataclasses.replace(message, message=message.message + filled_note))
        return None
    except pydantic.ValidationError as exc:  # defaults of the model itself are incomplete, or the filled ones
        what = "" if filled_note else "needs a config section: "
        errors.append(located.locate(path, message=f"{what}{exc.errors()[0]['msg']}{filled_note}"))
        return None


def _exists(located: LocatedData, path: DataPath) -> bool:
    return tuple(path) in located.value_marks


def _plugin(spec: Mission, located: LocatedData, family: str, registry: Registry, errors: list[Located],
            warnings: list[Located]) -> Selection | None:
    ref = getattr(spec.plugins, family)
    if ref is None:
        return None
    choice = ref if isinstance(ref, PluginChoice) else PluginChoice(name=ref)
    path: DataPath = ("plugins", family)
    name_path = path + ("name",) if isinstance(ref, PluginChoice) else path
    fill = functools.partial(_site_extent, spec, choice.config) if family == "mapping" else None
    selection = _select(family, choice.name, choice.config, name_path, path + ("config",), located, registry,
                        errors, warnings, fill)
    if family == "mapping" and selection is not None and isinstance(selection.config, pydantic.BaseModel):
        errors.extend(_check_map_extent(spec, located, selection.config, choice.config, path + ("config",)))
    return selection


def _site_extent(spec: Mission, given: dict[str, Any], model: Any) -> dict[str, Any]:
    """The extent fields of a mapping plugin's config (its Config ``model``) the mission leaves out, from
    ``site.area``.

    Why: a map smaller than the site drops every point outside it without a word (a
    mission moved to x = 10..34 m fused 599 of 30,709 points under the old 40 m default).
    """
    model_fields = getattr(model, "model_fields", {})
    if not all(name in model_fields for name in MAP_EXTENT_FIELDS):
        return {}
    area = spec.site.area
    return {name: list(getattr(area, axis)) for name, axis in MAP_EXTENT_FIELDS.items() if name not in given}


def _check_map_extent(spec: Mission, located: LocatedData, config: Any, given: dict[str, Any],
                      config_path: DataPath) -> list[Located]:
    """An extent the mission gives must cover the ROI (else the map cannot see what the mission digs)."""
    polygon = roi_polygon(spec)
    messages = []
    for name, axis in MAP_EXTENT_FIELDS.items():
        if name not in given or not hasattr(config, name):
            continue
        lo, hi = getattr(config, name)
        column = polygon[:, 0 if axis == "x" else 1]
        if column.min() < lo or column.max() > hi:
            messages.append(located.locate(
                config_path + (name,),
                message=f"the map's extent [{lo:g}, {hi:g}] does not cover the ROI ({axis} {column.min():g} to "
                        f"{column.max():g} m); leave {name} out to map the site area "
                        f"({axis} {getattr(spec.site.area, axis)[0]:g} to {getattr(spec.site.area, axis)[1]:g} m)"))
    return messages


def _backend(spec: Mission, located: LocatedData, registry: Registry, errors: list[Located],
             warnings: list[Located]) -> Selection | None:
    kind_path: DataPath = ("backend", "kind") if _exists(located, ("backend", "kind")) else ("backend",)
    return _select("backends", spec.backend.kind, spec.backend.config, kind_path, ("backend",), located, registry,
                   errors, warnings)


def _select(family: str, name: str, config: dict[str, Any], name_path: DataPath, config_path: DataPath,
            located: LocatedData, registry: Registry, errors: list[Located], warnings: list[Located],
            fill: Any = None) -> Selection | None:
    """The chosen member and its validated config; ``fill(model)`` gives defaults from the mission for what
    ``config`` leaves out. Only the member's Config model is loaded (its class comes when first used), and for
    a built-in member given no config, not even that."""
    try:
        entry = registry.entry(family, name)
        if not config and fill is None and entry.builtin:  # its defaults, made when used (Selection.config)
            return Selection(family, name, None, entry=entry, defaults_of=entry)
        model = entry.config_model()
    except UnknownEntry as exc:
        errors.append(located.locate(name_path, message=str(exc)))
        return None
    except LoadFailed as exc:
        unchecked = "; its config section was not checked" if config else ""
        warnings.append(located.locate(name_path, message=f"warning: {exc}{unchecked}"))
        return Selection(family, name, config, None, exc.reason)
    filled = fill(model) if fill is not None else {}
    owner = entry.try_load() if entry.loaded else entry.source
    validated = _validate_config(model, owner, {**config, **filled}, config_path, located, errors,
                                 f" (with {', '.join(filled)} from site.area)" if filled else "")
    return Selection(family, name, validated, entry=entry) if validated is not None else None


# ----------------------------------------------------------------------------- tree


def _tree(spec: Mission, located: LocatedData, registry: Registry,
          errors: list[Located]) -> tuple[NodeSpec | None, bool]:
    is_default = spec.tree is None
    try:
        source = LocatedData(DEFAULT_TREE_FILE, {"tree": default_tree_document(spec)}) if is_default \
            else tree_source(located)  # the tree: section, or the XML file it names
        tree = parse_tree(source, ("tree",), registry)
        errors.extend(check_wiring(tree, source))  # every required input written, shared keys agree
        return tree, is_default
    except ConfigError as exc:
        errors.extend(exc.messages)
        return None, is_default


def _unchosen_plugins(tree: NodeSpec, plugins: dict[str, Selection | None], located: LocatedData) -> list[Located]:
    """Warn when the tree has leaves that call a plugin slot the mission leaves empty."""
    warnings = []
    leaves = ((node.leaf, node.name) for node in tree.walk() if node.leaf is not None)
    for family, names in sorted(plugin_users(leaves).items()):
        if plugins.get(family) is None:
            where = ("plugins", family) if _exists(located, ("plugins", family)) else ("plugins",)
            warnings.append(located.locate(where, message=f"warning: no {family} plugin is chosen, but the tree's "
                                                          f"{', '.join(names)} need{'s' if len(names) == 1 else ''} "
                                                          f"one; `earthcut run` will refuse to start"))
    return warnings


__all__ = ["DEFAULT_TREE_FILE", "LoadedMission", "Selection", "base_poses", "builtin_machines", "load_mission",
           "roi_polygon", "site_zones"]
