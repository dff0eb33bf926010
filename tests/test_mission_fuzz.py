"""Fuzzing the mission loader: a broken file gets a located ConfigError, never a crash or a hang (issue 16).

Whatever bytes a mission file holds, ``load_mission`` (what ``earthcut validate`` and
``earthcut run`` call) must come back within :data:`MAX_LOAD_S` either with a mission or
with a :class:`ConfigError` whose every message is located (``FILE:LINE:COL: field.path:
message``, on one line, at a line the file has) — no other exception, so no traceback.

The broken files:

* the shipped missions (``missions/*.yaml``, ``missions/landscapes/*.yaml``) and quick.yaml with
  its default tree written out as a ``tree:`` section, edited: lines deleted and duplicated in
  turn, numbers replaced by text, NaN, infinity, a huge value and the like
  (:func:`test_every_single_edit_of_the_missions`); and one to four edits at random
  (hypothesis): delete, duplicate or swap lines, swap values, truncate, insert control
  characters or raw bytes (not UTF-8), change the indentation, replace a number, misspell a word;
* random YAML-ish text from YAML's punctuation and the schema's words;
* random data (valid YAML) on its own and grafted into quick.yaml at a random place;
* known attacks: alias bombs, recursive aliases, deep nesting, control characters, empty files;
* the machine inline: three mistakes in its geometry still crash code outside the loader's files
  (:data:`MACHINE_CRASHES`, strict xfails), so its edits are not among the random ones.

Hypothesis runs derandomized (the same examples on every machine, every run) without an
example database and without its deadline: each load is timed here against
:data:`MAX_LOAD_S` instead. The plugins are the installed ones, but the planner is not asked
which part of the ROI it can finish (0.15 s per base location, ten times the rest of a load);
:func:`test_the_real_planner_on_mutated_missions` asks it, on fewer files.
"""

from __future__ import annotations

import random
import re
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from earthcut.executive.cli import main
from earthcut.executive.mission import load_mission
from earthcut.executive.mission.loader import LoadedMission
from earthcut.executive.registry import Registry, using
from earthcut.executive.tree import build_tree, tree_yaml
from earthcut.model.yamlfile import ConfigError, Located
from earthcut.plugins.planning.planner import ExcavationPlanner

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
SHIPPED = sorted(MISSIONS.glob("*.yaml")) + sorted((MISSIONS / "landscapes").glob("*.yaml"))

#: the most CPU one load may take [s]: a safety bound against hangs (a good file loads in 0.01-0.05 s here, slope45
#: with the real planner's finishability check in ~1 s; wall time on a host shared with runs reached 2.05 s)
MAX_LOAD_S = 2.0
#: the longest the loader may take to refuse an alias bomb [s]
MAX_BOMB_S = 1.0

#: one line of a located message, as `earthcut validate` prints it
LOCATED = re.compile(r"^(?P<file>.+?):(?P<line>\d+):(?P<column>\d+): (?P<field>\S[^\n]*?): (?P<message>[^\n]+)$")

#: numpy warns of the overflows that values such as 1e308 cause in the geometry (which then refuses them);
#: one pytest-xdist worker runs the whole file, so the count of files fuzzed (the last test) sees every test
pytestmark = [pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning",
                                         "ignore:invalid value encountered:RuntimeWarning"),
              pytest.mark.xdist_group("mission_fuzz")]

#: hypothesis, the same on every machine: fixed examples, no database, no deadline (loads are timed here)
FUZZ = dict(derandomize=True, database=None, deadline=None, print_blob=True,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])


class QuickPlanner(ExcavationPlanner):
    """The installed planner (its config is checked as usual) that cannot tell which part of the ROI it finishes."""

    def finishable(self, *args: Any, **kwargs: Any) -> None:
        return None


# ----------------------------------------------------------------------------- what a load must give


class Outcomes:
    """Counts of files loaded (``ok``) and refused over the module, and the fuzz tests that ran (see the last test)."""

    ok = 0
    refused = 0
    tests: set[str] = set()


def assert_located(message: Any, path: Path, lines: int | None) -> None:
    """A message the loader may give: located in the file at a line it has, or in a file it refers to."""
    assert isinstance(message, Located), repr(message)
    text = str(message)
    assert LOCATED.match(text), f"not one located line: {text!r}"
    assert message.line >= 1 and message.column >= 1, text
    if message.file == str(path):
        assert lines is None or message.line <= lines + 1, f"line {message.line} of a {lines}-line file: {text}"
    else:  # a machine file or a height map the mission names
        assert Path(message.file).is_file(), f"located in a file that is not there: {text}"


def check_load(path: Path) -> LoadedMission | ConfigError:
    """Load ``path`` as `earthcut validate` does; assert it answers with a mission or located messages, in time."""
    data = path.read_bytes()
    try:
        lines: int | None = len(data.decode("utf-8").splitlines())
    except UnicodeDecodeError:
        lines = None
    start = time.process_time()  # this process's CPU: a loop that hangs spends it, other processes' load does not
    try:
        answer: LoadedMission | ConfigError = load_mission(path)
    except ConfigError as exc:
        answer = exc
    elapsed = time.process_time() - start
    assert elapsed < MAX_LOAD_S, f"{path.name} took {elapsed:.2f} s of CPU to load"
    if isinstance(answer, ConfigError):
        assert answer.messages, "a ConfigError without a message"
        messages = answer.messages
        Outcomes.refused += 1
    else:
        messages = answer.warnings
        Outcomes.ok += 1
    for message in messages:
        assert_located(message, path, lines)
    return answer


# ----------------------------------------------------------------------------- the files to break


def _quick_with_tree() -> str:
    """quick.yaml with its default tree written out as a ``tree:`` section (as `earthcut tree --format yaml`)."""
    mission = load_mission(MISSIONS / "quick.yaml")
    tree = tree_yaml(build_tree(mission.tree, mission.context()).root)
    return (MISSIONS / "quick.yaml").read_text() + "\n" + tree


def _quick_with_inline_machine() -> str:
    """quick.yaml with the machine file's content in place of ``machine: hx300``."""
    machine = (MISSIONS / "machines" / "hx300.yaml").read_text()
    inline = "".join(f"  {line}\n" if line.strip() else "\n" for line in machine.splitlines())
    return (MISSIONS / "quick.yaml").read_text().replace("machine: hx300\n", "machine:\n" + inline)


@pytest.fixture(scope="module")
def registry() -> Iterator[Registry]:
    """The installed entry points, with the quicker planner."""
    reg = Registry()
    reg.add("planning", "dfs_astar", QuickPlanner)
    with using(reg):
        yield reg


@pytest.fixture(scope="module")
def seeds(registry: Registry) -> dict[str, bytes]:
    """The files to break, by path relative to the missions folder; each loads as it is."""
    found = {p.relative_to(MISSIONS).as_posix(): p.read_bytes() for p in SHIPPED}
    found["quick_tree.yaml"] = _quick_with_tree().encode()
    return found


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory, seeds: dict[str, bytes]) -> Path:
    """A missions folder to write broken files into; its machine files are the shipped ones."""
    root = tmp_path_factory.mktemp("fuzz") / "missions"
    (root / "landscapes").mkdir(parents=True)
    (root / "machines").symlink_to(MISSIONS / "machines", target_is_directory=True)
    for name, data in seeds.items():  # every seed loads as it is (and the loader is warm before timing)
        path = root / name
        path.write_bytes(data)
        assert isinstance(check_load(path), LoadedMission), name
    return root


def write(folder: Path, seed: str, data: bytes) -> Path:
    """The broken version of ``seed``, where the seed would stand (so its relative paths still resolve)."""
    path = folder / Path(seed).with_name("broken.yaml")
    path.write_bytes(data)
    return path


# ----------------------------------------------------------------------------- edits


NUMBER = re.compile(rb"(?<![\w.])-?\d+(?:\.\d+)?(?![\w.])")
VALUE = re.compile(rb"(?<=: )[^\s,{}\[\]#'\"][^,{}\[\]#\n]*?(?=[ \t]*(?:[,}\]\n#]|$))")
WORD = re.compile(rb"[A-Za-z_][A-Za-z_0-9]+")
#: what a number becomes
NUMBERS = [b"abc", b".nan", b".inf", b"-.inf", b"1.0e+400", b"1e400", b"9" * 5000, b"1e308", b"-1e308",
           b"123456789012345", b"0", b"-0.0", b"1e-320", b"true", b"null", b"~", b"[]", b"{}", b"[1, 2, 3]",
           b"''", b"'7'", b"2001-13-45", b"2001-02-03", b"0x1F", b"0o17", b"1_000", b"12:30", b"&n 1", b"*nowhere",
           b"!!str 1", b"!!int x", b"!!float x", b"!!timestamp x", b"!!bool maybe", b"!!binary '@@'", b"!foo 1",
           b"!!python/object:os.system 1", b"!!set {a, b}", b"!!omap [1]", b"!!merge x", b"<<", b"? 1", b"- 1"]
#: what an insertion inserts: control characters, YAML's punctuation, odd Unicode, bytes that are not UTF-8
INSERTS = [b"\x00", b"\x01", b"\x07", b"\x08", b"\x0b", b"\x0c", b"\x1b", b"\x7f", "\x85".encode(), "\ufeff".encode(),
           "\u2028".encode(), "\ufffe".encode(), "\U0001f4a5".encode(), "é".encode(), b"\t", b"\r", b"\r\n",
           b"\n", b"\n\n", b": ", b"- ", b"[", b"]", b"{", b"}", b",", b"&a ", b"*a", b"!", b"!!", b"|", b">",
           b"%", b"@", b"`", b"'", b'"', b"#", b"? ", b"---\n", b"...\n", b"\xff", b"\xc3", b"\xed\xa0\x80",
           b"\x80\x80"]
#: words a misspelt word may become
WORDS = [b"kind", b"slop", b"slope", b"plain", b"plane", b"uneven", b"heightmap", b"rectangle", b"polygon",
         b"rectangel", b"yaw", b"x", b"y", b"name", b"base", b"sim", b"sm", b"none", b"null", b"true", b"tree",
         b"root", b"children", b"Sequence", b"Selector", b"Retry", b"num_failures", b"vertices", b"radius"]
EDITS = ["delete_line", "duplicate_line", "swap_lines", "swap_values", "truncate", "insert", "indent",
         "replace_number", "misspell"]


def edit(data: bytes, kind: str, a: int, b: int, insert: bytes = b"\x00") -> bytes:
    """``data`` with one edit; ``a`` and ``b`` pick where and how (any non-negative integers)."""
    lines = data.split(b"\n")
    n = len(lines)
    if kind == "delete_line":
        return b"\n".join(lines[:a % n] + lines[a % n + 1:])
    if kind == "duplicate_line":
        return b"\n".join(lines[:a % n + 1] + lines[a % n:])
    if kind == "swap_lines":
        i, j = a % n, b % n
        lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines)
    if kind == "truncate":
        return data[:a % (len(data) + 1)]
    if kind == "insert":
        at = a % (len(data) + 1)
        return data[:at] + insert + data[at:]
    if kind == "indent":
        i = a % n
        line = lines[i]
        stripped = line.lstrip(b" ")
        lines[i] = [b" " + line, b"  " + line, line[2:] if line.startswith(b"  ") else stripped,
                    b"\t" * ((len(line) - len(stripped)) // 2 or 1) + stripped][b % 4]
        return b"\n".join(lines)
    if kind == "swap_values":
        found = list(VALUE.finditer(data))
        if len(found) < 2:
            return data
        first, second = sorted((found[a % len(found)], found[b % len(found)]), key=lambda m: m.start())
        if first.start() == second.start():
            return data
        return (data[:first.start()] + second.group() + data[first.end():second.start()] + first.group()
                + data[second.end():])
    if kind == "replace_number":
        found = list(NUMBER.finditer(data))
        if not found:
            return data
        m = found[a % len(found)]
        return data[:m.start()] + NUMBERS[b % len(NUMBERS)] + data[m.end():]
    if kind == "misspell":
        found = list(WORD.finditer(data))
        if not found:
            return data
        m = found[a % len(found)]
        word = m.group()
        k = b // 4 % len(word)
        new = [word[:k] + word[k + 1:], word[:k] + word[k:k + 1] * 2 + word[k + 1:], word[::-1],
               WORDS[b // 4 % len(WORDS)]][b % 4]
        return data[:m.start()] + new + data[m.end():]
    raise ValueError(kind)


def single_edits(data: bytes, every: int = 1) -> Iterator[tuple[str, bytes]]:
    """Every line deleted, every line duplicated, every number replaced twice (the replacements taken in turn);
    with ``every`` > 1, only every so many of each, from a different start for each kind of edit."""
    lines = data.count(b"\n") + 1
    for i in range(0, lines, every):
        yield f"delete line {i + 1}", edit(data, "delete_line", i, 0)
    for i in range(every // 2, lines, every):
        yield f"duplicate line {i + 1}", edit(data, "duplicate_line", i, 0)
    for i in range(every // 3, len(NUMBER.findall(data)), every):
        for b in (i, i + 7):
            yield f"number {i} -> {NUMBERS[b % len(NUMBERS)][:20]!r}", edit(data, "replace_number", i, b)


# ----------------------------------------------------------------------------- the tests


#: one in how many of the single edits each file gets: all of them for quick.yaml, a third for slope45.yaml, one
#: in eight for the others (their edits are much alike, and hypothesis combines edits of every file below)
EVERY = {"quick.yaml": 1, "slope45.yaml": 3}


def test_every_single_edit_of_the_missions(seeds: dict[str, bytes], folder: Path) -> None:
    """Each line of quick.yaml deleted and duplicated, each number replaced twice, and a share of the same edits
    of the other files (:data:`EVERY`): about 500 files, every failing one reported at once."""
    Outcomes.tests.add("single")
    failures, count, outcomes = [], 0, set()
    for seed, data in seeds.items():
        for what, broken in single_edits(data, EVERY.get(seed, 8)):
            count += 1
            path = write(folder, seed, broken)
            try:
                outcomes.add(type(check_load(path)))
            except Exception as exc:  # noqa: BLE001 - collected: every failing edit is reported at once
                failures.append(f"{seed}, {what}: {type(exc).__name__}: {str(exc)[:300]}")
    assert not failures, f"{len(failures)} of {count} edits failed:\n" + "\n".join(failures[:40])
    assert count >= 450 and outcomes == {LoadedMission, ConfigError}


MUTATION = st.tuples(st.sampled_from(EDITS), st.integers(0, 2**16), st.integers(0, 2**16),
                     st.sampled_from(INSERTS) | st.binary(min_size=1, max_size=3))


@settings(max_examples=300, **FUZZ)
@given(seed=st.integers(0, 100), mutations=st.lists(MUTATION, min_size=1, max_size=4))
def test_random_edits_of_the_missions(seeds: dict[str, bytes], folder: Path, seed: int,
                                      mutations: list[tuple[str, int, int, bytes]]) -> None:
    name = sorted(seeds)[seed % len(seeds)]
    Outcomes.tests.add("edits")
    data = seeds[name]
    for kind, a, b, insert in mutations:
        data = edit(data, kind, a, b, insert)
    check_load(write(folder, name, data))


TOKENS = [":", ": ", " ", "  ", "\n", "\n  ", "\n- ", "- ", "[", "]", "{", "}", ", ", "&a ", "*a", "&b ", "*b",
          "<<: ", "!!str ", "!!int ", "!!map ", "!!seq ", "!!binary ", "!!timestamp ", "? ", "| ", "> ", "'", '"',
          "# c", "---", "...", "%YAML 1.1\n", "%TAG ! x\n", "\t", "\x00", "\x1b", "\\", "\\x", "name", "site",
          "area", "ground", "kind", "slope", "plane", "target", "roi", "rectangle", "base_locations", "yaw", "x",
          "y", "plugins", "tree", "root", "1", "-2.5", ".nan", ".inf", "1e400", "null", "true", "2001-01-01", "~"]
YAMLISH = st.lists(st.sampled_from(TOKENS) | st.text(max_size=3), max_size=80).map("".join)


@settings(max_examples=800, **FUZZ)
@given(text=YAMLISH)
def test_random_yamlish_text(folder: Path, text: str) -> None:
    Outcomes.tests.add("text")
    check_load(write(folder, "quick.yaml", text.encode("utf-8")))


KEYS = ["name", "site", "area", "x", "y", "cell", "ground", "kind", "angle", "toe", "height", "target", "roi",
        "centre", "depth", "width", "heading", "vertices", "tolerances", "final", "tip_grading_threshold",
        "base_locations", "yaw", "z", "dump_site", "radius", "release_height", "inspection", "plugins", "mapping",
        "planning", "mpc", "config", "backend", "executive", "tree", "root", "subtrees", "Sequence", "children",
        "machine", "calibration", "file"]
SCALARS = (st.none() | st.booleans() | st.integers(-10**12, 10**12) | st.sampled_from([10**100, -(10**30)])
           | st.floats() | st.text(max_size=6) | st.sampled_from(KEYS + ["slope", "plane", "rectangle", "polygon",
                                                                       "uneven", "heightmap", "hx300", "sim"]))
DATA = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4)
                    | st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=5), inner, max_size=5),
                    max_leaves=25)


def _paths(data: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every key and index path in ``data`` (the empty path first)."""
    yield prefix
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for key, value in items:
        yield from _paths(value, prefix + (key,))


@settings(max_examples=150, **FUZZ)
@given(where=st.integers(0, 10**6), value=DATA, delete=st.booleans())
def test_random_data_grafted_into_quick(folder: Path, where: int, value: Any, delete: bool) -> None:
    """quick.yaml with the value at one of its places replaced by random data (or removed)."""
    Outcomes.tests.add("graft")
    data = yaml.safe_load((MISSIONS / "quick.yaml").read_text())
    places = list(_paths(data))[1:]
    place = places[where % len(places)]
    parent = data
    for part in place[:-1]:
        parent = parent[part]
    if delete:
        del parent[place[-1]]
    else:
        parent[place[-1]] = value
    check_load(write(folder, "quick.yaml", yaml.safe_dump(data).encode()))


@settings(max_examples=300, **FUZZ)
@given(value=DATA)
def test_random_data_as_a_whole_file(folder: Path, value: Any) -> None:
    Outcomes.tests.add("whole")
    check_load(write(folder, "quick.yaml", yaml.safe_dump(value).encode()))


@pytest.mark.parametrize("seed, files", [("quick.yaml", 8), ("slope45.yaml", 2)])
def test_the_real_planner_on_mutated_missions(registry: Registry, folder: Path, seeds: dict[str, bytes],
                                              seed: str, files: int) -> None:
    """The real planner's finishable check, on files whose numbers are moved a little (so that some still load)."""
    rng = random.Random(16)
    registry.add("planning", "dfs_astar", ExcavationPlanner)
    try:
        loaded = 0
        for _ in range(files):
            data = seeds[seed]
            m = rng.choice(list(NUMBER.finditer(data)))
            value = float(m.group()) + rng.choice([-1.0, 1.0]) * rng.choice([0.1, 0.5, 2.0])
            answer = check_load(write(folder, seed, data[:m.start()] + f"{value:g}".encode() + data[m.end():]))
            loaded += isinstance(answer, LoadedMission)
        assert loaded >= 1  # some still load, so the planner was asked
    finally:
        registry.add("planning", "dfs_astar", QuickPlanner)


#: machine-file mistakes the fuzz found that once crashed the machine model or the planner (which trust the
#: machine file's geometry): each is now refused by the machine file's schema, with the field it is about
MACHINE_MISTAKES = {
    # plugins/planning/arm.py's ArmModel concatenated each link's body boxes, and the stick had none left
    "stick without a body box": ("  - {name: stick, link: stick, start: [6.11, 5.50], end: [8.20, 1.91], thickness: "
                                 "0.70, width: 0.60, offset: 0.10}\n", "", "no body on the stick"),
    # model/cylinders.py: the pin triangle's lengths squared overflowed a Python float (OverflowError)
    "pin at 1e308": ("boom_cylinder_rod:    [2.182, 4.755]", "boom_cylinder_rod:    [1e308, 4.755]",
                     "boom_cylinder_rod"),
    # model/reach.sample_outline: a body box 1e14 m long sampled every few cm (MemoryError)
    "body box 1e14 m long": ("{name: boom_cylinders, link: boom, start: [1.40,",
                             "{name: boom_cylinders, link: boom, start: [123456789012345.0,", "start"),
}


@pytest.mark.parametrize("case", sorted(MACHINE_MISTAKES))
def test_machine_geometry_mistakes_are_refused_where_they_are(registry: Registry, folder: Path, case: str) -> None:
    """Found by editing quick.yaml with the machine inline (the same holds for a machine file)."""
    old, new, field = MACHINE_MISTAKES[case]
    machine = (MISSIONS / "machines" / "hx300.yaml").read_text()
    assert old in machine
    inline = "".join(f"  {line}\n" if line.strip() else "\n" for line in machine.replace(old, new).splitlines())
    text = (MISSIONS / "quick.yaml").read_text().replace("machine: hx300\n", "machine:\n" + inline)
    registry.add("planning", "dfs_astar", ExcavationPlanner)  # the planner's arm model is where two of them crashed
    try:
        answer = check_load(write(folder, "quick.yaml", text.encode()))
    finally:
        registry.add("planning", "dfs_astar", QuickPlanner)
    assert isinstance(answer, ConfigError), case
    assert any(field in str(message) for message in answer.messages), answer.messages


def test_the_machine_inline_still_loads(folder: Path) -> None:
    """The file the cases above start from is a good mission."""
    assert isinstance(check_load(write(folder, "quick.yaml", _quick_with_inline_machine().encode())), LoadedMission)


# ----------------------------------------------------------------------------- known attacks


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """A "billion laughs": each anchor a list of ``width`` aliases to the one before (width**levels values)."""
    lines = ["a0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]" for i in range(1, levels)]
    return "name: bomb\n" + "\n".join(lines) + "\n"


@pytest.mark.parametrize("where", ["top", "tree", "plugin config"])
def test_an_alias_bomb_is_refused_at_once(folder: Path, seeds: dict[str, bytes], where: str) -> None:
    """9**9 values once expanded (387 million): refused while reading, located at the alias that overflows."""
    bomb = alias_bomb()
    if where == "top":
        text = bomb
    else:  # the bomb's anchors in a section whose values are free-form (Any, dict[str, Any])
        body = "".join(f"    {line}\n" for line in bomb.splitlines()[1:])
        quick = seeds["quick.yaml"].decode()
        text = (quick + f"tree:\n  root: Succeed\n  subtrees:\n{body}" if where == "tree" else
                quick.replace("  mapping: kalman_grid\n", f"  mapping:\n    name: kalman_grid\n    config:\n{body}"))
    path = write(folder, "quick.yaml", text.encode())
    start = time.perf_counter()
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    elapsed = time.perf_counter() - start
    assert elapsed < MAX_BOMB_S, f"{elapsed:.2f} s"
    [message] = caught.value.messages
    assert_located(message, path, text.count("\n"))
    assert "alias" in message.message and "expand" in message.message, message
    line = text.splitlines()[message.line - 1]
    assert line[message.column - 1] == "*", (line, message.column)  # at an alias


def test_a_merge_key_bomb_is_refused_at_once(folder: Path) -> None:
    """The same with merge keys (``<<: [*a, *a, ...]``), which the loader expands itself."""
    lines = ["m0: &m0 {k0: 1, k1: 2, k2: 3}"]
    lines += [f"m{i}: &m{i} " + "{" + ", ".join(f"x{j}: *m{i - 1}" for j in range(9)) + "}" for i in range(1, 9)]
    lines += ["name: {<<: [*m8, *m8]}"]
    path = write(folder, "quick.yaml", ("\n".join(lines) + "\n").encode())
    start = time.perf_counter()
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    assert time.perf_counter() - start < MAX_BOMB_S
    assert all("alias" in m.message for m in caught.value.messages)


def test_a_subtree_bomb_is_refused_at_once(folder: Path, seeds: dict[str, bytes]) -> None:
    """No YAML alias at all: subtrees of nine uses of the one before, 9**7 leaves once the tree is expanded."""
    subtrees = "".join(f"    S{i}:\n      Sequence:\n        children: [" + ", ".join([f"{{Subtree: S{i - 1}}}"] * 9)
                       + "]\n" for i in range(1, 8))
    text = seeds["quick.yaml"].decode() + f"tree:\n  root: {{Subtree: S7}}\n  subtrees:\n    S0: Succeed\n{subtrees}"
    start = time.perf_counter()
    answer = check_load(write(folder, "quick.yaml", text.encode()))
    assert time.perf_counter() - start < MAX_BOMB_S
    assert isinstance(answer, ConfigError)
    [message] = answer.messages
    assert "more than 2,000 nodes once its subtrees are expanded" in message.message
    assert message.path[:2] == ("tree", "subtrees") and text.splitlines()[message.line - 1].lstrip().startswith(
        "children: [{Subtree:")


def test_a_file_too_large_to_be_a_mission_is_refused_unread(folder: Path) -> None:
    path = folder / "huge.yaml"
    path.write_bytes(b"name: huge\n" + b"# padding\n" * 120_000)  # 1.2 MB
    start = time.perf_counter()
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    assert time.perf_counter() - start < MAX_BOMB_S
    assert [str(m) for m in caught.value.messages] == [
        f"{path}:1:1: (top level): the file is larger than 1 MiB, the most earthcut reads as YAML (is it a mission?)"]


def test_real_use_of_anchors_and_aliases_still_loads(folder: Path, seeds: dict[str, bytes]) -> None:
    """Anchors as people use them: a base location merged into the next one and overridden."""
    quick = seeds["quick.yaml"].replace(b"base_locations:\n  - {x: 0.0, y: 0.0}\n",
                                        b"base_locations:\n  - &start {x: 0.0, y: 0.0}\n  - {<<: *start, y: 0.6}\n")
    mission = check_load(write(folder, "quick.yaml", quick))
    assert isinstance(mission, LoadedMission), mission
    assert [(b.x, b.y) for b in mission.spec.base_locations] == [(0.0, 0.0), (0.0, 0.6)]


#: inputs that crashed or hung the loader before issue 16 (by name): the text, and what the message must mention
ATTACKS = {
    "recursive list": ("a: &a [*a]\n", "recursive"),
    "recursive mapping": ("a: &a {b: *a}\n", "recursive"),
    "recursive merge": ("a: &a {<<: *a}\n", "recursive"),
    "aliases nested deep": ("a0: &a0 [x]\n" + "".join(f"a{i}: &a{i} [*a{i - 1}]\n" for i in range(1, 200)),
                            "nested more than"),
    "5000 brackets": ("name: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than"),
    "3000 mappings": ("name: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n", "nested more than"),
    "U+0001": ("name: x\nsite: \x01\n", "U+0001"),
    "NUL": ("name: x\x00\n", "U+0000"),
    "escape sequence": ("name: x\n\x1b[31m: red\n", "U+001B"),
    "DEL": ("name: x\nsite: \x7f\n", "U+007F"),
    "!!timestamp x": ("name: !!timestamp x\n", "timestamp"),
    "month 13": ("name: 2001-13-45\n", "month must be in 1..12"),
    "!!bool maybe": ("name: !!bool maybe\n", "bool"),
    "!!int x": ("name: !!int x\n", "int"),
    "empty !!int": ("name: !!int \n", "int"),  # PyYAML raised IndexError: an internal error before
    "5000 digits": ("name: " + "9" * 5000 + "\n", "more than 4300 digits"),
    "unknown tag": ("name: !foo x\n", "!foo"),
    "merge tag as a value": ("name: !!merge x\n", "merge"),
    "set as a key": ("? !!set {a, b}\n: 1\n", "keys must be scalars"),
    "undefined alias": ("name: *nowhere\n", "undefined alias"),
    "machine file name too long": ((MISSIONS / "quick.yaml").read_text().replace("machine: hx300", "machine: "
                                                                                  + "m" * 300), "machine file not found"),
    "height-map name too long": ((MISSIONS / "quick.yaml").read_text().replace(
        "target: {kind: plane, height: 0.0}", "target: {kind: heightmap, file: " + "h" * 300 + ".npy, origin: [0, 0], "
                                              "cell: 0.5}"), "height-map file not found"),
}


@pytest.mark.parametrize("name", sorted(ATTACKS))
def test_known_attacks_are_located(folder: Path, name: str) -> None:
    text, fragment = ATTACKS[name]
    answer = check_load(write(folder, "quick.yaml", text.encode()))
    assert isinstance(answer, ConfigError)
    assert any(fragment in str(m) for m in answer.messages), answer


@pytest.mark.parametrize("text", ["", "\n", "   \n\n", "# only a comment\n# and another\n", "---\n", "\ufeff\n"])
def test_an_empty_file_gets_one_message(folder: Path, text: str) -> None:
    path = write(folder, "quick.yaml", text.encode())
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    assert [str(m) for m in caught.value.messages] == [f"{path}:1:1: (top level): the file is empty"]


def test_a_control_character_is_located_where_it_stands(folder: Path) -> None:
    text = "name: quick\nsite:\n  area: {x: [-6, 12], y: [-7,\x0c 7]}\n"
    path = write(folder, "quick.yaml", text.encode())
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    [message] = caught.value.messages
    assert (message.line, message.column) == (3, 30)
    assert "U+000C" in message.message and "not allowed" in message.message


def test_the_command_line_answers_broken_files_with_exit_2_and_no_traceback(folder: Path, seeds: dict[str, bytes],
                                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """`earthcut validate FILE` on an alias bomb, a control character and a truncated mission, in-process."""
    quick = seeds["quick.yaml"]
    broken = {"bomb.yaml": alias_bomb().encode(), "control.yaml": quick.replace(b"name: quick", b"name: q\x01"),
              "cut.yaml": quick[:len(quick) // 2], "bytes.yaml": quick.replace(b"quick", b"\xff\xfe", 1)}
    for name, data in broken.items():
        path = folder / name
        path.write_bytes(data)
        start = time.perf_counter()
        rc = main(["validate", str(path)])
        elapsed = time.perf_counter() - start
        out, err = capsys.readouterr()
        assert rc == 2, (name, out, err)
        assert elapsed < MAX_LOAD_S, (name, elapsed)
        assert "Traceback" not in out + err and "internal error" not in err, err
        assert err.strip() and all(LOCATED.match(line) and line.startswith(f"{path}:") for line in err.splitlines()), err
    rc = main(["validate", str(folder / "quick.yaml"), str(folder / "bomb.yaml")])
    out, err = capsys.readouterr()
    assert rc == 2 and f"{folder / 'bomb.yaml'}:" in err and "Traceback" not in out + err
    # a base location at 1e300 m: distances overflow to inf, which the checks report without numpy's warnings
    far = folder / "far.yaml"
    far.write_bytes(quick.replace(b"  - {x: 0.0, y: 0.0}\n", b"  - {x: 0.0, y: 0.0}\n  - {x: 1e300, y: 0.0}\n"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning would be a line of stderr that is not a located message
        rc = main(["validate", str(far)])
    out, err = capsys.readouterr()
    assert rc == 2 and "base location (1e+300, 0) lies outside the site area" in err, err
    assert all(LOCATED.match(line) for line in err.splitlines()), err


def test_the_fuzz_covered_thousands_of_files() -> None:
    """After the fuzz tests above (when all of them ran here): thousands of files, most refused, some loading."""
    fuzz = {"single", "edits", "text", "graft", "whole"}
    if Outcomes.tests != fuzz:
        pytest.skip(f"only {sorted(Outcomes.tests)} of the fuzz tests ran in this process")
    total = Outcomes.ok + Outcomes.refused
    print(f"\nmission fuzz: {total} files, {Outcomes.refused} refused, {Outcomes.ok} loaded")
    assert total >= 2000
    assert Outcomes.refused >= total // 2 and Outcomes.ok >= 100
