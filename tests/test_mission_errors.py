"""Broken mission files: each exits 2 with a message naming its file, line, column and field.

Every file under ``tests/data/missions/`` holds one mistake and ends with the messages
it must produce, as comments ``# expect: FILE:LINE:COL: field.path: message start``
(FILE relative to the mission's folder). The plugins and the sim backend are stood in
for by fakes (``executive_fakes``), so the checks do not depend on unfinished plugins —
except ``kalman_grid``, whose grid extent the loader fills and checks against the ROI.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from executive_fakes import fake_registry

from earthcut.executive.cli import main
from earthcut.executive.registry import using
from earthcut.plugins.mapping.kalman_grid import KalmanGridMapper
from earthcut.plugins.planning.planner import ExcavationPlanner

DATA = Path(__file__).parent / "data" / "missions"
CASES = sorted(DATA.glob("*.yaml"))
EXPECT = re.compile(r"^# expect: (?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): (?P<field>.*?): (?P<fragment>.*)$")
LOCATED = re.compile(r"^(?P<file>.+?):(?P<line>\d+):(?P<col>\d+): (?P<field>\S.*?): (?P<message>.+)$")


def expectations(path: Path) -> list[tuple[str, str]]:
    """(line prefix, message start) pairs from the file's ``# expect:`` comments."""
    found = []
    for line in path.read_text().splitlines():
        match = EXPECT.match(line)
        if match:
            prefix = f"{path.parent / match['file']}:{match['line']}:{match['col']}: {match['field']}: "
            found.append((prefix, match["fragment"].strip()))
    return found


@pytest.fixture(autouse=True)
def registry():
    with using(fake_registry()) as reg:
        reg.add("mapping", "kalman_grid", KalmanGridMapper)
        reg.add("planning", "dfs_astar", ExcavationPlanner)  # it says which part of the ROI can be finished
        yield reg


def validate(capsys, *paths: Path) -> tuple[int, str, str]:
    rc = main(["validate", *map(str, paths)])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_broken_mission_exits_2_with_located_messages(path, capsys):
    rc, out, err = validate(capsys, path)
    assert rc == 2, out + err
    assert "Traceback" not in out + err
    lines = err.splitlines()
    for prefix, fragment in expectations(path):
        hits = [line for line in lines if line.startswith(prefix)]
        assert hits, f"no message at {prefix!r}; got:\n{err}"
        assert any(h[len(prefix):].startswith(fragment) for h in hits), f"{hits} do not start with {fragment!r}"
    for line in lines:  # every message is located and names a field
        assert LOCATED.match(line), f"unlocated message: {line!r}"


def test_the_broken_set_is_broad():
    with_expectations = [p for p in CASES if expectations(p)]
    assert len(with_expectations) == len(CASES)
    assert len(CASES) >= 25
    fields = {prefix.split(": ")[1] for p in CASES for prefix, _ in expectations(p)}
    assert len(fields) >= 25  # distinct mistakes, not one mistake in many files


def test_unknown_key_gets_a_did_you_mean(capsys):
    rc, _, err = validate(capsys, DATA / "unknown_nested_key.yaml")
    assert rc == 2
    assert f"{DATA / 'unknown_nested_key.yaml'}:8:56: roi.widht: unknown field 'widht'; did you mean 'width'?" in err


def test_unknown_plugin_lists_the_installed_ones(capsys):
    rc, _, err = validate(capsys, DATA / "unknown_plugin_no_match.yaml")
    assert rc == 2
    assert "unknown mpc plugin 'ipopt'; installed: cvxpy, ilqr_al, osqp, unconstrained" in err


def test_a_machine_file_mistake_is_located_in_the_machine_file(capsys):
    rc, _, err = validate(capsys, DATA / "machine_file_error.yaml")
    assert rc == 2
    assert f"{DATA / 'machines' / 'broken.yaml'}:8:9: undercarriage.mass:" in err
    assert f"{DATA / 'machine_file_error.yaml'}:2:10: machine:" in err


def test_many_files_at_once_report_each_and_still_exit_2(capsys):
    good = Path(__file__).parents[1] / "missions" / "quick.yaml"
    rc, out, err = validate(capsys, good, DATA / "negative_tolerance.yaml", DATA / "slope_over_90.yaml")
    assert rc == 2
    assert f"{good}: ok" in out
    assert "tolerances.final" in err and "site.ground.angle" in err


def test_the_console_script_shows_no_traceback():
    """The real command, in its own process, with the installed entry points."""
    result = subprocess.run([sys.executable, "-m", "earthcut.executive.cli", "validate",
                             str(DATA / "wrong_type_list.yaml"), str(DATA / "yaml_syntax.yaml")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert "Traceback" not in result.stdout + result.stderr
    assert f"{DATA / 'wrong_type_list.yaml'}:12:17: base_locations: Input should be a valid list" in result.stderr
    assert f"{DATA / 'yaml_syntax.yaml'}:8:65: (top level): YAML syntax error" in result.stderr


def test_the_old_slope45_dump_site_is_refused_inside_the_tail_swing_envelope(tmp_path, capsys):
    """slope45's dump site before it became an area — a point 5 m behind the three base locations — read as a
    disc of the default 1.5 m radius reaches to 3.5-3.6 m from their swing axes: inside the 3.2 m tail swing
    plus the 0.5 m the pile keeps clear of it. Located at the radius (the centre itself is clear of it)."""
    text = (Path(__file__).parents[1] / "missions" / "slope45.yaml").read_text()
    start = text.index("dump_site:\n")
    end = text.index("\n\n", start)
    text = text[:start] + "dump_site: {x: -6.0, y: 3.5, release_height: 1.5}" + text[end:]
    text = text.replace("machine: machines/hx300.yaml", "machine: hx300")
    path = tmp_path / "old_dump.yaml"
    path.write_text(text)
    line = text[:text.index("dump_site:")].count("\n") + 1
    rc, _, err = validate(capsys, path)
    assert rc == 2
    within = {0: "3.62", 1: "3.50", 2: "3.62"}  # the middle base location stands straight in front of it
    for i, distance in within.items():
        assert (f"{path}:{line}:12: dump_site.radius: the dump area comes within {distance} m of base_locations[{i}]'s "
                f"swing axis") in err, err
    assert "make the radius at most 1.30 m" in err


QUICK = Path(__file__).parents[1] / "missions" / "quick.yaml"


@pytest.mark.parametrize("old, new, where, suggestion", [
    ("ground: {kind: slope,", "ground: {kind: slop,", "site.ground", "did you mean 'slope'?"),
    ("target: {kind: plane,", "target: {kind: plain,", "target", "did you mean 'plane'?"),
    ("roi: {kind: rectangle,", "roi: {kind: rectangel,", "roi", "did you mean 'rectangle'?"),
    ("backend: {kind: sim}", "backend: {kind: sm}", "backend.kind", "did you mean 'sim'?"),
])
def test_an_unknown_kind_gets_a_did_you_mean(tmp_path, capsys, old, new, where, suggestion):
    text = QUICK.read_text()
    assert old in text
    path = tmp_path / "kind.yaml"
    path.write_text(text.replace(old, new))
    line = next(i for i, row in enumerate(text.splitlines(), 1) if old in row)
    rc, _, err = validate(capsys, path)
    assert rc == 2
    [message] = err.splitlines()
    assert message.startswith(f"{path}:{line}:") and f": {where}: " in message, message
    assert message.endswith(suggestion) or f"; {suggestion};" in message, message


def test_an_unknown_kind_far_from_any_gets_no_suggestion(tmp_path, capsys):
    path = tmp_path / "kind.yaml"
    path.write_text(QUICK.read_text().replace("target: {kind: plane,", "target: {kind: volcano,"))
    rc, _, err = validate(capsys, path)
    assert rc == 2 and "Input tag 'volcano'" in err and "did you mean" not in err


@pytest.mark.parametrize("text", ["", "# nothing but a comment\n\n"])
def test_an_empty_file_is_one_message(tmp_path, capsys, text):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    rc, out, err = validate(capsys, path)
    assert (rc, out, err) == (2, "", f"{path}:1:1: (top level): the file is empty\n")


def test_a_control_character_is_a_located_mistake_not_an_internal_error(tmp_path, capsys):
    path = tmp_path / "bell.yaml"
    text = QUICK.read_text().replace("name: quick", "name: qu\aick")
    path.write_text(text)
    line = text.splitlines().index("name: qu\aick") + 1
    rc, _, err = validate(capsys, path)
    assert rc == 2
    assert err == (f"{path}:{line}:9: (top level): the character U+0007 is not allowed in YAML (a control character); "
                   f"remove it\n")


@pytest.mark.parametrize("old, new, fragment", [
    ("depth: 2.0, width: 2.0}", "depth: 2.0, width: 2e9}",
     "roi: the ROI spans 2 m along x and 2e+09 m along y; at most 200 m either way can be checked"),
    ("  - {x: 0.0, y: 0.0}\n", "  - {x: 0.0, y: 0.0}\n  - {x: 123456789012345, y: 0.0}\n",
     "base_locations[1]: base location (1.23457e+14, 0) lies outside the site area"),
    ("  - {x: 0.0, y: 0.0}\n", "  - {x: 0.0, y: 0.0}\n  - {x: -1e308, y: 0.0}\n",
     "base_locations[1]: base location (-1e+308, 0) lies outside the site area"),
    ("cell: 0.1", "cell: 1e-320", "site.cell: the site area is more than 1e308 cells at 9.99989e-321 m"),
])
def test_a_mistyped_size_is_refused_at_once_not_sampled(tmp_path, capsys, old, new, fragment):
    """Sizes the checks would sample every few decimetres (memory errors, minutes) or divide by (cell**2 == 0)."""
    import time

    text = QUICK.read_text()
    assert old in text
    path = tmp_path / "size.yaml"
    path.write_text(text.replace(old, new))
    start = time.perf_counter()
    rc, _, err = validate(capsys, path)
    assert time.perf_counter() - start < 2.0
    assert rc == 2 and "internal error" not in err and fragment in err, err
