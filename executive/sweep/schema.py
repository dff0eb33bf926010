"""The sweep file: which missions, which values to vary along which axes, and the runs' limits.

A sweep file is YAML validated like a mission file: pydantic for its shape, then the checks
below, every mistake a located message (``FILE:LINE:COL: field.path: message``). An axis is
named by a dotted path into the mission document (``backend.soil``, ``target.angle``,
``plugins.mpc``, ``plugins.mpc.config.horizon``, ``base_locations.0.x``) or by one of the
run's own settings (:data:`RUN_SETTINGS`: ``seed``, ``wall_limit_s``). Whether a path names a
key the mission has is checked by :mod:`.expand`, on each mission (the loader's schema knows
which optional keys exist).
"""

from __future__ import annotations

import glob
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import pydantic
from pydantic import BaseModel, ConfigDict, Field

from earthcut.model.yamlfile import ConfigError, Located, LocatedData, read_yaml, validate

from .figures import FIGURES

#: axes that set the run rather than its mission: the backend's seed (``earthcut run --seed``) and
#: the run's wall-clock limit (instead of the sweep's ``wall_limit_s``)
RUN_SETTINGS: dict[str, Any] = {
    "seed": pydantic.TypeAdapter(Annotated[int, Field(ge=0, strict=True)]),
    "wall_limit_s": pydantic.TypeAdapter(Annotated[float, Field(gt=0, allow_inf_nan=False)]),
}
_SEGMENT = re.compile(r"^(?:[A-Za-z_][A-Za-z0-9_]*|\d+)$")

AxisValues = Annotated[list[Any], Field(min_length=1)]


class Sweep(BaseModel):
    """A whole sweep file."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)

    name: str | None = Field(None, min_length=1, description="the sweep's name (default: the file's stem)")
    description: str = ""
    missions: list[str] = Field(min_length=1, description="mission files or globs, relative to the sweep file")
    axes: dict[str, AxisValues] = Field(
        default_factory=dict, description="dotted path into the mission (or seed, wall_limit_s) -> values")
    combine: Literal["grid", "list"] = Field(
        "grid", description="grid: every combination of the axes' values; list: the i-th value of each axis together")
    wall_limit_s: float = Field(3600.0, gt=0, description="wall-clock limit of one run [s]; past it the run is "
                                                          "killed and recorded as a timeout")
    max_duration_s: float | None = Field(None, gt=0, description="instead of each mission's executive.max_duration_s "
                                                                 "(machine time) [s]")
    run_log: bool = Field(True, description="write each run's run.mcap (false: earthcut run --no-log)")
    summary_figures: list[Literal[FIGURES]] = Field(  # type: ignore[valid-type]
        default_factory=list, description="report figures summary.md also gives by axis (median and max), "
                                          "beside the final error: e.g. inspection_median_abs_m, max_power_ratio")


@dataclass(frozen=True)
class LoadedSweep:
    """A checked sweep file with its missions found."""

    path: Path
    spec: Sweep
    located: LocatedData
    missions: list[Path]  # resolved, in the order the patterns give them
    labels: dict[Path, str]  # each mission as results name it (see label)

    @property
    def name(self) -> str:
        return self.spec.name or self.path.stem

    def label(self, mission: Path) -> str:
        """How results name a mission: as the sweep file's pattern gave it — relative to the sweep file's
        folder, or absolute."""
        return self.labels.get(Path(mission)) or str(mission)


def axis_parts(axis: str) -> tuple[str | int, ...]:
    """``"base_locations.0.x"`` -> ``("base_locations", 0, "x")``: the data path an axis sets."""
    return tuple(int(part) if part.isdigit() else part for part in axis.split("."))


def canonical(value: Any) -> str:
    """One text per value (for duplicates, run ids and grouping)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def load_sweep(path: str | Path) -> LoadedSweep:
    """Read and check a sweep file; :class:`ConfigError` lists every located mistake."""
    path = Path(path)
    located = read_yaml(path)
    if not isinstance(located.data, dict):
        raise ConfigError([located.locate((), message="a sweep file is a mapping (missions:, axes:, ...)")])
    spec = validate(Sweep, located)
    errors = _check_axes(spec, located)
    labels = _find_missions(spec, located, path.resolve().parent, errors)
    if errors:
        raise ConfigError(sorted(errors, key=lambda m: (m.line, m.column)))
    return LoadedSweep(path, spec, located, list(labels), labels)


def _check_axes(spec: Sweep, located: LocatedData) -> list[Located]:
    errors = []
    for axis, values in spec.axes.items():
        where = ("axes", axis)
        if not all(_SEGMENT.match(part) for part in axis.split(".")):
            errors.append(located.locate(where, key=True, message=(
                f"an axis is a dotted path into the mission (e.g. backend.soil, target.angle, base_locations.0.x) "
                f"or one of {', '.join(RUN_SETTINGS)}; {axis!r} is neither")))
            continue
        if isinstance(axis_parts(axis)[0], int):
            errors.append(located.locate(where, key=True, message="a mission is a mapping: an axis starts with a key"))
            continue
        seen: dict[str, int] = {}
        for index, value in enumerate(values):
            if axis in RUN_SETTINGS:
                try:
                    RUN_SETTINGS[axis].validate_python(value)
                except pydantic.ValidationError as exc:
                    message = exc.errors()[0]["msg"]
                    errors.append(located.locate(where + (index,), message=f"{message} (got {value!r})"))
                    continue
            key = canonical(value)
            if key in seen and spec.combine == "grid":
                errors.append(located.locate(where + (index,), message=(
                    f"{value!r} is given twice (first as value {seen[key]}): the runs would be the same")))
            seen.setdefault(key, index)
    lengths = {axis: len(values) for axis, values in spec.axes.items()}
    if spec.combine == "list" and len(set(lengths.values())) > 1:
        first, count = next(iter(lengths.items()))
        for axis, n in lengths.items():
            if n != count:
                errors.append(located.locate(("axes", axis), key=True, message=(
                    f"combine: list takes the i-th value of every axis together, so the axes have as many values "
                    f"each: {axis} has {n}, {first} has {count}")))
    if spec.combine == "list" and len(set(lengths.values())) == 1:
        combos: dict[str, int] = {}
        for index in range(next(iter(lengths.values()), 0)):
            key = canonical([values[index] for values in spec.axes.values()])
            if key in combos:
                errors.append(located.locate(("axes",), key=True, message=(
                    f"the values at {index} of every axis are those at {combos[key]}: the runs would be the same")))
            combos.setdefault(key, index)
    return errors


def _find_missions(spec: Sweep, located: LocatedData, base: Path, errors: list[Located]) -> dict[Path, str]:
    found: dict[Path, str] = {}
    for index, pattern in enumerate(spec.missions):
        absolute = Path(pattern).is_absolute()
        matches = sorted(Path(p).resolve() for p in glob.glob(pattern if absolute else str(base / pattern),
                                                                recursive=True) if Path(p).is_file())
        if not matches:
            errors.append(located.locate(("missions", index), message=(
                f"no mission file matches {pattern!r}" + ("" if absolute else f" (relative to {base})"))))
        for match in matches:
            if match not in found:
                found[match] = str(match) if absolute else Path(os.path.relpath(match, base)).as_posix()
    return found


__all__ = ["RUN_SETTINGS", "LoadedSweep", "Sweep", "axis_parts", "canonical", "load_sweep"]
