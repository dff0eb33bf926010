"""LandXML surfaces as terrains: parsing (order, units, faces, names), every mistake located by line, the TIN's
heights, the georeference, the samples under missions/landxml/ and a mission that reads them."""

from __future__ import annotations

import importlib.util
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest

from earthcut.executive.cli import main
from earthcut.executive.mission import load_mission
from earthcut.executive.registry import Registry, using
from earthcut.model.georeference import Georeference
from earthcut.model.landxml import (LandXmlError, TinHeights, TinSurface, grid_tin, read_landxml, surface_names,
                                    write_landxml)
from earthcut.model.target import target_heights_at
from earthcut.model.terrain import LandXmlTerrain, SlopeTerrain, heights
from earthcut.model.yamlfile import ConfigError

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "missions" / "landxml"
MISSION = SAMPLES / "slope45_landxml.yaml"


def landxml(body: str, units: str = '<Units><Metric linearUnit="meter"/></Units>',
            root: str = 'LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" version="1.2"') -> str:
    """A LandXML document around ``body`` (the content of <Surfaces>)."""
    return f'<?xml version="1.0"?>\n<{root}>\n{units}\n<Surfaces>\n{body}</Surfaces>\n</{root.split()[0]}>\n'


def square(name: str = "s", z: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0), faces: str | None = None,
           surf_type: str = "TIN") -> str:
    """A 10 m square (E 0..10, N 0..10) of two faces; points written north first."""
    pts = [(0, 0), (10, 0), (10, 10), (0, 10)]  # (E, N)
    points = "".join(f'<P id="{i + 1}">{n} {e} {h}</P>\n' for i, ((e, n), h) in enumerate(zip(pts, z)))
    faces = faces if faces is not None else "<F>1 2 3</F>\n<F>1 3 4</F>\n"
    return (f'<Surface name="{name}">\n<Definition surfType="{surf_type}">\n<Pnts>\n{points}</Pnts>\n'
            f'<Faces>\n{faces}</Faces>\n</Definition>\n</Surface>\n')


def write(tmp_path: Path, text: str, name: str = "s.xml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def line_of(text: str, needle: str, nth: int = 0) -> int:
    lines = [i for i, line in enumerate(text.splitlines(), 1) if needle in line]
    return lines[nth]


# ----------------------------------------------------------------------------- reading and evaluating


def test_points_are_northing_easting_elevation(tmp_path):
    text = landxml(square(z=(1.0, 2.0, 3.0, 4.0)).replace('<P id="2">0 10 2.0', '<P id="2">0 10 2.0'))
    surface = read_landxml(write(tmp_path, text))
    # P 2 is written "0 10 2.0": northing 0, easting 10
    assert surface.points[1].tolist() == [10.0, 0.0, 2.0]
    assert surface.points[3].tolist() == [0.0, 10.0, 4.0]
    assert surface.faces.tolist() == [[0, 1, 2], [0, 2, 3]] and surface.ids.tolist() == [1, 2, 3, 4]


def test_a_plane_is_evaluated_exactly_inside_and_nan_outside(tmp_path):
    a, b, c = 0.3, -0.2, 312.4  # z = a E + b N + c, on a UTM-sized grid
    e0, n0 = 465_000.0, 5_247_000.0
    xs, ys = np.linspace(0, 40, 9), np.linspace(0, 30, 7)
    xx, yy = np.meshgrid(xs, ys)
    surface = grid_tin("plane", xs + e0, ys + n0, a * xx + b * yy + c)
    path = tmp_path / "plane.xml"
    write_landxml(path, [surface], digits=6)
    tin = TinHeights(read_landxml(path))
    rng = np.random.default_rng(1)
    e, n = rng.uniform(0, 40, 5000), rng.uniform(0, 30, 5000)
    z = tin(e + e0, n + n0)
    assert np.abs(z - (a * e + b * n + c)).max() < 1e-6
    outside = tin(np.array([e0 - 0.01, e0 + 40.01, e0 + 20]), np.array([n0 + 10, n0 + 10, n0 + 30.01]))
    assert np.isnan(outside).all()
    assert tin(np.full((2, 3), e0 + 1.0), np.full((2, 3), n0 + 1.0)).shape == (2, 3)  # shapes kept


def test_a_slope_with_vertices_at_its_breaklines_is_the_analytic_slope(tmp_path):
    slope = SlopeTerrain(kind="slope", angle=30, direction=0, toe=2.0, height=1.0)
    crest = 2.0 + 1.0 / math.tan(math.radians(30))
    xs, ys = np.array([-5.0, 0.0, 2.0, crest, 8.0]), np.array([-3.0, 3.0])
    xx, yy = np.meshgrid(xs, ys)
    path = tmp_path / "slope.xml"
    write_landxml(path, [grid_tin("slope", xs, ys, heights(slope, xx, yy))], digits=6)
    terrain = LandXmlTerrain(kind="landxml", file=path)  # no georeference: the file is in site coordinates
    x, y = np.meshgrid(np.linspace(-4.9, 7.9, 300), np.linspace(-2.9, 2.9, 20))
    assert np.abs(heights(terrain, x, y) - heights(slope, x, y)).max() < 1e-5


def test_an_irregular_tin_agrees_with_a_brute_force_search(tmp_path):
    """Random points, their Delaunay faces (slivers at the hull included), random heights: every query's height is
    the one a search over all faces gives, vertices give their own heights, and nothing off the hull has one."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(7)
    xy = np.vstack([rng.uniform(0, 50, (400, 2)), [[0, 0], [50, 0], [50, 50], [0, 50]]]) + [465_000, 5_247_000]
    z = rng.normal(300, 2, len(xy))
    faces = Delaunay(xy).simplices
    path = tmp_path / "irregular.xml"
    write_landxml(path, [TinSurface("irregular", np.column_stack([xy, z]), faces)], digits=6)
    surface = read_landxml(path)
    tin = TinHeights(surface)
    q = rng.uniform(-2, 52, (2000, 2)) + [465_000, 5_247_000]
    got = tin(q[:, 0], q[:, 1])
    corners = surface.points[surface.faces]  # (m, 3, 3)
    expected = np.full(len(q), np.nan)
    for i, (e, n) in enumerate(q):  # brute force: barycentric coordinates in every face
        a, b, c = corners[:, 0, :2], corners[:, 1, :2], corners[:, 2, :2]
        det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        u = ((e - a[:, 0]) * (c[:, 1] - a[:, 1]) - (n - a[:, 1]) * (c[:, 0] - a[:, 0])) / det
        v = ((b[:, 0] - a[:, 0]) * (n - a[:, 1]) - (b[:, 1] - a[:, 1]) * (e - a[:, 0])) / det
        hit = np.flatnonzero((u >= 0) & (v >= 0) & (u + v <= 1))
        if hit.size:
            f = corners[hit[0], :, 2]
            expected[i] = f[0] + u[hit[0]] * (f[1] - f[0]) + v[hit[0]] * (f[2] - f[0])
    assert (np.isnan(got) == np.isnan(expected)).all()
    assert np.nanmax(np.abs(got - expected)) < 1e-6
    assert np.isnan(got).sum() > 100  # some queries were off the surface
    used = surface.points[np.unique(surface.faces)]  # (Delaunay leaves out a point it cannot place)
    assert tin(used[:, 0], used[:, 1]) == pytest.approx(used[:, 2], abs=1e-9)


def test_checking_a_landxml_mission_imports_no_plotting_or_geometry_library():
    """``earthcut validate`` of the sample mission (a fresh interpreter): the TIN is read and evaluated in numpy."""
    import json
    import subprocess
    import sys

    code = ("import json, sys\nfrom earthcut.executive.cli import main\n"
            f"rc = main(['validate', {str(MISSION)!r}])\n"
            "print('MODULES', json.dumps({'rc': rc, 'heavy': sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('matplotlib', 'scipy'))}))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    found = json.loads(result.stdout.rpartition("MODULES ")[2])
    assert found == {"rc": 0, "heavy": []}, result.stderr


@pytest.mark.parametrize("unit, metres", [("meter", 1.0), ("millimeter", 1e-3), ("foot", 0.3048),
                                          ("USSurveyFoot", 1200.0 / 3937.0)])
def test_units_are_converted_to_metres(tmp_path, unit, metres):
    system = "Imperial" if "oot" in unit else "Metric"
    text = landxml(square(z=(1.0, 2.0, 3.0, 4.0)), units=f'<Units><{system} linearUnit="{unit}"/></Units>')
    surface = read_landxml(write(tmp_path, text))
    assert surface.points[2] == pytest.approx(np.array([10.0, 10.0, 3.0]) * metres, rel=1e-12)
    # and the writer writes in the unit asked for: the same surface back
    again = tmp_path / "again.xml"
    write_landxml(again, [surface], unit=unit, digits=8)
    assert read_landxml(again).points == pytest.approx(surface.points, rel=1e-9)
    assert f'linearUnit="{unit}"' in again.read_text()


def test_us_survey_foot_differs_from_the_international_foot(tmp_path):
    big = '<P id="1">1000000 1000000 0</P>'
    pts = big + '<P id="2">1000000 1000010 0</P><P id="3">1000010 1000010 0</P>'
    body = f'<Surface name="s"><Definition surfType="TIN"><Pnts>{pts}</Pnts><Faces><F>1 2 3</F></Faces></Definition></Surface>'
    us = read_landxml(write(tmp_path, landxml(body, '<Units><Imperial linearUnit="USSurveyFoot"/></Units>'), "us.xml"))
    ft = read_landxml(write(tmp_path, landxml(body, '<Units><Imperial linearUnit="foot"/></Units>'), "ft.xml"))
    assert us.points[0, 0] - ft.points[0, 0] == pytest.approx(0.6096, abs=1e-4)  # 2 ppm of a million feet


def test_invisible_faces_are_skipped(tmp_path):
    text = landxml(square(z=(1, 1, 1, 1), faces='<F>1 2 3</F>\n<F i="1">1 3 4</F>\n'))
    surface = read_landxml(write(tmp_path, text))
    assert surface.faces.tolist() == [[0, 1, 2]]
    tin = TinHeights(surface)
    z = tin(np.array([8.0, 2.0]), np.array([2.0, 8.0]))  # (8, 2) under face 1 2 3; (2, 8) under the hidden one
    assert z[0] == pytest.approx(1.0) and np.isnan(z[1])


def test_any_namespace_or_prefix_and_surfaces_by_name(tmp_path):
    body = square("existing", (0, 0, 0, 0)) + square("design", (2, 2, 2, 2))
    prefixed = landxml(body, root='lx:LandXML xmlns:lx="http://www.landxml.org/schema/LandXML-1.2"')
    prefixed = re.sub(r"<(/?)(?!lx:|\?)([A-Za-z])", r"<\1lx:\2", prefixed)
    for i, text in enumerate((prefixed, landxml(body, root="LandXML"))):
        path = write(tmp_path, text, f"f{i}.xml")
        assert surface_names(path) == ["existing", "design"]
        assert read_landxml(path, "design").points[:, 2].tolist() == [2.0] * 4
        assert read_landxml(path, "existing").points[:, 2].tolist() == [0.0] * 4


def test_the_writer_round_trips_and_is_deterministic(tmp_path):
    rng = np.random.default_rng(3)
    xs, ys = np.linspace(0, 5, 6), np.linspace(0, 4, 5)
    surfaces = [grid_tin("a & <b>", xs, ys, rng.normal(size=(5, 6))), grid_tin("c", xs, ys, np.zeros((5, 6)))]
    write_landxml(tmp_path / "1.xml", surfaces, epsg=25832, crs_name="ETRS89 / UTM zone 32N", digits=5)
    write_landxml(tmp_path / "2.xml", surfaces, epsg=25832, crs_name="ETRS89 / UTM zone 32N", digits=5)
    assert (tmp_path / "1.xml").read_bytes() == (tmp_path / "2.xml").read_bytes()
    back = read_landxml(tmp_path / "1.xml", "a & <b>")
    assert back.epsg == 25832 and back.points == pytest.approx(surfaces[0].points, abs=1e-5)
    assert (back.faces == surfaces[0].faces).all()


# ----------------------------------------------------------------------------- mistakes, located


def located(tmp_path: Path, text: str, surface: str | None = None) -> LandXmlError:
    path = write(tmp_path, text, "bad.xml")
    with pytest.raises(LandXmlError) as caught:
        TinHeights(read_landxml(path, surface))
    error = caught.value
    assert error.file == str(path) and str(error).startswith(f"{path}:{error.line}:")
    return error


def test_a_missing_surface_is_named_with_a_did_you_mean(tmp_path):
    text = landxml(square("existing ground") + square("finished grade"))
    error = located(tmp_path, text, "finished grad")
    assert error.kind == "surface" and error.line == line_of(text, "<Surfaces>")
    assert "no surface named 'finished grad'" in error.message and "did you mean 'finished grade'?" in error.message
    assert "'existing ground'" in error.message
    several = located(tmp_path, text)  # two surfaces and none named
    assert several.kind == "surface" and "holds 2 surfaces" in several.message
    assert several.line == line_of(text, "<Surface name=", 1)


def test_a_face_naming_an_unknown_point_is_located_at_the_face(tmp_path):
    text = landxml(square(faces="<F>1 2 3</F>\n<F>1 3 9</F>\n"))
    error = located(tmp_path, text)
    assert error.line == line_of(text, "<F>1 3 9</F>") and "point 9" in error.message and error.element[-1] == "F"


def test_a_grid_surface_is_refused_at_its_definition(tmp_path):
    text = landxml(square(surf_type="grid"))
    error = located(tmp_path, text)
    assert error.line == line_of(text, "<Definition") and "'grid' surface" in error.message


def test_a_surface_without_faces_is_refused(tmp_path):
    text = landxml(square(faces=""))
    error = located(tmp_path, text)
    assert error.line == line_of(text, "<Definition") and "has no faces" in error.message
    hidden = landxml(square(faces='<F i="1">1 2 3</F>\n'))
    assert "no visible faces" in located(tmp_path, hidden).message


@pytest.mark.parametrize("value", ["nan", "inf", "-Infinity", "1e999"])
def test_a_non_finite_number_is_located_at_its_point(tmp_path, value):
    text = landxml(square()).replace('<P id="3">10 10 0.0</P>', f'<P id="3">10 10 {value}</P>')
    error = located(tmp_path, text)
    assert error.line == line_of(text, '<P id="3">') and "not a finite number" in error.message


@pytest.mark.parametrize("old, new, needle, says", [
    ('<P id="3">10 10 0.0</P>', '<P id="3">10 10</P>', '<P id="3">', "3 numbers"),
    ('<P id="3">10 10 0.0</P>', '<P id="3">10 ten 0.0</P>', '<P id="3">', "'10 ten 0.0'"),
    ('<P id="3">10 10 0.0</P>', '<P id="2">10 10 0.0</P>', '<P id="2">10 10', "given twice"),
    ('<P id="3">10 10 0.0</P>', '<P id="3.5">10 10 0.0</P>', '<P id="3.5">', "a point's id is an integer"),
    ("<F>1 3 4</F>", "<F>1 3</F>", "<F>1 3</F>", "three point ids"),
    ("<F>1 3 4</F>", "<F>1 3 99999999999999999999</F>", "<F>1 3 9999", "3 integers"),
    ("<F>1 3 4</F>", "<F>1 3 3</F>", "<F>1 3 3</F>", "one point twice"),
    ("<F>1 3 4</F>", "<F>1 3 4<F>", "</Faces>", "not well-formed XML"),
])
def test_malformed_points_faces_and_xml_are_located(tmp_path, old, new, needle, says):
    text = landxml(square()).replace(old, new)
    assert new in text
    error = located(tmp_path, text)
    assert error.line == line_of(text, needle) and says in error.message


def test_units_and_roots_it_does_not_know_are_refused(tmp_path):
    text = landxml(square(), units='<Units><Metric linearUnit="metre"/></Units>')
    error = located(tmp_path, text)
    assert error.line == line_of(text, "<Units>") and "did you mean 'meter'?" in error.message
    assert "not a LandXML file" in located(tmp_path, "<?xml version='1.0'?>\n<gpx/>\n").message


def test_entities_are_refused_before_they_expand(tmp_path):
    laughs = "".join(f'<!ENTITY l{i} "{"&l%d;" % (i - 1) * 10 if i else "lol"}">\n' for i in range(10))
    text = f'<?xml version="1.0"?>\n<!DOCTYPE LandXML [\n{laughs}]>\n' + landxml(square()).split("\n", 1)[1]
    text = text.replace('name="s"', 'name="&l9;"')
    start = time.perf_counter()
    error = located(tmp_path, text)
    assert time.perf_counter() - start < 1.0
    assert error.line == 3 and "may not declare entities" in error.message


# ----------------------------------------------------------------------------- georeference


def test_the_georeference_against_a_hand_calculation():
    g = Georeference(crs="EPSG:25832", origin=(465_000.0, 5_247_000.0), rotation=30.0, elevation=312.4)
    # site +x is 30 deg counter-clockwise from grid east: (10, 0) -> E + 10 cos 30, N + 10 sin 30
    e, n = g.to_grid([10.0, 0.0, 3.0], [0.0, 10.0, 4.0])
    assert e == pytest.approx([465_008.660254, 464_995.0, 465_000 + 3 * 0.8660254 - 4 * 0.5])
    assert n == pytest.approx([5_247_005.0, 5_247_008.660254, 5_247_000 + 3 * 0.5 + 4 * 0.8660254])
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-50, 50, 100), rng.uniform(-50, 50, 100)
    back = g.to_site(*g.to_grid(x, y))
    assert np.abs(back[0] - x).max() < 1e-8 and np.abs(back[1] - y).max() < 1e-8
    assert g.epsg() == 25832 and Georeference(origin=(0, 0), crs="ETRS89 / UTM 32N").epsg() is None
    north = Georeference(origin=(0, 0), rotation=90)  # site +x on grid north, +y on grid west
    assert np.allclose(north.to_grid(1.0, 0.0), (0.0, 1.0)) and np.allclose(north.to_grid(0.0, 1.0), (-1.0, 0.0))


def test_a_terrain_on_a_rotated_origin_reads_heights_at_the_grid_points(tmp_path):
    """A plane written in grid coordinates, read back in the site frame through a rotated, shifted origin."""
    g = Georeference(origin=(465_010.0, 5_247_020.0), rotation=-40.0, elevation=300.0)
    es, ns = np.linspace(464_950, 465_070, 13), np.linspace(5_246_960, 5_247_080, 13)
    ee, nn = np.meshgrid(es, ns)
    path = tmp_path / "grid.xml"
    write_landxml(path, [grid_tin("p", es, ns, 300.0 + 0.01 * (ee - 465_000) + 0.02 * (nn - 5_247_000))], digits=6)
    terrain = LandXmlTerrain(kind="landxml", file=path, georeference=g)
    x, y = np.meshgrid(np.linspace(-20, 20, 9), np.linspace(-15, 15, 7))
    e, n = g.to_grid(x, y)
    expected = 0.01 * (e - 465_000) + 0.02 * (n - 5_247_000)  # elevation 300 is site z = 0
    assert np.abs(heights(terrain, x, y) - expected).max() < 1e-6
    c, s = math.cos(math.radians(-40)), math.sin(math.radians(-40))  # by hand for one point, site (10, 5)
    by_hand = 0.01 * (10 + 10 * c - 5 * s) + 0.02 * (20 + 10 * s + 5 * c)
    assert float(heights(terrain, 10.0, 5.0)) == pytest.approx(by_hand, abs=1e-6)


# ----------------------------------------------------------------------------- the samples and their mission


def _make_samples():
    spec = importlib.util.spec_from_file_location("make_samples", SAMPLES / "make_samples.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_samples_are_what_the_script_writes(tmp_path):
    written = _make_samples().write_samples(tmp_path)
    for path in written:
        assert path.read_bytes() == (SAMPLES / path.name).read_bytes(), f"run: python missions/landxml/{path.name}"


@pytest.fixture(scope="module")
def sample_mission():
    with using(Registry()):
        return load_mission(MISSION), load_mission(ROOT / "missions" / "slope45.yaml")


def test_the_sample_target_is_slope45s_target_to_a_millimetre(sample_mission):
    landxml_mission, slope45 = sample_mission
    assert landxml_mission.spec.target.file == SAMPLES / "slope45_design.xml"
    assert landxml_mission.spec.target.georeference == landxml_mission.spec.site.georeference  # filled in
    x, y = np.meshgrid(np.linspace(-9.9, 13.9, 239), np.linspace(-5.9, 12.9, 189))  # all of the site, not only the ROI
    error = heights(landxml_mission.spec.target, x, y) - heights(slope45.spec.target, x, y)
    assert np.abs(error).max() < 1e-3
    # what the map queries, the inspection and the report ask: the same heights
    assert (target_heights_at(landxml_mission.spec.target, x, y) == heights(landxml_mission.spec.target, x, y)).all()
    ground = heights(landxml_mission.spec.site.ground, x, y) - heights(slope45.spec.site.ground, x, y)
    assert np.abs(ground).max() < 0.04 and np.sqrt(np.mean(ground**2)) < 0.01  # a survey 0.25 m apart
    assert [b.z for b in landxml_mission.base_poses()] == pytest.approx([b.z for b in slope45.base_poses()], abs=0.02)
    formation = LandXmlTerrain(kind="landxml", file=SAMPLES / "slope45_design.xml", surface="slope45 formation",
                               georeference=landxml_mission.spec.site.georeference)
    assert heights(formation, x, y) - heights(slope45.spec.target, x, y) == pytest.approx(-0.2, abs=1e-3)


def test_the_sample_mission_validates_and_builds_its_tree(capsys):
    with using(Registry()):
        rc = main(["validate", str(MISSION)])
        out, err = capsys.readouterr()
        assert rc == 0, err
        assert ": ok: mission" in out and "Traceback" not in err
        rc = main(["tree", str(MISSION)])
        out, err = capsys.readouterr()
    assert rc == 0, err
    assert "ForEachBaseLocation" in out and "DigCycle" in out


# ----------------------------------------------------------------------------- mistakes in a mission


def mission_with(tmp_path: Path, ground: str | None = None, target: str | None = None, georeference: str | None = None,
                 files: dict[str, str] | None = None) -> Path:
    text = MISSION.read_text().replace("../machines/hx300.yaml", str(ROOT / "missions" / "machines" / "hx300.yaml"))
    for name in ("slope45_survey.xml", "slope45_design.xml"):
        text = text.replace(f"file: {name}", f"file: {SAMPLES / name}")
    if ground is not None:
        text = re.sub(r"  ground: \{kind: landxml.*\}", f"  ground: {ground}", text)
    if target is not None:
        text = re.sub(r"^target: .*$", f"target: {target}", text, flags=re.M)
    if georeference is not None:
        text = re.sub(r"  georeference:\n(    .*\n)+", georeference, text)
    for name, content in (files or {}).items():
        (tmp_path / name).write_text(content)
    path = tmp_path / "m.yaml"
    path.write_text(text)
    return path


def validate(capsys, path: Path) -> tuple[int, str]:
    with using(Registry()):
        rc = main(["validate", str(path)])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, err


def test_a_malformed_landxml_file_is_located_by_earthcut_validate(tmp_path, capsys):
    broken = landxml(square(faces="<F>1 2 3</F>\n<F>1 3 7</F>\n"))
    path = mission_with(tmp_path, target="{kind: landxml, file: design.xml}", files={"design.xml": broken})
    rc, err = validate(capsys, path)
    assert rc == 2
    file_line = line_of(broken, "<F>1 3 7</F>")
    assert f"{tmp_path / 'design.xml'}:{file_line}:1: LandXML.Surfaces.Surface.Definition.Faces.F: a face names " \
           f"point 7" in err
    mission_line = line_of(path.read_text(), "target:")
    assert f"{path}:{mission_line}:" in err and "target.file: the LandXML file" in err


def test_a_missing_surface_or_file_is_located_in_the_mission(tmp_path, capsys):
    path = mission_with(tmp_path, target=f"{{kind: landxml, file: {SAMPLES / 'slope45_design.xml'}, surface: "
                                         f"slope45 finished}}")
    rc, err = validate(capsys, path)
    assert rc == 2 and "target.surface: no surface named 'slope45 finished'" in err
    assert "did you mean 'slope45 finished grade'?" in err
    missing = mission_with(tmp_path, ground="{kind: landxml, file: nowhere.xml}")
    rc, err = validate(capsys, missing)
    assert rc == 2 and "site.ground.file: LandXML file not found" in err


def test_a_surface_that_does_not_cover_the_site_area_is_refused(tmp_path, capsys):
    """Ground and target: the backend models the ground on every cell, the planners look at the target all along an
    excavation plane. A design of the ROI alone is refused, pointing at the first point it leaves out."""
    g = Georeference(origin=(465_000.0, 5_247_000.0), rotation=35.0, elevation=312.40)
    xs, ys = np.linspace(4.5, 8.5, 5), np.linspace(1.5, 5.5, 5)  # round the ROI (x 5..8, y 1.75..5.25)
    small = grid_tin("small", xs, ys, np.zeros((5, 5)))
    e, n = g.to_grid(small.points[:, 0], small.points[:, 1])
    write_landxml(tmp_path / "small.xml", [TinSurface("small", np.column_stack([e, n, small.points[:, 2] + 312.4]),
                                                      small.faces)], epsg=25832)
    for field, where in (("ground", "site.ground"), ("target", "target")):
        path = mission_with(tmp_path, **{field: "{kind: landxml, file: small.xml}"})
        rc, err = validate(capsys, path)
        line = line_of(path.read_text(), "small.xml")
        assert rc == 2, err
        match = re.search(rf"{re.escape(str(path))}:{line}:\d+: {where}.file: the surface of small.xml does not cover the "
                          rf"site area: no height at site \((\S+), (\S+)\) = grid E (\S+), N (\S+) ", err)
        assert match, err
        x, y, e, n = (float(v.rstrip(",")) for v in match.groups())
        assert not (4.5 <= x <= 8.5 and 1.5 <= y <= 5.5)
        assert g.to_grid(x, y) == pytest.approx((e, n), abs=0.01)


def test_a_coordinate_system_the_file_contradicts_is_refused(tmp_path, capsys):
    georeference = ("  georeference: {crs: 'EPSG:32632', origin: [465000.0, 5247000.0], rotation: 35, "
                    "elevation: 312.40}\n")
    path = mission_with(tmp_path, georeference=georeference)
    rc, err = validate(capsys, path)
    line = line_of(path.read_text(), "georeference:")
    assert rc == 2 and re.search(rf"{re.escape(str(path))}:{line}:\d+: site.georeference.crs: 'EPSG:32632' is not "
                                 rf"the coordinate system of .*slope45_survey.xml \(EPSG:25832\)", err)


# ----------------------------------------------------------------------------- end to end


@pytest.mark.slow(wall_s=80)
def test_a_mission_on_landxml_surfaces_runs_to_success(tmp_path):
    """The shortest benchmark mission (level_patch) with its ground and its target read from LandXML surfaces on a
    rotated UTM grid, run in the simulator: it finishes, and the report judges the cut against the TIN."""
    import json

    from earthcut.executive.run import run_mission

    source = ROOT / "missions" / "benchmarks" / "short" / "level_patch.yaml"
    g = Georeference(crs="EPSG:25832", origin=(692_400.0, 5_336_100.0), rotation=-120.0, elevation=512.0)
    ground = SlopeTerrain(kind="slope", angle=10, direction=0, toe=5.0, height=1.0)
    crest = 5.0 + 1.0 / math.tan(math.radians(10))
    surfaces = []
    for name, xs, z in (("existing", [-7.0, 0.0, 5.0, crest, 13.0], None), ("level", [-7.0, 3.0, 13.0], 0.0)):
        ys = np.linspace(-8.0, 8.0, 5)
        xx, yy = np.meshgrid(xs, ys)
        tin = grid_tin(name, xs, ys, heights(ground, xx, yy) if z is None else np.full(xx.shape, z))
        e, n = g.to_grid(tin.points[:, 0], tin.points[:, 1])
        surfaces.append(TinSurface(name, np.column_stack([e, n, tin.points[:, 2] + g.elevation]), tin.faces))
    write_landxml(tmp_path / "site.xml", surfaces, epsg=25832)
    text = source.read_text().replace("$schema=../../../docs", f"$schema={ROOT / 'docs'}")
    text = text.replace("  ground: {kind: slope, angle: 10, toe: 5.0, height: 1.0}",
                        "  georeference: {crs: 'EPSG:25832', origin: [692400.0, 5336100.0], rotation: -120, "
                        "elevation: 512.0}\n  ground: {kind: landxml, file: site.xml, surface: existing}")
    text = text.replace("target: {kind: plane, height: 0.0}", "target: {kind: landxml, file: site.xml, surface: level}")
    path = tmp_path / "level_patch_landxml.yaml"
    path.write_text(text)
    mission = load_mission(path)
    x, y = np.meshgrid(np.linspace(-6, 12, 50), np.linspace(-7, 7, 40))
    assert np.abs(heights(mission.spec.site.ground, x, y) - heights(ground, x, y)).max() < 1e-3
    out = tmp_path / "run"
    run_mission(path, out=out, seed=0, handle_signals=False, progress_display=False, run_log=False)
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "success", (report["reason"], report["stopped_at"])
    final = report["final_error"]
    assert final["source"] == "true_terrain" and final["no_target_cells"] == 0  # the TIN covers every ROI cell
    assert final["mean_abs_m"] < 0.10
