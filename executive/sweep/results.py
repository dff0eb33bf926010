"""A sweep's results from its run folders: ``results.csv``, ``summary.md`` and a plot per axis.

Everything is read back from the folders (``RUN/sweep.json``, the sweep's record of how the run
ended, and ``RUN/report.json``, the run's report; figures by :func:`earthcut.bench.missions.figures_of`),
so results can be made again at any time — ``earthcut sweep --resume`` on a finished sweep does.
Errors are the report's ``final_error`` over the ROI (on the simulator's true terrain), taken from
every run that has one, whatever its status; the success rate counts ``success`` only.
"""

from __future__ import annotations

import csv
import math
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from earthcut.bench.missions import figures_of

from .expand import Run
from .figures import DISPLAY, FIGURES
from .runner import RECORD_FILE, REPORT_FILE, read_json
from .schema import LoadedSweep, canonical

CSV_FILE, SUMMARY_FILE = "results.csv", "summary.md"
NOT_RUN = "missing"


@dataclass(frozen=True)
class Row:
    """One run's line of results."""

    run: Run
    status: str
    reason: str
    figures: dict[str, float]
    run_wall_s: float  # the whole process, as the sweep measured it [s]
    exit_status: int | None
    folder: str  # relative to the sweep's output folder

    @property
    def error(self) -> float:
        return self.figures["final_mean_abs_m"]


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def row_of(run: Run, folder: Path, out: Path, read: bool = True) -> Row:
    """The results of the run in ``folder`` (a run not run yet: status ``missing``; ``read=False``: a run
    about to run, whatever an earlier attempt left there)."""
    record, report = (read_json(folder / RECORD_FILE), read_json(folder / REPORT_FILE)) if read else (None, None)
    if record is not None:
        status, reason = str(record.get("status")), str(record.get("reason", ""))
    elif report is not None:
        status, reason = str(report.get("status")), str(report.get("reason", ""))
    else:
        status, reason = NOT_RUN, "not run (yet): earthcut sweep --resume runs it"
    figures = figures_of(report) if report is not None else {}
    figures = {name: _float(figures.get(name)) for name in FIGURES}
    try:
        where = folder.resolve().relative_to(out.resolve()).as_posix()
    except ValueError:
        where = str(folder)
    exit_status = (record or {}).get("exit_status")
    return Row(run, status, reason, figures, _float((record or {}).get("wall_s")),
               exit_status if isinstance(exit_status, int) else None, where)


def value_text(value: Any) -> str:
    """An axis's value in a cell or a label: scalars as written, the rest as compact JSON."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return value if isinstance(value, str) else canonical(value)


def _number(value: float) -> str:
    return "" if not math.isfinite(value) else format(value, ".6g")


def columns(sweep: LoadedSweep) -> list[str]:
    axes = [axis for axis in sweep.spec.axes if axis != "seed"]
    return (["run_id", "mission", "seed", *axes, "status", "reason", *FIGURES, "run_wall_s", "exit_status",
             "folder"])


def write_csv(sweep: LoadedSweep, rows: list[Row], path: Path) -> Path:
    """``results.csv``: one row per run, in the sweep's order (not the order they ended in)."""
    axes = [axis for axis in sweep.spec.axes if axis != "seed"]
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(columns(sweep))
        for row in rows:
            writer.writerow([row.run.run_id, row.run.label, row.run.seed,
                             *(value_text(row.run.value(axis)) for axis in axes), row.status, row.reason,
                             *(_number(row.figures[name]) for name in FIGURES), _number(row.run_wall_s),
                             "" if row.exit_status is None else row.exit_status, row.folder])
    tmp.replace(path)
    return path


# ----------------------------------------------------------------------------- summary


def groups(sweep: LoadedSweep) -> list[tuple[str, list[Any]]]:
    """What the summary groups by: each axis with its values in the file's order, and the missions when
    there are several."""
    out = [(axis, list({canonical(v): v for v in values}.values())) for axis, values in sweep.spec.axes.items()]
    if len(sweep.missions) > 1:
        out.insert(0, ("mission", [sweep.label(m) for m in sweep.missions]))
    return out


def _of(row: Row, axis: str) -> Any:
    return row.run.label if axis == "mission" else row.run.value(axis)


def members(rows: list[Row], axis: str, value: Any) -> list[Row]:
    key = canonical(value)
    return [row for row in rows if canonical(_of(row, axis)) == key]


def seed_spread(rows: list[Row], sweep: LoadedSweep) -> float:
    """The spread across seeds: for each configuration (mission and every axis but the seed) the largest
    difference of the final mean error between its seeds; the median over the configurations [m]."""
    others = [axis for axis in sweep.spec.axes if axis != "seed"]
    configurations: dict[str, list[float]] = {}
    for row in rows:
        if math.isfinite(row.error):
            key = canonical([row.run.label, [canonical(row.run.value(a)) for a in others]])
            configurations.setdefault(key, []).append(row.error)
    ranges = [max(e) - min(e) for e in configurations.values() if len(e) > 1]
    return float(np.median(ranges)) if ranges else math.nan


def statistics(rows: list[Row], sweep: LoadedSweep, spread: bool = True) -> dict[str, float]:
    errors = np.array([row.error for row in rows if math.isfinite(row.error)])
    success = sum(row.status == "success" for row in rows)
    return {"runs": len(rows), "success": success, "rate": success / len(rows) if rows else math.nan,
            "with_error": int(errors.size),
            "median": float(np.median(errors)) if errors.size else math.nan,
            "p95": float(np.percentile(errors, 95)) if errors.size else math.nan,
            "spread": seed_spread(rows, sweep) if spread else math.nan}


def _cm(value: float) -> str:
    return "—" if not math.isfinite(value) else f"{value * 100:.1f}"


def _heading(figure: str) -> str:
    shown = DISPLAY[figure]
    return f"{shown.heading}{f' [{shown.unit}]' if shown.unit else ''}: median / max"


def _median_max(rows: list[Row], figure: str) -> str:
    """``median / max`` of a figure over the runs that have it, in its display unit (— where none has it)."""
    values = np.array([row.figures[figure] for row in rows])
    values = values[np.isfinite(values)]
    if not values.size:
        return "—"
    shown = DISPLAY[figure]
    return " / ".join(f"{v * shown.factor:.{shown.digits}f}" for v in (np.median(values), values.max()))


def plot_name(axis: str) -> str:
    return f"error_by_{re.sub(r'[^A-Za-z0-9._-]+', '-', axis)}.png"


def summary_markdown(sweep: LoadedSweep, rows: list[Row], plots: dict[str, str] | None = None) -> str:
    """``summary.md``: the runs' outcomes, then a table per axis (and per mission when there are several)."""
    plots = plots or {}
    counts = Counter(row.status for row in rows)
    outcome = ", ".join(f"{n} {status}" for status, n in counts.most_common())
    axes = " × ".join(sweep.spec.axes) or "no axes"
    seeds = "seed" in sweep.spec.axes and len(sweep.spec.axes["seed"]) > 1
    lines = [f"# Sweep {sweep.name}", ""]
    if sweep.spec.description:
        lines += [sweep.spec.description, ""]
    lines += [f"{len(rows)} runs of {len(sweep.missions)} mission{'s' if len(sweep.missions) != 1 else ''} "
              f"({', '.join(sweep.label(m) for m in sweep.missions)}), axes {axes} "
              f"({sweep.spec.combine}): {outcome}.", "",
              "Final mean error: the mean |error| over the ROI at the end of the run (on the simulator's true "
              "terrain), over the runs that have one whatever their status [cm]; success rate: the share of runs "
              "whose mission succeeded" + ("; seed spread: for each configuration, the largest difference of the "
                                            "final mean error between its seeds, the median over the group's "
                                            "configurations [cm]." if seeds else "."), ""]
    extra = list(sweep.spec.summary_figures)
    if extra:
        lines += ["Also by axis, over the runs that have them: " + "; ".join(
            f"{DISPLAY[f].heading} (`{f}` in results.csv)" for f in extra) + ".", ""]
    for axis, values in groups(sweep):
        spread = seeds and axis != "seed"
        lines += [f"## {axis}", "",
                  f"| {axis} | runs | success | success rate | with an error | final mean error: median | p95 |"
                  + (" seed spread |" if spread else "") + "".join(f" {_heading(f)} |" for f in extra),
                  "|---|---|---|---|---|---|---|" + ("---|" if spread else "") + "---|" * len(extra)]
        for value in values:
            group = members(rows, axis, value)
            s = statistics(group, sweep, spread)
            rate = "—" if not math.isfinite(s["rate"]) else f"{s['rate'] * 100:.0f} %"
            lines.append(f"| `{value_text(value)}` | {s['runs']} | {s['success']} | {rate} | {s['with_error']} | "
                         f"{_cm(s['median'])} | {_cm(s['p95'])} |" + (f" {_cm(s['spread'])} |" if spread else "")
                         + "".join(f" {_median_max(group, f)} |" for f in extra))
        if axis in plots:
            lines += ["", f"![final mean error by {axis}]({plots[axis]})"]
        lines.append("")
    failed = [row for row in rows if row.status != "success"]
    if failed:
        lines += ["## Runs that did not succeed", "", "| run | status | reason |", "|---|---|---|"]
        for row in failed:
            reason = row.reason.replace("|", "\\|").replace("\n", " ")
            lines.append(f"| `{row.run.run_id}` | {row.status} | {reason[:200]} |")
        lines.append("")
    return "\n".join(lines)


def _tick(value: Any, group: list[Row]) -> str:
    without = sum(not math.isfinite(row.error) for row in group)
    runs = f"{len(group)} run{'s' if len(group) != 1 else ''}"
    return f"{value_text(value)[:24]}\n({runs}" + (f", {without} without an error)" if without else ")")


def plot_axis(rows: list[Row], axis: str, values: list[Any], path: Path, title: str) -> Path:
    """The final mean error of every run by the axis's value (a point per run; the line: the median)."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(max(4.5, 1.3 * len(values) + 2), 3.6))
    labelled: set[str] = set()
    for x, value in enumerate(values):
        group = members(rows, axis, value)
        errors = [(row.error * 100, row.status == "success") for row in group if math.isfinite(row.error)]
        offsets = np.linspace(-0.15, 0.15, len(errors)) if len(errors) > 1 else [0.0]
        for (error, ok), dx in zip(errors, offsets):
            label = "success" if ok else "did not succeed"
            ax.plot(x + dx, error, "o", color="tab:green" if ok else "tab:red", alpha=0.8,
                    label=label if label not in labelled else None)
            labelled.add(label)
        if errors:
            median = float(np.median([e for e, _ in errors]))
            ax.plot([x - 0.3, x + 0.3], [median, median], color="black", lw=1.5,
                    label="median" if "median" not in labelled else None)
            labelled.add("median")
    ax.set_xticks(range(len(values)))
    ax.set_xticklabels([_tick(v, members(rows, axis, v)) for v in values], fontsize=8)
    ax.set_xlim(-0.6, len(values) - 0.4)
    ax.set_xlabel(axis)
    ax.set_ylabel("final mean |error| [cm]")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    if labelled:
        ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_results(sweep: LoadedSweep, rows: list[Row], out: Path) -> list[Path]:
    """``results.csv``, a plot per axis (and per mission when there are several) and ``summary.md``."""
    written = [write_csv(sweep, rows, out / CSV_FILE)]
    plots = {}
    for axis, values in groups(sweep):
        name = plot_name(axis)
        written.append(plot_axis(rows, axis, values, out / name, f"{sweep.name}: final mean error by {axis}"))
        plots[axis] = name
    (out / SUMMARY_FILE).write_text(summary_markdown(sweep, rows, plots), encoding="utf-8")
    written.append(out / SUMMARY_FILE)
    return written


__all__ = ["CSV_FILE", "FIGURES", "NOT_RUN", "SUMMARY_FILE", "Row", "columns", "groups", "plot_axis", "row_of",
           "seed_spread", "statistics", "summary_markdown", "value_text", "write_csv", "write_results"]
