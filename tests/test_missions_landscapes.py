"""The missions across landscapes, faces and soils (missions/landscapes/, slope issue's second done-when bullet).

Fast: every mission validates clean with the installed plugins (reach, finishable from its base
locations, dump area), and the set covers what the issue asks for — the four landscapes of the
paper's Fig. 9, faces of 30, 45 and 60 deg and each soil preset. Slow (CI runs it): the shortest
mission end to end through the benchmark module (``earthcut bench missions --quick``), judged on the
simulator's true terrain against the issue's goal.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from earthcut.bench import missions as bench_missions
from earthcut.executive import evaluation
from earthcut.executive.cli import main
from earthcut.executive.grids import read_grids
from earthcut.executive.registry import Registry, using

ROOT = Path(__file__).resolve().parents[1]
LANDSCAPES = ROOT / "missions" / "landscapes"
FILES = sorted(LANDSCAPES.glob("*.yaml"))


def _load(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


def _surface(spec: dict) -> dict:
    """The terrain under any ``uneven`` layer."""
    while spec["kind"] == "uneven":
        spec = spec["base"]
    return spec


def test_the_bench_finds_every_mission_and_the_quick_subset():
    assert len(FILES) >= 7
    assert bench_missions.mission_files() == [p.resolve() for p in FILES]
    quick = bench_missions.mission_files(quick=True)
    assert quick and all(p.parent == LANDSCAPES.resolve() for p in quick)
    assert bench_missions.mission_files(["face45*"]) == sorted(p.resolve() for p in LANDSCAPES.glob("face45*.yaml"))


def test_earthcut_bench_missions_runs_each_mission_in_its_own_process_and_judges_it(monkeypatch, tmp_path):
    from earthcut import bench

    assert "missions" in bench.available()
    runs = []

    def fake_run_one(mission, out, seed=0, timeout_s=0.0):
        runs.append((mission.stem, out))
        return {"status": "success", "machine_time_s": 100.0, "wall_time_s": 40.0,
                "cycles": {"completed": 3, "per_base_location": {"1": {"normal_digging": 2, "tip_grading": 1}}},
                "final_error": {"mean_abs_m": 0.02, "p95_abs_m": 0.07, "max_abs_m": 0.09,
                                "within_tolerance_fraction": 0.99},
                "limits": {"max_power_ratio": 0.5, "max_flow_ratio": 0.9},
                "inspection": {"list": [{"passed": True, "against_truth": {"median_abs_m": 0.004}}]}}

    monkeypatch.setattr(bench_missions, "run_one", fake_run_one)
    figures = bench.run("missions", quick=True)
    assert [name for name, _ in runs] == list(bench_missions.QUICK)
    name = bench_missions.QUICK[0]
    assert figures[f"missions.{name}.status_ok"] == 1.0
    assert figures[f"missions.{name}.cycles_grading"] == 1.0
    assert figures[f"missions.{name}.inspection_median_abs_m"] == 0.004
    assert figures[f"missions.{name}.goal_met"] == 0.0  # the p95 misses
    results = bench_missions.run_missions(bench_missions.mission_files([name]), tmp_path, progress=False)
    row = bench_missions.markdown(results).splitlines()[-1]
    assert row.split("|")[-2].strip() == "missed p95"


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_every_landscape_mission_validates_clean(capsys, path):
    with using(Registry()):
        rc = main(["validate", str(path)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert err.strip() == "" or all("pybullet" in line for line in err.splitlines()), err  # not even a warning
    assert ": ok: mission" in out
    shares = [int(s) for s in re.findall(r"(\d+) %", out.split("finishable from each base location:")[1])]
    assert shares and min(shares) == 100, out  # every base location can finish all of its part of the ROI


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_every_mission_says_what_it_is(path):
    text = path.read_text()
    lines = text.splitlines()
    assert lines[0] == "# yaml-language-server: $schema=../../docs/schema/mission.schema.json"
    header = " ".join(line for line in lines[1:12] if line.startswith("#"))
    assert "Fig. 9" in header
    data = _load(path)
    assert data["name"] == path.stem
    assert data["machine"] == "../machines/hx300.yaml"
    assert len(data["base_locations"]) <= 2
    assert data["executive"]["max_duration_s"] <= 900  # a few minutes of wall time here


def test_the_json_schema_accepts_every_mission():
    jsonschema = pytest.importorskip("jsonschema")
    import json

    from earthcut.executive.cli import schema_json

    schema = json.loads(schema_json("mission"))
    for path in FILES:
        jsonschema.validate(_load(path), schema)


def test_the_set_covers_the_landscapes_faces_and_soils():
    """Fig. 9's four landscapes (the crater and the bumps in the ground worked, the design surface smooth: no
    straight cutting edge can cut features narrower than itself), faces of 30 to 60 deg, the three soils."""
    kinds, faces, soils = set(), set(), set()
    for path in FILES:
        data = _load(path)
        target, ground = _surface(data["target"]), data["site"]["ground"]
        soils.add(data["backend"].get("soil", "loam"))
        assert target["kind"] in ("plane", "slope"), path.name  # a design surface a bucket can cut
        bank = _surface(ground)
        if target["kind"] == "plane":
            kinds.add("flat")
        elif bank["kind"] == "slope_crater":
            kinds.add("crater")
            assert bank["crater_radius"] == 0.7 and bank["crater_depth"] == 0.25
        elif ground["kind"] == "uneven":
            kinds.add("uneven")
            assert ground["amplitude"] >= 0.04 and ground["wavelength"] == 0.8
        else:
            kinds.add("smooth")
        if target["kind"] == "slope":
            faces.add(target["angle"])
            # the bank is steeper than the target, and stands: below the soil's intact face angle
            cut_face = {"sandy_loam": 60, "loam": 65, "clay_loam": 70}[data["backend"].get("soil", "loam")]
            assert target["angle"] < bank["angle"] <= cut_face, path.name
    assert kinds == {"smooth", "crater", "uneven", "flat"}
    assert {30, 45, 60} <= faces
    assert soils == {"sandy_loam", "loam", "clay_loam"}


def test_the_ground_stands_above_the_target_over_every_roi():
    """Digging only removes soil: a mission whose ground dips below its target anywhere in the ROI could not
    meet its tolerance whatever the machine did."""
    from pydantic import TypeAdapter

    from earthcut.model.terrain import TerrainSpec, heights

    spec = TypeAdapter(TerrainSpec)
    for path in FILES:
        data = _load(path)
        roi = data["roi"]
        cx, cy = roi["centre"]
        x, y = np.meshgrid(np.linspace(cx - roi["depth"] / 2, cx + roi["depth"] / 2, 60),
                           np.linspace(cy - roi["width"] / 2, cy + roi["width"] / 2, 50))
        soil = heights(spec.validate_python(data["site"]["ground"]), x, y) - \
            heights(spec.validate_python(data["target"]), x, y)
        assert soil.min() >= -1e-9, (path.name, float(soil.min()))
        assert soil.mean() > 0.2, path.name  # and there is a cut to make


# ----------------------------------------------------------------------------- end to end (slow)

#: ``flat`` (the quick subset) as measured (seed 0, shared 2-core VM, docs/results.md): success in 9 cycles,
#: mean 2.3 cm, p95 3.8 cm, 100 % within 10 cm, power 0.59 and flow 0.91 of the limits: every goal met.


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("missions")
    ((mission, report),) = bench_missions.run_missions(bench_missions.mission_files(quick=True), out,
                                                       progress=False)
    return mission, report


@pytest.mark.slow(wall_s=290)  # the flat landscape mission, 7-9 dig cycles and an inspection
def test_the_quick_mission_succeeds_on_the_true_terrain(quick_run):
    _, report = quick_run
    assert report["status"] == "success", (report.get("reason"), report.get("stopped_at"))
    assert report["final_error"]["source"] == "true_terrain"
    figures = bench_missions.figures_of(report)
    assert figures["cycles"] >= 1
    for key, op, goal in bench_missions.GOALS:  # the slope issue's goal, on the true terrain
        value = figures[key]
        assert math.isfinite(value) and (value <= goal if op == "<=" else value >= goal), (key, value, goal)
    assert figures["goal_met"] == 1.0
    assert figures["inspections_passed"] >= 1 and figures["inspection_median_abs_m"] <= 0.01


@pytest.mark.slow
def test_the_quick_mission_grids_agree_with_its_report(quick_run):
    _, report = quick_run
    grids = read_grids(Path(report["_out"]) / "grids.npz")
    recomputed = evaluation.final_error(grids["true_terrain"], grids["target"], grids["roi_mask"],
                                        report["final_error"]["tolerance_m"], "true_terrain")
    assert recomputed == report["final_error"]
    before = np.clip(grids["initial"] - grids["target"], 0, None)[grids["roi_mask"]].sum()
    after = np.clip(grids["true_terrain"] - grids["target"], 0, None)[grids["roi_mask"]].sum()
    assert after < 0.2 * before


@pytest.mark.slow
def test_the_markdown_table_has_a_goal_column(quick_run):
    mission, report = quick_run
    table = bench_missions.markdown([(mission, report)])
    header, rule, row = table.splitlines()
    assert header.split("|")[-2].strip() == "goal"
    assert row.startswith(f"| `{mission.stem}` |")
    assert row.split("|")[-2].strip() in ("met",) or row.split("|")[-2].strip().startswith("missed ")
