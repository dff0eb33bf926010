"""A quiet, quick command line: no PyBullet banner, no simulator for the commands that do not simulate,
--version, a bare `earthcut` that lists the commands, help for every argument, counts as integers."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from earthcut.executive import cli

ROOT = Path(__file__).resolve().parents[1]
QUICK = str(ROOT / "missions" / "quick.yaml")
QUICK_TEXT = (ROOT / "missions" / "quick.yaml").read_text()
BANNER = "pybullet build time"

#: what a plugin needs only when it works (the simulator is tested apart: it must never be there)
PLUGIN_HEAVY = ("cv2", "osqp", "cvxpy", "kiss_icp", "scipy.optimize")
#: libraries (top-level packages) that a check of a mission never needs: the plugins' solvers, scipy at all,
#: plotting, the run log and the CAN bus
NOT_FOR_A_CHECK = ("pybullet", "cv2", "osqp", "cvxpy", "kiss_icp", "scipy", "matplotlib", "mcap", "can",
                   "cantools", "ray")
#: the plugins' and backends' implementation modules (their configs are in light modules of their own)
IMPLEMENTATIONS = ("earthcut.plugins.mpc.osqp_mpc", "earthcut.plugins.mpc.cvxpy_mpc", "earthcut.plugins.mpc.ilqr_al",
                   "earthcut.plugins.mpc.baseline", "earthcut.plugins.inspection.mvs_two_step",
                   "earthcut.plugins.inspection.single_view", "earthcut.plugins.inspection.lidar_only",
                   "earthcut.plugins.mapping.kalman_grid", "earthcut.backends.sim.backend",
                   "earthcut.backends.sim.world", "earthcut.backends.can.backend")

_MODULES_AFTER = """
import json, sys
from earthcut.executive.cli import main
rc = main(sys.argv[1:])
sys.stdout.flush()
print("\\nMODULES " + json.dumps({"rc": rc, "modules": sorted(sys.modules)}))
"""


def modules_after(*argv: str) -> tuple[int, set[str], str, str]:
    """Run the command line in a fresh interpreter; its exit status, the modules it imported, stdout, stderr."""
    result = subprocess.run([sys.executable, "-c", _MODULES_AFTER, *argv], capture_output=True, text=True,
                            timeout=300, cwd=ROOT)
    out, _, tail = result.stdout.rpartition("\nMODULES ")
    assert tail, result.stderr
    found = json.loads(tail)
    return found["rc"], set(found["modules"]), out, result.stderr


@pytest.fixture(scope="module")
def validate_and_tree():
    """Each command in a fresh interpreter, after a first validate has written the leaf models' cache (the
    session's own, tests/conftest.py): the second and later checks of a mission are the ones to be quick."""
    modules_after("validate", QUICK)
    return {"validate": modules_after("validate", QUICK), "tree": modules_after("tree", QUICK, "--format", "ascii")}


@pytest.mark.parametrize("command", ["validate", "tree"])
def test_commands_that_do_not_simulate_import_no_simulator_and_print_no_banner(validate_and_tree, command):
    rc, modules, out, err = validate_and_tree[command]
    assert rc == 0, err
    assert not {m for m in modules if m == "pybullet" or m.startswith(("pybullet.", "pybullet_utils"))}
    assert BANNER not in out and BANNER not in err


@pytest.mark.parametrize("command", ["validate", "tree"])
def test_commands_that_do_not_simulate_import_no_plugin_solver(validate_and_tree, command):
    """A check of a file loads the plugins' Config models from their light modules, and the modules that do load
    (the planner) name their solvers and renderers lazily (model/lazy.py): neither OpenCV, OSQP, KISS-ICP nor
    matplotlib comes in."""
    _, modules, _, _ = validate_and_tree[command]
    assert not [m for m in PLUGIN_HEAVY if m in modules]
    assert not [m for m in modules if m == "matplotlib" or m.startswith("matplotlib.")]


#: the configs of the plugin slots and the backend quick.yaml chooses by name alone
UNGIVEN_CONFIGS = {"earthcut.plugins.mpc.config", "earthcut.plugins.inspection.config", "earthcut.backends.sim.config"}


@pytest.mark.parametrize("command", ["validate", "tree"])
def test_commands_that_do_not_simulate_load_the_plugins_configs_only(validate_and_tree, command):
    """The registry loads each chosen plugin's and backend's Config from its light module (the entry points in
    earthcut.<family>.config), so neither scipy nor any solver, renderer or bus library comes in; the planner is
    the one plugin loaded (it answers what each base location can finish). validate does not even load the Config
    of a built-in member the mission gives no config section: its defaults validate (test_executive_registry.py)."""
    rc, modules, _, err = validate_and_tree[command]
    assert rc == 0, err
    assert not sorted(m for m in modules if m.split(".")[0] in NOT_FOR_A_CHECK)
    assert not sorted(m for m in IMPLEMENTATIONS if m in modules)
    if command == "validate":  # tree builds the tree: its leaves' modules name the plugins' result and config types
        assert not UNGIVEN_CONFIGS & modules


def test_validate_imports_no_leaf_and_no_py_trees(validate_and_tree):
    """Validate checks the tree against the leaves' declarations (executive/leaf_model.py, cached), and the
    parameters the default tree gives (PlanCycle's profile) against a Config kept apart from its behaviour."""
    rc, modules, _, err = validate_and_tree["validate"]
    assert rc == 0, err
    assert not [m for m in modules if m.split(".")[0] == "py_trees"]
    assert not [m for m in modules if m.startswith("earthcut.behaviours.") and m not in (
        "earthcut.behaviours.keys", "earthcut.behaviours.leaf_config", "earthcut.behaviours.plan_cycle_config")]


def test_validate_loads_the_config_of_a_section_the_mission_gives_and_no_more(tmp_path):
    text = QUICK_TEXT.replace("  mpc: osqp\n", "  mpc: {name: osqp, config: {horizon: 4.0}}\n").replace(
        "backend: {kind: sim}", "backend: {kind: sim, soil: clay_loam}")
    assert text != QUICK_TEXT
    mission = tmp_path / "quick.yaml"
    mission.write_text(text)
    rc, modules, _, err = modules_after("validate", str(mission))
    assert rc == 0, err
    assert {"earthcut.plugins.mpc.config", "earthcut.backends.sim.config"} <= modules
    assert "earthcut.plugins.inspection.config" not in modules
    assert not sorted(m for m in IMPLEMENTATIONS if m in modules)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("horizon: 4.0", "horizon: -4.0"))
    rc, _, _, err = modules_after("validate", str(bad))
    assert rc == 2 and "plugins.mpc.config.horizon" in err


def test_no_command_prints_the_pybullet_banner_not_even_one_that_simulates():
    """`plugins` loads every backend; the simulator imports PyBullet when it builds its world, quietly."""
    rc, _, out, err = modules_after("plugins")
    assert rc == 0 and BANNER not in out and BANNER not in err
    code = ("from earthcut.backends.sim import world\n"
            "assert isinstance(world.pb.DIRECT, int)\n"  # the first use imports it
            "print('imported')\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout == "imported\n" and BANNER not in result.stderr


def test_a_client_connecting_prints_nothing_on_stdout_also_when_python_captures_it():
    """PyBullet prints ``argv[0]=`` on C's stdout when a client connects; a caller that quiets Python's stdout
    with a StringIO (a benchmark running a mission) must not get it on descriptor 1 either: `earthcut bench
    reliability --json` printed it before its JSON."""
    code = ("import contextlib, io\n"
            "from earthcut.backends.sim.backend import SimBackend\n"
            "from earthcut.backends.sim import scenarios\n"
            "from earthcut.model import load_machine\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    backend = SimBackend(load_machine(), scenarios.flat_site(), scenarios.quiet(), seed=0)\n"
            "    backend.start()\n"
            "    backend.close()\n"
            "print('done')\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout == "done\n"


def test_version(capsys):
    with pytest.raises(SystemExit) as caught:
        cli.main(["--version"])
    assert caught.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("earthcut ") and out.strip().split()[1][0].isdigit()


def test_bare_earthcut_lists_the_commands_and_the_exit_codes(capsys):
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    for command in ("validate", "schema", "tree", "plugins", "run", "replay", "emulate", "bench", "sim-demo", "ba",
                    "urdf"):
        assert f"    {command}" in out, command
    assert "exit status" in out and "EARTHCUT_DEBUG" in out


def _actions(parser: argparse.ArgumentParser, where: str = "earthcut"):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _actions(sub, f"{where} {name}")
            for choice in action._choices_actions:
                yield f"{where} {choice.dest}", choice
        elif not isinstance(action, argparse._HelpAction):
            yield where, action


def test_every_argument_and_command_has_help():
    missing = [f"{where}: {action.dest}" for where, action in _actions(cli._parser())
               if not (action.help and action.help.strip()) or action.help == argparse.SUPPRESS]
    assert not missing


def test_counts_are_printed_as_integers(capsys, monkeypatch):
    from earthcut import bench

    monkeypatch.setattr(bench, "available", lambda: ["alpha"])
    monkeypatch.setattr(bench, "by_default", lambda: ["alpha"])
    monkeypatch.setattr(bench, "run", lambda name, quick=False: {"alpha.cycles": 7.0, "alpha.step_ms": 1.25,
                                                                 "alpha.ok": 1.0})
    assert cli.main(["bench", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"alpha.cycles": 7, "alpha.step_ms": 1.25, "alpha.ok": 1}
    assert cli.main(["bench"]) == 0
    assert capsys.readouterr().out.splitlines() == ["alpha.cycles\t7", "alpha.step_ms\t1.25", "alpha.ok\t1"]
    assert cli.main(["validate", QUICK]) == 0
    out = capsys.readouterr().out
    assert "(~1 bucket load)" in out or "bucket loads)" in out
    assert "~1.0" not in out
