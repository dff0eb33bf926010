"""The mission schema: example missions, units at the file boundary, defaults, the committed JSON Schema."""

from __future__ import annotations

import json
import math
import typing
from pathlib import Path

import pydantic
import pytest
import yaml

from executive_fakes import FakeMapper, fake_registry

from earthcut.executive.cli import schema_json
from earthcut.executive.mission.achievable import finishable
from earthcut.plugins.planning.planner import ExcavationPlanner
from earthcut.executive.mission import Mission, load_mission
from earthcut.executive.mission.runtime import cut_volume, site_setup
from earthcut.executive.registry import using
from earthcut.model.terrain import heights
from earthcut.model.yamlfile import ConfigError

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"


@pytest.fixture(autouse=True)
def registry():
    with using(fake_registry()) as reg:
        yield reg


def load_text(tmp_path: Path, text: str, name: str = "m.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return load_mission(path)


QUICK = (MISSIONS / "quick.yaml").read_text()


def test_slope45_is_the_papers_experiment():
    m = load_mission(MISSIONS / "slope45.yaml")
    spec = m.spec
    assert spec.target.kind == "slope" and spec.target.angle == pytest.approx(math.radians(45))
    assert spec.target.height == 1.5
    assert (spec.roi.width, spec.roi.depth) == (3.5, 3.0)
    assert spec.tolerances.final == 0.10 and spec.tolerances.tip_grading_threshold == 0.50
    assert len(spec.base_locations) == 3
    poses = m.base_poses()
    # side by side along the face (the crawler moved sideways), a lane apart, each facing it straight on,
    # with the toe of the face 6.5 m from the swing axis
    assert {b.x for b in poses} == {-1.0} and all(b.yaw == 0.0 for b in poses)
    gaps = [b.y - a.y for a, b in zip(poses, poses[1:])]
    width = m.machine.spec.bucket.width
    assert all(0.5 * width <= g <= 0.9 * width for g in gaps)  # neighbouring lanes overlap
    assert spec.target.toe - poses[0].x == pytest.approx(6.5)
    # every part of the ROI can be finished from some base location (the real planner, whatever the registry)
    shares = finishable(ExcavationPlanner(m.machine), spec.target, m.roi_polygon(), poses)
    assert shares is not None and shares.any.all()
    assert spec.inspection.swing_range == pytest.approx(math.radians(60))
    loads = cut_volume(m) / m.machine.bucket_capacity
    assert loads / len(poses) >= 2.5  # several bucket loads per base location
    assert m.tree_is_default


def test_quick_is_small():
    m = load_mission(MISSIONS / "quick.yaml")
    assert len(m.spec.base_locations) == 1 and m.spec.inspection.stereo_pairs == 12
    assert 0.8 <= cut_volume(m) / m.machine.bucket_capacity <= 2.5


def test_site_setup_starts_at_the_first_base_location():
    m = load_mission(MISSIONS / "slope45.yaml")
    setup = site_setup(m)
    assert setup.initial_heights.shape == setup.grid.shape
    assert (setup.start.x, setup.start.y) == (-1.0, 2.4)
    x, y, z = setup.dump_site  # the dump area's centroid at its release height
    area = m.dump_area()
    assert (x, y) == pytest.approx(area.centre)
    assert area.contains(x, y) and area.release_height == 2.0 and area.max_pile_height == 1.5
    assert z == pytest.approx(float(heights(m.spec.site.ground, x, y)) + 2.0)  # ground + release height


def test_angles_are_degrees_in_files_and_radians_inside(tmp_path):
    text = QUICK.replace("  - {x: 0.0, y: 0.0}", "  - {x: 0.0, y: 0.0, yaw: 90}").replace(
        "depth: 2.0, width: 2.0}", "depth: 2.0, width: 2.0, heading: 30}")
    m = load_text(tmp_path, text)
    assert m.spec.base_locations[0].yaw == pytest.approx(math.pi / 2)
    assert m.spec.roi.heading == pytest.approx(math.radians(30))
    assert m.spec.site.ground.angle == pytest.approx(math.radians(10))


@pytest.mark.parametrize("yaw", ["400", "-361", "360.5", "1e9"])
def test_a_yaw_out_of_range_is_refused_with_the_range(tmp_path, yaw):
    """``yaw: 400`` is a mistake (40?), not a heading to wrap: refused where it stands, saying the range."""
    text = QUICK.replace("  - {x: 0.0, y: 0.0}", f"  - {{x: 0.0, y: 0.0, yaw: {yaw}}}")
    with pytest.raises(ConfigError) as caught:
        load_text(tmp_path, text)
    [message] = caught.value.messages
    line = text.splitlines().index(f"  - {{x: 0.0, y: 0.0, yaw: {yaw}}}") + 1
    assert (message.path, message.line, message.column) == (("base_locations", 0, "yaw"), line, 27)
    assert message.message == f"a heading is from -360 to 360 deg (got {float(yaw):g})"


@pytest.mark.parametrize("yaw", [360, -360])
def test_a_yaw_of_a_whole_turn_loads(tmp_path, yaw):
    text = QUICK.replace("  - {x: 0.0, y: 0.0}", f"  - {{x: 0.0, y: 0.0, yaw: {yaw}}}")
    assert load_text(tmp_path, text).spec.base_locations[0].yaw == pytest.approx(math.radians(yaw))


def test_the_json_schema_gives_the_yaw_range():
    yaw = json.loads(schema_json("mission"))["$defs"]
    [base] = [d for name, d in yaw.items() if name.endswith("BaseLocation")]
    assert (base["properties"]["yaw"]["minimum"], base["properties"]["yaw"]["maximum"]) == (-360, 360)


def test_defaults(tmp_path):
    text = QUICK.replace("backend: {kind: sim}\n", "").replace("  inspection: mvs_two_step\n", "")
    m = load_text(tmp_path, text.split("executive:")[0])
    assert m.spec.backend.kind == "sim" and m.backend.name == "sim"
    assert m.spec.executive.tick_rate_hz == 10.0
    assert m.spec.machine == "hx300"
    assert m.spec.tolerances.inspection.min_coverage == 0.9
    assert m.plugins["inspection"] is None


def test_a_built_in_member_given_no_config_gets_its_defaults_when_first_read(tmp_path):
    """quick.yaml names mpc, inspection and the backend without config sections: the loader makes their defaults
    when something reads them (a run), not while it checks the file."""
    from earthcut.backends.sim.config import SimConfig  # noqa: PLC0415
    from earthcut.executive.registry import Registry  # noqa: PLC0415
    from earthcut.plugins.mpc.config import OsqpMpcConfig  # noqa: PLC0415

    m = load_mission(ROOT / "missions" / "quick.yaml", Registry())
    mpc, backend = m.plugins["mpc"], m.backend
    assert "its defaults, not made yet" in repr(mpc) and "its defaults, not made yet" in repr(backend)
    assert mpc.config == OsqpMpcConfig() and mpc.config is mpc.config
    assert backend.config == SimConfig()
    given = load_mission(_written(tmp_path, QUICK.replace("  mpc: osqp\n",
                                                          "  mpc: {name: osqp, config: {horizon: 4.0}}\n")),
                         Registry())
    assert given.plugins["mpc"].config.horizon == 4.0 and "horizon=4.0" in repr(given.plugins["mpc"])


def _written(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "quick.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("inspection", ["none", "None", None])
def test_no_inspection_plugin(tmp_path, inspection):
    text = QUICK.replace("  inspection: mvs_two_step\n", f"  inspection: {inspection if inspection else 'null'}\n")
    assert load_text(tmp_path, text).plugins["inspection"] is None


def test_plugin_by_name_or_with_config(tmp_path):
    text = QUICK.replace("  mapping: kalman_grid\n", "  mapping:\n    name: kalman_grid\n    config: {cell: 0.25}\n")
    m = load_text(tmp_path, text)
    selection = m.plugins["mapping"]
    assert selection.cls is FakeMapper and isinstance(selection.config, FakeMapper.Config)
    assert selection.config.cell == 0.25
    assert load_text(tmp_path, QUICK).plugins["mapping"].config.cell == 0.4  # the plugin's default


def test_backend_config_is_every_other_key(tmp_path):
    m = load_text(tmp_path, QUICK.replace("backend: {kind: sim}", "backend: {kind: fake, fault_at: 2.5}"))
    assert m.backend.name == "fake" and m.backend.config.fault_at == 2.5


def test_a_plugin_that_fails_to_import_is_a_warning_not_an_error(tmp_path, registry):
    def broken():
        raise ModuleNotFoundError("No module named 'earthcut.plugins.mapping.nowhere'")

    registry.add("mapping", "kalman_grid", loader=broken)
    m = load_text(tmp_path, QUICK)
    assert m.plugins["mapping"].cls is None
    [warning] = [w for w in m.warnings if "kalman_grid" in w.message]
    assert (warning.line, warning.path) == (QUICK.splitlines().index("  mapping: kalman_grid") + 1,
                                            ("plugins", "mapping"))
    assert "installed but failed to load: ModuleNotFoundError" in warning.message


def test_a_planner_that_fails_to_import_while_its_config_loads_is_a_warning(tmp_path, registry):
    """The loader loads a plugin's Config alone (its config entry point); the planner itself only for what each
    base location can finish, and one that cannot be imported then is said so where the mission names it."""
    def broken():
        raise ModuleNotFoundError("No module named 'earthcut.plugins.planning.nowhere'")

    entry = registry.add("planning", "dfs_astar", loader=broken)
    entry.config_loader, entry.config_source = (lambda: ExcavationPlanner.Config), "tests:PlannerConfig"
    m = load_text(tmp_path, QUICK)
    assert m.plugins["planning"].cls is None and m.finishable is None
    assert isinstance(m.plugins["planning"].config, ExcavationPlanner.Config)
    [warning] = [w for w in m.warnings if "dfs_astar" in w.message]
    assert warning.path == ("plugins", "planning")
    assert "installed but failed to load: ModuleNotFoundError" in warning.message
    assert "what the base locations can finish was not checked" in warning.message


def test_inline_machine(tmp_path):
    machine = yaml.safe_load((MISSIONS / "machines" / "hx300.yaml").read_text())
    text = QUICK.replace("machine: hx300\n", "machine:\n" + "".join(
        f"  {line}\n" for line in yaml.safe_dump(machine, sort_keys=False).splitlines()))
    m = load_text(tmp_path, text)
    assert m.machine.width == pytest.approx(3.2)


def test_heightmap_paths_are_relative_to_the_mission(tmp_path):
    import numpy as np

    (tmp_path / "terrain").mkdir()
    np.save(tmp_path / "terrain" / "bank.npy", np.full((40, 40), 0.0) + np.linspace(0, 1, 40)[None, :])
    text = QUICK.replace("ground: {kind: slope, angle: 10, toe: 5.0, height: 1.0}",
                         "ground: {kind: heightmap, file: terrain/bank.npy, origin: [-6, -7], cell: 0.5}")
    m = load_text(tmp_path, text)
    assert m.spec.site.ground.file == tmp_path / "terrain" / "bank.npy"


def test_a_broken_heightmap_is_located(tmp_path):
    (tmp_path / "flat.csv").write_text("1,2,3\n")
    text = QUICK.replace("target: {kind: plane, height: 0.0}",
                         "target: {kind: heightmap, file: flat.csv, origin: [0, 0], cell: 0.5}")
    with pytest.raises(ConfigError) as caught:
        load_text(tmp_path, text)
    [message] = caught.value.messages
    target_line = next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith("target:"))
    assert message.path == ("target", "file") and message.line == target_line
    assert "cannot read height map" in message.message


def test_all_mistakes_of_one_kind_come_at_once(tmp_path):
    text = QUICK.replace("final: 0.10", "final: -1").replace("angle: 10,", "angle: 100,")
    with pytest.raises(ConfigError) as caught:
        load_text(tmp_path, text)
    assert [m.path for m in caught.value.messages] == [("site", "ground", "angle"), ("tolerances", "final")]


# ----------------------------------------------------------------------------- JSON Schema and docs


@pytest.mark.parametrize("which", ["mission", "machine"])
def test_committed_json_schema_is_current(which):
    committed = (ROOT / "docs" / "schema" / f"{which}.schema.json").read_text()
    assert committed == schema_json(which), f"run: earthcut schema {which} > docs/schema/{which}.schema.json"


@pytest.mark.parametrize("path", sorted(MISSIONS.glob("*.yaml")), ids=lambda p: p.name)
def test_example_missions_point_editors_at_the_schema(path):
    first = path.read_text().splitlines()[0]
    assert first.startswith("# yaml-language-server: $schema=")
    target = (path.parent / first.split("$schema=", 1)[1]).resolve()
    assert target == (ROOT / "docs" / "schema" / "mission.schema.json").resolve()


def test_json_schema_accepts_the_example_missions():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(schema_json("mission"))
    for path in MISSIONS.glob("*.yaml"):
        jsonschema.validate(yaml.safe_load(path.read_text()), schema)


def _field_names(model: type[pydantic.BaseModel], seen: set[type] | None = None) -> set[str]:
    seen = seen if seen is not None else set()
    if model in seen:
        return set()
    seen.add(model)
    names = set()
    for name, info in model.model_fields.items():
        names.add(name)
        for inner in _models_in(info.annotation):
            if inner.__module__.startswith("earthcut.executive") or inner.__module__ == "earthcut.model.terrain":
                names |= _field_names(inner, seen)
    return names


def _models_in(annotation) -> list[type]:
    if isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def test_docs_describe_every_field():
    docs = (ROOT / "docs" / "missions.md").read_text()
    missing = sorted(n for n in _field_names(Mission) if f"`{n}`" not in docs)
    assert not missing, f"docs/missions.md does not describe: {missing}"


def test_a_file_that_is_not_a_mapping_is_refused(tmp_path):
    with pytest.raises(ConfigError) as caught:
        load_text(tmp_path, "[1, 2]\n", "list.yaml")
    [message] = caught.value.messages
    assert message.file == str(tmp_path / "list.yaml") and (message.line, message.column) == (1, 1)
    assert message.message.startswith("a mission file is a mapping of sections")


def test_a_dump_site_is_a_disc_or_a_polygon_that_the_blackboard_gets_as_an_area(tmp_path):
    """quick.yaml's disc; a file from before the dump site became an area (x, y, release_height) is a disc of the
    default 1.5 m with the pile 0.5 m below the release; a polygon's centre is its centroid. The area's floor is
    the initial ground (quick's slope rises past x = 5 m, under the disc's east side)."""
    import numpy as np

    from earthcut.executive.mission.schema import DEFAULT_DUMP_RADIUS

    quick = load_mission(MISSIONS / "quick.yaml").dump_area()
    assert quick.centre == pytest.approx((4.0, -4.6)) and (quick.release_height, quick.max_pile_height) == (1.5, 1.0)
    assert quick.contains(6.2, -4.6) and not quick.contains(6.4, -4.6)
    assert quick.floor_at(6.2, -4.6) == pytest.approx(float(heights(load_mission(MISSIONS / "quick.yaml").spec
                                                                    .site.ground, 6.2, -4.6)), abs=0.01)
    old = load_text(tmp_path, QUICK.replace("{x: 4.0, y: -4.6, radius: 2.3, release_height: 1.5}",
                                            "{x: 2.0, y: -5.0, release_height: 1.2}"), "old.yaml").dump_area()
    radius = np.hypot(*(np.asarray(old.outline) - [2.0, -5.0]).T)
    assert radius == pytest.approx(DEFAULT_DUMP_RADIUS) and old.max_pile_height == pytest.approx(0.7)
    square = load_text(tmp_path, QUICK.replace(
        "{x: 4.0, y: -4.6, radius: 2.3, release_height: 1.5}",
        "{vertices: [[2, -4], [4, -4], [4, -6], [2, -6]], release_height: 2.0, max_pile_height: 1.2}"),
        "square.yaml").dump_area()
    assert square.centre == pytest.approx((3.0, -5.0)) and square.max_pile_height == 1.2


def test_empty_list_defaults_are_each_instance_s_own():
    """The zones' and Parallel's lists default to ``[]`` (not a factory: builds without reading a C builtin's
    signature); pydantic copies the default, so no two sections share one."""
    from earthcut.executive.mission.zones import Zones  # noqa: PLC0415
    from earthcut.executive.tree.node_attrs import ParallelAttrs  # noqa: PLC0415

    first, second = Zones(), Zones()
    assert first.exclusion == [] and first.exclusion is not second.exclusion
    assert first.buried_services is not second.buried_services and first.overhead_lines is not second.overhead_lines
    assert ParallelAttrs(children=[1]).selected is not ParallelAttrs(children=[1]).selected
