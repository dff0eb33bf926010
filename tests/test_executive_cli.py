"""The command line: every subcommand, `earthcut run` end to end with a fake backend, README and CI."""

from __future__ import annotations

import json
import re
import signal
from pathlib import Path

import py_trees
import pytest

from executive_fakes import FakeBackend, Recorder, Survey, fake_registry

from earthcut.executive.cli import main, schema_json
from earthcut.executive.registry import Registry, using

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
COMMANDS = ["validate", "schema", "tree", "plugins", "run", "emulate", "bench", "sim-demo", "urdf"]


@pytest.fixture(autouse=True)
def clean():
    py_trees.blackboard.Blackboard.storage.clear()
    Recorder.calls.clear()
    FakeBackend.instances.clear()


@pytest.fixture
def fakes():
    with using(fake_registry()) as reg:
        yield reg


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as caught:
        main(["--help"])
    assert caught.value.code == 0
    out = capsys.readouterr().out
    for command in COMMANDS:
        assert re.search(rf"^\s+{command}\s", out, re.M), command


def test_validate_the_example_missions_with_the_installed_entry_points(capsys):
    """What `earthcut validate missions/*.yaml` does on a fresh install (real registry)."""
    files = sorted(MISSIONS.glob("*.yaml"))
    assert {f.name for f in files} >= {"quick.yaml", "slope45.yaml", "slope45_finish.yaml"}
    with using(Registry()):
        rc, out, err = run_cli(capsys, "validate", *map(str, files))
    assert rc == 0, err
    assert "Traceback" not in err
    assert out.count(": ok: mission") == len(files)
    for line in err.splitlines():  # only warnings, each located
        assert re.match(r"^.+:\d+:\d+: \S+: warning: ", line), line


def test_tree_prints_the_whole_task(capsys, fakes):
    rc, out, _ = run_cli(capsys, "tree", str(MISSIONS / "slope45.yaml"), "--format", "unicode")
    assert rc == 0
    for expected in ["DigCycle", "TipGrading", "WithinTipGradingThreshold?", "TipGrade", "NormalDig", "MoveBase",
                     "ForEachBaseLocation", "Inspect ", "InspectionPassed?", "RedigUntilInspectionPasses", "├──"]:
        assert expected in out, expected
    assert "not built yet" not in out  # every leaf of the default tree is built


@pytest.mark.parametrize("fmt, check", [("ascii", lambda s: s.isascii() and "`-- " in s),
                                        ("dot", lambda s: s.startswith("digraph")),
                                        ("yaml", lambda s: s.startswith("tree:\n  root:\n"))])
def test_tree_formats(capsys, fakes, fmt, check):
    rc, out, _ = run_cli(capsys, "tree", str(MISSIONS / "quick.yaml"), "--format", fmt)
    assert rc == 0 and check(out)


def test_tree_of_a_broken_mission_is_a_located_error(capsys, fakes):
    rc, _, err = run_cli(capsys, "tree", str(ROOT / "tests/data/missions/tree_unknown_node.yaml"))
    assert rc == 2 and ":22:5: tree.root.Sequense: unknown node type" in err


def test_plugins_lists_every_family(capsys, fakes):
    fakes.add("planning", "broken_planner", loader=lambda: 1 / 0, source="tests:broken")
    rc, out, _ = run_cli(capsys, "plugins")
    assert rc == 0
    for family in ["mapping", "planning", "mpc", "inspection", "backends", "behaviours"]:
        assert re.search(rf"^{family} \(earthcut\.{family}\):$", out, re.M)
    assert "broken_planner  failed to load: ZeroDivisionError: division by zero" in out
    assert re.search(r"^  Survey +not built yet \(issue: a survey issue \(test\)\)", out, re.M)
    assert re.search(r"^  Inspect +built -- swing sweep, stereo capture, MVS", out, re.M)
    assert re.search(r"^  mvs_two_step +ok", out, re.M)
    assert re.search(r"^  Wait +built -- wait on the machine's clock", out, re.M)


@pytest.mark.parametrize("which", ["mission", "machine"])
def test_schema(capsys, which):
    rc, out, _ = run_cli(capsys, "schema", which)
    assert rc == 0 and out == schema_json(which)
    assert "properties" in json.loads(out)


def test_urdf(capsys):
    rc, out, _ = run_cli(capsys, "urdf", "hx300")
    assert rc == 0 and "<robot" in out and 'name="swing"' in out
    rc, out2, _ = run_cli(capsys, "urdf", str(MISSIONS / "machines" / "hx300.yaml"))
    assert rc == 0 and out2 == out


def test_urdf_of_a_broken_machine_file_is_located(capsys):
    broken = ROOT / "tests/data/missions/machines/broken.yaml"
    rc, out, err = run_cli(capsys, "urdf", str(broken))
    assert rc == 2 and out == ""
    assert f"{broken}:8:9: undercarriage.mass: Input should be greater than 0" in err
    rc, _, err = run_cli(capsys, "urdf", "no/such/machine.yaml")
    assert rc == 2 and "no/such/machine.yaml:1:1: (top level): file not found" in err


def test_bench_prints_figures_and_json(capsys, monkeypatch):
    from earthcut import bench

    monkeypatch.setattr(bench, "available", lambda: ["alpha", "beta", "slow"])
    monkeypatch.setattr(bench, "by_default", lambda: ["alpha", "beta"])  # "slow" runs only when named
    calls = []
    monkeypatch.setattr(bench, "run", lambda name, quick=False: calls.append((name, quick)) or {
        f"{name}.latency_ms": 1.5, f"{name}.rate_hz": 10.0})
    rc, out, _ = run_cli(capsys, "bench", "--json", "--quick")
    assert rc == 0 and calls == [("alpha", True), ("beta", True)]
    assert json.loads(out) == {"alpha.latency_ms": 1.5, "alpha.rate_hz": 10.0, "beta.latency_ms": 1.5,
                               "beta.rate_hz": 10.0}
    rc, out, _ = run_cli(capsys, "bench", "beta")
    assert rc == 0 and out.splitlines() == ["beta.latency_ms\t1.5", "beta.rate_hz\t10"]
    rc, _, err = run_cli(capsys, "bench", "gamma")
    assert rc == 2 and "no benchmark 'gamma'; available: alpha, beta, slow" in err


def test_the_mission_sets_run_only_when_named():
    from earthcut import bench

    assert "missions" in bench.available() and "missions" not in bench.by_default()
    assert {"task", "planning", "mapping"} <= set(bench.by_default())


# ----------------------------------------------------------------------------- run


def mission_with_tree(tmp_path: Path, tree: str, backend: str = "{kind: fake}") -> Path:
    text = (MISSIONS / "quick.yaml").read_text().replace("backend: {kind: sim}", f"backend: {backend}")
    path = tmp_path / "mission.yaml"
    path.write_text(text + tree)
    return path


def read_report(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


WORKING_TREE = """
tree:
  root:
    Sequence:
      name: Job
      children:
        - BackendHealthy
        - TargetReachable
        - EternalGuard:
            name: Guard
            conditions: [EstopClear]
            child: {Wait: {duration: 1.0}}
        - SetBlackboard: {key: /job/done, value: true}
"""


def test_run_a_tree_of_built_leaves(capsys, fakes, tmp_path):
    out = tmp_path / "run"
    rc, stdout, err = run_cli(capsys, "run", str(mission_with_tree(tmp_path, WORKING_TREE)), "--out", str(out),
                              "--seed", "4")
    assert rc == 0, err
    report = read_report(out)
    assert report["status"] == "success" and report["reason"] == "the tree succeeded"
    assert report["seed"] == 4 and report["backend"] == "fake" and report["mission"] == "quick"
    assert report["ticks"] == 11 and report["duration"]["machine_s"] == pytest.approx(1.1)
    assert report["unbuilt"] == [] and report["faults"] == []
    nodes = {b["node"]: b for b in report["behaviours"]}
    assert nodes["Job/Guard/Wait"]["running_s"] == pytest.approx(1.0)
    assert nodes["Job/Guard/EstopClear?"]["ticks"] == 11
    assert any(h["node"] == "Job" and h["new"] == "SUCCESS" for h in report["history"])
    assert FakeBackend.instances[0].seed == 4 and FakeBackend.instances[0].calls[-1] == "stop"
    assert "quick: success" in stdout


def test_run_emulate_needs_the_can_backend(capsys, fakes, tmp_path):
    out = tmp_path / "run"
    rc, _, err = run_cli(capsys, "run", str(mission_with_tree(tmp_path, WORKING_TREE)), "--out", str(out), "--emulate")
    assert rc == 3 and "--emulate" in err and "--backend can" in err
    assert read_report(out)["status"] == "not_run" and not FakeBackend.instances


UNBUILT_TREE = """
tree:
  root:
    Parallel:
      name: Mission
      policy: success_on_selected
      selected: [Task]
      children:
        - UpdateLandscape
        - Sequence:
            name: Task
            children:
              - BackendHealthy
              - Survey: {passes: 2}
"""


def test_validate_counts_the_unbuilt_leaves(capsys, fakes, tmp_path):
    rc, stdout, err = run_cli(capsys, "validate", str(mission_with_tree(tmp_path, UNBUILT_TREE)))
    assert rc == 0, err
    assert stdout.rstrip().endswith("tree from the file, 1 leaves not built yet")


def test_run_refuses_unbuilt_leaves_and_says_so(capsys, fakes, tmp_path):
    out = tmp_path / "run"
    rc, stdout, err = run_cli(capsys, "run", str(mission_with_tree(tmp_path, UNBUILT_TREE)), "--out", str(out))
    assert rc == 3
    assert "1 leaves of this tree are not built yet:" in err
    assert re.search(r"^  \S+mission.yaml:\d+:\d+: Survey: not built yet \(issue: a survey issue \(test\)\)$", err, re.M)
    assert "UpdateLandscape" in stdout  # the tree is shown
    report = read_report(out)
    assert report["status"] == "not_run" and "not built yet" in report["reason"]
    assert {u["leaf"] for u in report["unbuilt"]} == {"Survey"}
    assert FakeBackend.instances == []  # nothing was started


def test_run_refuses_a_backend_that_fails_to_load(capsys, tmp_path):
    registry = fake_registry()
    registry.add("backends", "sim", loader=lambda: __import__("earthcut.backends.sim.nowhere"))
    with using(registry):
        rc, _, err = run_cli(capsys, "run", str(mission_with_tree(tmp_path, WORKING_TREE, "{kind: sim}")),
                             "--out", str(tmp_path / "run"))
    assert rc == 3
    assert "cannot run: backend 'sim' is installed but failed to load: ModuleNotFoundError" in err
    assert read_report(tmp_path / "run")["missing"][0].startswith("backend 'sim' is installed but failed")


def test_run_allow_unbuilt_records_where_it_stopped(capsys, tmp_path):
    """On the real sim backend and mapping plugin: the map updates, then the task meets an unbuilt leaf."""
    out = tmp_path / "run"
    path = mission_with_tree(tmp_path, UNBUILT_TREE, "{kind: sim}")
    registry = Registry()  # the installed entry points (the real sim and mapper), plus the unbuilt test leaf
    registry.add("behaviours", "Survey", Survey)
    with using(registry):
        rc, stdout, _ = run_cli(capsys, "run", str(path), "--out", str(out), "--allow-unbuilt")
    assert rc == 1
    report = read_report(out)
    assert report["status"] == "failure" and report["ticks"] == 1
    assert report["stopped_at"]["feedback"].startswith("not built yet: Survey")
    failed = {h["node"] for h in report["history"] if h["new"] == "FAILURE"}
    assert "Mission/Task/Survey" in failed
    landscape = next(b for b in report["behaviours"] if b["node"] == "Mission/UpdateLandscape")
    assert landscape["ticks"] == 1 and landscape["failures"] == 0 and report["error"] is None
    assert report["final_error"]["source"] == "true_terrain"  # the results are there even for a failed run
    assert "failure" in stdout


def test_run_backend_override(capsys, fakes, tmp_path):
    rc, _, err = run_cli(capsys, "run", str(mission_with_tree(tmp_path, WORKING_TREE, "{kind: sim}")),
                         "--backend", "fake", "--out", str(tmp_path / "run"))
    assert rc == 0, err
    assert read_report(tmp_path / "run")["backend"] == "fake"
    rc, _, err = run_cli(capsys, "run", str(mission_with_tree(tmp_path, WORKING_TREE)), "--backend", "cann",
                         "--out", str(tmp_path / "run2"))
    assert rc == 3 and "unknown backend 'cann'" in err


def test_run_backend_override_that_needs_settings_is_refused(capsys, fakes, tmp_path):
    class NeedsBus(FakeBackend):
        class Config(FakeBackend.Config):
            bus: str

    fakes.add("backends", "needs_bus", NeedsBus)
    rc, _, err = run_cli(capsys, "run", str(mission_with_tree(tmp_path, WORKING_TREE)), "--backend", "needs_bus",
                         "--out", str(tmp_path / "run"))
    assert rc == 3 and "Traceback" not in err
    assert "cannot run: backend 'needs_bus' cannot run on its default config (Field required)" in err
    assert FakeBackend.instances == []


def test_sigterm_during_a_run_still_writes_the_report(capsys, fakes, tmp_path):
    tree = ("\ntree:\n  root:\n    Parallel:\n      children:\n        - Recorder: {name: Digging}\n"
            "        - SignalSelf: {at_tick: 5, signal: SIGTERM}\n")
    out = tmp_path / "run"
    rc, _, _ = run_cli(capsys, "run", str(mission_with_tree(tmp_path, tree)), "--out", str(out))
    assert rc == 128 + signal.SIGTERM
    report = read_report(out)
    assert report["status"] == "stopped" and report["reason"] == "stopped by SIGTERM"
    assert "Parallel/Digging" in report["stopped_running"]
    assert Recorder.terminated() == ["Digging"]
    assert FakeBackend.instances[0].calls.count("stop") == 1


def test_run_of_an_invalid_mission_exits_2(capsys, fakes, tmp_path):
    rc, _, err = run_cli(capsys, "run", str(ROOT / "tests/data/missions/negative_tolerance.yaml"),
                         "--out", str(tmp_path / "run"))
    assert rc == 2 and "tolerances.final" in err and not (tmp_path / "run").exists()


# ----------------------------------------------------------------------------- README and CI


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    quickstart = text.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.+?)\n```", quickstart)


def test_readme_quickstart_is_two_commands():
    install_and_run, test = readme_commands()
    assert "earthcut run missions/" in install_and_run and "pip install" in install_and_run
    assert "'.[test]'" in test and "pytest" in test


def test_ci_runs_the_readmes_test_command_and_fails_on_no_tests():
    script = (ROOT / ".ci" / "run").read_text()
    test = readme_commands()[1]
    assert f'TEST_COMMAND="{test}"' in script
    assert "git clone" in script and '"$status" -eq 5' in script


def test_machine_readable_output_stays_clean_in_a_real_process():
    """Importing a backend (PyBullet prints its build time from C) must not reach stdout."""
    import subprocess
    import sys

    import yaml

    result = subprocess.run([sys.executable, "-m", "earthcut.executive.cli", "tree", str(MISSIONS / "quick.yaml"),
                             "--format", "yaml"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    document = yaml.safe_load(result.stdout)
    assert list(document["tree"]) == ["root", "subtrees"]


def test_sim_demo_command_saves_height_maps(capsys, tmp_path):
    rc, stdout, _ = run_cli(capsys, "sim-demo", "--out", str(tmp_path), "--duration", "12", "--no-sensors")
    assert rc == 0
    figures = json.loads(stdout[stdout.index("{"):])
    assert figures["volume_error_m3"] == pytest.approx(0.0, abs=1e-9)  # soil conserved
    assert figures["volume_lowered_m3"] > 0.1  # the first cut happened
    assert {Path(p).name for p in figures["images"]} == {"before.png", "after.png", "difference.png"}
    assert all(Path(p).stat().st_size > 5000 for p in figures["images"])


@pytest.mark.filterwarnings("ignore:'.*' deprecated:DeprecationWarning")  # pydot's parser on pyparsing 3
def test_dot_names_the_graph_after_the_mission_and_marks_unbuilt_leaves(capsys, fakes, tmp_path):
    import pydot

    rc, out, _ = run_cli(capsys, "tree", str(mission_with_tree(tmp_path, UNBUILT_TREE)), "--format", "dot")
    assert rc == 0
    (graph,) = pydot.graph_from_dot_data(out)  # well-formed dot
    assert graph.get_name().strip('"') == "quick"  # the mission's name
    nodes = {n.get_label().strip('"').split("\\n")[0]: n for n in graph.get_nodes() if n.get_label()}
    survey = nodes["Survey"]
    assert "dashed" in survey.get("style") and "not built yet" in survey.get_label()
    assert nodes["Mission"].get_shape() == "parallelogram" and "Parallel" in nodes["Mission"].get_label()
    assert "dashed" not in (nodes["BackendHealthy?"].get("style") or "")
    assert len(graph.get_edges()) == len(nodes) - 1  # a tree
