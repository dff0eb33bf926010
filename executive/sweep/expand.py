"""The runs a sweep names: the axes' values combined, a stable id for each, and its mission document.

Each run's mission is the mission file's YAML with the axes' values set at their dotted paths
(and the sweep's ``max_duration_s``), written to ``RUN/mission.yaml`` — so ``earthcut run
RUN/mission.yaml --seed N`` repeats the run — and validated by the mission loader. The
loader's mistakes about an axis's key or value come back located in the sweep file, at the
axis (a key the mission does not have) or at the value; the rest stay located in the run's
mission file. Relative file references of the mission (``machine``, height-map ``file``\\ s,
``calibration.file``) are made absolute, since the run's mission lives elsewhere.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from earthcut.model.yamlfile import ConfigError, DataPath, Located, format_path

from .schema import RUN_SETTINGS, LoadedSweep, axis_parts, canonical

MISSION_FILE = "mission.yaml"


@dataclass(frozen=True)
class Run:
    """One run of a sweep: a mission file with one value of each axis."""

    run_id: str
    mission: Path  # the mission file the run's mission is made from
    label: str  # how results name that file (relative to the sweep file)
    values: tuple[tuple[str, Any], ...]  # (axis, value), in the sweep file's order
    indices: tuple[int, ...]  # each value's position in its axis's list
    seed: int
    wall_limit_s: float

    def value(self, axis: str) -> Any:
        return dict(self.values)[axis]

    def mission_axes(self) -> list[tuple[str, Any, int]]:
        """(axis, value, index) of the axes that set the mission (not :data:`RUN_SETTINGS`)."""
        return [(a, v, i) for (a, v), i in zip(self.values, self.indices) if a not in RUN_SETTINGS]


class PathProblem(ValueError):
    """An axis's path does not lead anywhere in a mission document."""


def combinations(axes: dict[str, list[Any]], combine: str) -> list[tuple[int, ...]]:
    """Indices into each axis's values, one tuple per run: every combination (grid, the first axis
    slowest) or the i-th of each (list)."""
    if not axes:
        return [()]
    lengths = [len(values) for values in axes.values()]
    if combine == "list":
        return [(i,) * len(lengths) for i in range(lengths[0])]
    return list(itertools.product(*(range(n) for n in lengths)))


def runs(sweep: LoadedSweep) -> list[Run]:
    """Every run of the sweep: each mission with each combination, in that order."""
    spec = sweep.spec
    out = []
    for mission in sweep.missions:
        label = sweep.label(mission)
        for indices in combinations(spec.axes, spec.combine):
            values = tuple((axis, spec.axes[axis][i]) for axis, i in zip(spec.axes, indices))
            settings = dict(values)
            out.append(Run(run_id(label, values), mission, label, values, indices,
                           int(settings.get("seed", 0)), float(settings.get("wall_limit_s", spec.wall_limit_s))))
    return out


# ----------------------------------------------------------------------------- run ids


def _text(value: Any) -> str:
    return value if isinstance(value, str) else canonical(value)


def _safe(text: str, limit: int) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]+", "-", text).strip(".-")[:limit] or "-"


def _short(axis: str) -> str:
    """An axis's last key (``plugins.mpc.config.horizon`` -> ``horizon``), for ids."""
    keys = [part for part in axis.split(".") if not part.isdigit()]
    return keys[-1] if keys else axis


def run_id(label: str, values: tuple[tuple[str, Any], ...]) -> str:
    """A run's id and folder name: readable (the mission's stem, each axis's last key and value) and
    unique (a hash of the mission's label and every value); the same for the same sweep, always."""
    readable = [_safe(Path(label).stem, 40)] + [f"{_safe(_short(a), 24)}={_safe(_text(v), 24)}" for a, v in values]
    digest = hashlib.sha1(canonical([label, [[a, v] for a, v in values]]).encode()).hexdigest()[:8]
    return "__".join(readable)[:160] + "__" + digest


# ----------------------------------------------------------------------------- mission documents


def set_at(document: dict[str, Any], parts: DataPath, value: Any) -> None:
    """Set ``value`` at ``parts`` of a mission document, making the mappings on the way that are not
    there (a plugin given by name becomes ``{name: ...}`` to take a ``config``)."""
    node: Any = document
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = format_path(parts[:depth]) or "the mission"
        if isinstance(node, dict):
            if isinstance(part, int):
                raise PathProblem(f"{here} is a mapping (keys {', '.join(map(str, node)) or 'none'}), not a list: "
                                  f"it has no item {part}")
            if last:
                node[part] = value
                return
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif isinstance(child, str) and tuple(parts[:depth + 1])[:1] == ("plugins",) and depth == 1:
                child = node[part] = {"name": child}
            node = child
        elif isinstance(node, list):
            if not isinstance(part, int) or not 0 <= part < len(node):
                raise PathProblem(f"{here} is a list of {len(node)} item{'s' if len(node) != 1 else ''}: {part!r} "
                                  f"is not one of its indices (0 to {len(node) - 1})")
            if last:
                node[part] = value
                return
            node = node[part]
        else:
            raise PathProblem(f"{here} is {node!r}, not a section: it has no key {part!r}")


def _absolute(value: Any, base: Path) -> Any:
    return value if not isinstance(value, str) or Path(value).is_absolute() else str((base / value).resolve())


def _terrain_files(terrain: Any, base: Path) -> None:
    if not isinstance(terrain, dict):
        return
    if terrain.get("kind") == "heightmap" and "file" in terrain:
        terrain["file"] = _absolute(terrain["file"], base)
    _terrain_files(terrain.get("base"), base)


def absolute_files(document: dict[str, Any], base: Path) -> None:
    """The mission's relative file references made absolute (``base``: the mission file's folder)."""
    from earthcut.executive.mission.loader import builtin_machines  # noqa: PLC0415

    machine = document.get("machine")
    if isinstance(machine, str) and machine not in builtin_machines():
        document["machine"] = _absolute(machine, base)
    site = document.get("site")
    if isinstance(site, dict):
        _terrain_files(site.get("ground"), base)
    _terrain_files(document.get("target"), base)
    calibration = document.get("calibration")
    if isinstance(calibration, dict) and calibration.get("file") is not None:
        calibration["file"] = _absolute(calibration["file"], base)


def inline_machine(document: dict[str, Any], base: Path) -> None:
    """A machine named by file or built-in name replaced by that file's document, inline in the mission (which
    the mission schema takes), so that an axis can set a value inside it (``machine.hydraulics.pump_flow_lpm``)."""
    from earthcut.executive.mission.loader import builtin_machines  # noqa: PLC0415

    machine = document.get("machine", "hx300")
    if not isinstance(machine, str):
        return
    builtin = builtin_machines()
    path = builtin[machine] if machine in builtin else Path(_absolute(machine, base))
    try:
        inline = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise PathProblem(f"machine {machine!r} could not be read to set a value in it: {exc}") from None
    if not isinstance(inline, dict):
        raise PathProblem(f"machine file {path} is not a mapping: no value can be set in it")
    document["machine"] = inline


def mission_document(base: dict[str, Any], run: Run, sweep: LoadedSweep) -> dict[str, Any]:
    """The run's mission: ``base`` (the mission file's data) with the run's values set; :class:`PathProblem`
    where an axis's path leads nowhere (its argument: a list of (axis, what is wrong))."""
    document = copy.deepcopy(base)
    into_machine = [axis for axis, _, _ in run.mission_axes() if axis_parts(axis)[0] == "machine" and "." in axis]
    if into_machine:
        try:
            inline_machine(document, run.mission.parent)
        except PathProblem as exc:
            raise PathProblem([(axis, str(exc)) for axis in into_machine]) from None
    if sweep.spec.max_duration_s is not None:
        set_at(document, ("executive", "max_duration_s"), sweep.spec.max_duration_s)
    problems = []
    for axis, value, _ in sorted(run.mission_axes(), key=lambda entry: len(axis_parts(entry[0]))):
        try:
            set_at(document, axis_parts(axis), copy.deepcopy(value))
        except PathProblem as exc:
            problems.append((axis, str(exc)))
    if problems:
        raise PathProblem(problems)
    absolute_files(document, run.mission.parent)
    return document


def mission_text(run: Run, document: dict[str, Any], sweep_name: str) -> str:
    """``RUN/mission.yaml``: a header saying where it comes from and how to repeat it, then the document."""
    values = ", ".join(f"{axis}={_text(value)}" for axis, value in run.values).replace("\n", " ") or "no axes"
    header = (f"# Run {run.run_id} of the sweep {sweep_name}: {run.label} with {values}.\n"
              f"# Repeat it: earthcut run RUN/{MISSION_FILE} --out RUN --seed {run.seed} (RUN: this folder).\n")
    return header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None, allow_unicode=True, width=100)


@dataclass(frozen=True)
class Planned:
    """A run with its mission's text, and a key shared by runs whose missions are the same document."""

    run: Run
    text: str
    document_key: str


def plan(sweep: LoadedSweep, sweep_runs: list[Run]) -> list[Planned]:
    """Every run's mission text; :class:`ConfigError` (located at the axis) where a path leads nowhere."""
    bases: dict[Path, dict[str, Any]] = {}
    errors: list[Located] = []
    planned = []
    for run in sweep_runs:
        if run.mission not in bases:
            data = yaml.safe_load(run.mission.read_text(encoding="utf-8"))
            bases[run.mission] = data if isinstance(data, dict) else {}
        try:
            document = mission_document(bases[run.mission], run, sweep)
        except PathProblem as exc:
            for axis, problem in exc.args[0]:
                message = sweep.located.locate(("axes", axis), key=True, message=f"in {run.label}: {problem}")
                if message not in errors:
                    errors.append(message)
            continue
        planned.append(Planned(run, mission_text(run, document, sweep.name), canonical(document)))
    if errors:
        raise ConfigError(sorted(errors, key=lambda m: (m.line, m.column)))
    return planned


# ----------------------------------------------------------------------------- validation


def check_base_missions(sweep: LoadedSweep) -> None:
    """Each mission file as it is, through the mission loader (its mistakes located in it)."""
    from earthcut.executive.mission import load_mission  # noqa: PLC0415

    errors: list[Located] = []
    for mission in sweep.missions:
        try:
            load_mission(mission)
        except ConfigError as exc:
            errors.append(sweep.located.locate(("missions",), message=(
                f"the mission {sweep.label(mission)} has {len(exc.messages)} "
                f"mistake{'s' if len(exc.messages) != 1 else ''} (below)")))
            errors.extend(exc.messages)
    if errors:
        raise ConfigError(errors)


def _load_errors(file: Path) -> list[Located]:
    from earthcut.executive.mission import load_mission  # noqa: PLC0415

    try:
        load_mission(file)
    except ConfigError as exc:
        return list(exc.messages)
    return []


def write_missions(sweep: LoadedSweep, planned: list[Planned], runs_dir: Path) -> None:
    """Write each run's ``mission.yaml`` (where it differs) and validate every distinct mission once;
    :class:`ConfigError` with the mistakes, those about an axis located in the sweep file.

    The loader stops at its first stage with mistakes, so when a run's mission has some, each axis's
    values are tried alone on each mission (:func:`diagnose`) to name every value that is wrong at
    once; only when none is wrong alone are the runs' own mistakes given (a combination's)."""
    errors: list[Located] = []
    checked: set[str] = set()
    for entry in planned:
        file = runs_dir / entry.run.run_id / MISSION_FILE
        file.parent.mkdir(parents=True, exist_ok=True)
        if not file.is_file() or file.read_text(encoding="utf-8") != entry.text:
            file.write_text(entry.text, encoding="utf-8")
        if entry.document_key in checked:
            continue
        checked.add(entry.document_key)
        for message in relocate(_load_errors(file), entry.run, sweep, file):
            if message not in errors:
                errors.append(message)
    if errors:
        raise ConfigError(diagnose(sweep, planned) or _in_order(sweep, errors))


def _in_order(sweep: LoadedSweep, errors: list[Located]) -> list[Located]:
    in_sweep = sorted((m for m in errors if m.file == str(sweep.path)), key=lambda m: (m.line, m.column))
    return in_sweep + [m for m in errors if m.file != str(sweep.path)]


def diagnose(sweep: LoadedSweep, planned: list[Planned]) -> list[Located]:
    """Each value of each axis set alone on each mission and validated: the mistakes it makes, located at
    the value in the sweep file (empty: no value is wrong on its own)."""
    import tempfile  # noqa: PLC0415

    errors: list[Located] = []
    seen: set[str] = set()
    bases: dict[Path, Any] = {}
    with tempfile.TemporaryDirectory(prefix="earthcut-sweep-") as tmp:
        for entry in planned:
            for axis, value, index in entry.run.mission_axes():
                alone = dataclasses.replace(entry.run, values=((axis, value),), indices=(index,))
                key = canonical([str(entry.run.mission), axis, index])
                if key in seen:
                    continue
                seen.add(key)
                if entry.run.mission not in bases:
                    bases[entry.run.mission] = yaml.safe_load(entry.run.mission.read_text(encoding="utf-8")) or {}
                file = Path(tmp) / f"{len(seen)}.yaml"
                document = mission_document(bases[entry.run.mission], alone, sweep)
                file.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
                for message in relocate(_load_errors(file), alone, sweep, file, alone_is_blamed=True):
                    if message.file == str(sweep.path) and message not in errors:
                        errors.append(message)
    return _in_order(sweep, errors)


def _is_prefix(short: DataPath, long: DataPath) -> bool:
    return len(short) <= len(long) and tuple(long[:len(short)]) == tuple(short)


def relocate(messages: list[Located], run: Run, sweep: LoadedSweep, file: Path,
             alone_is_blamed: bool = False) -> list[Located]:
    """The loader's messages about ``file`` (a run's mission): those about an axis's key or value moved to
    the axis in the sweep file; the rest kept, after one sweep-file message saying which run they are of
    (``alone_is_blamed``: a run with one axis set, whose every mistake that value's)."""
    out, rest = [], []
    for message in messages:
        moved = None
        if message.file == str(file):
            for axis, _, index in run.mission_axes():
                parts = axis_parts(axis)
                if message.message.startswith("unknown field") and message.path and _is_prefix(message.path, parts):
                    moved = sweep.located.locate(("axes", axis), key=True, message=(
                        f"{run.label} has no {format_path(message.path)} ({message.message})"))
                elif _is_prefix(parts, message.path):
                    deeper = format_path(message.path[len(parts):]) if len(message.path) > len(parts) else ""
                    moved = sweep.located.locate(("axes", axis, index), message=(
                        f"in {run.label}{': ' + deeper if deeper else ''}: {message.message}"))
                elif alone_is_blamed:
                    moved = sweep.located.locate(("axes", axis, index), message=(
                        f"in {run.label}, {axis}={_text(run.value(axis))} makes a mistake: "
                        f"{format_path(message.path) or '(top level)'}: {message.message}"))
                if moved is not None:
                    break
        if moved is not None:
            out.append(moved)
        else:
            rest.append(message)
    if rest:
        values = ", ".join(f"{axis}={_text(value)}" for axis, value in run.values) or "no axes"
        out.append(sweep.located.locate(("axes",) if run.values else ("missions",), message=(
            f"the run {run.run_id} ({run.label} with {values}) makes a mission with mistakes (below, in {file})")))
        out.extend(rest)
    return out


__all__ = ["MISSION_FILE", "PathProblem", "Planned", "Run", "absolute_files", "check_base_missions", "combinations",
           "mission_document", "mission_text", "plan", "relocate", "run_id", "runs", "set_at", "write_missions"]
