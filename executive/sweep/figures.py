"""The figures a sweep reads from each run's report, and how summary.md shows them.

Each is a number :func:`earthcut.bench.missions.figures_of` takes from ``report.json`` (in SI
units or a ratio); results.csv has them all, and a sweep file's ``summary_figures`` names the
ones its summary also gives by axis (a benchmark's own figures: the inspection's error for a
comparison of inspection plugins, the limit ratios for the MPC's ablation).
"""

from __future__ import annotations

from typing import NamedTuple

#: report figures in results.csv, in this order (see earthcut.bench.missions for each one's meaning)
FIGURES = ("final_mean_abs_m", "final_p95_abs_m", "final_max_abs_m", "final_within", "inspection_median_abs_m",
           "inspections", "inspections_passed", "cycles", "cycles_normal", "cycles_grading", "machine_time_s",
           "wall_time_s", "max_power_ratio", "max_flow_ratio", "goal_met")


class Display(NamedTuple):
    """A figure in a summary table: its heading, unit, and the factor from the report's value to that unit."""

    heading: str
    unit: str
    factor: float
    digits: int


DISPLAY: dict[str, Display] = {
    "final_mean_abs_m": Display("final mean error", "cm", 100.0, 1),
    "final_p95_abs_m": Display("final p95 error", "cm", 100.0, 1),
    "final_max_abs_m": Display("final max error", "cm", 100.0, 1),
    "final_within": Display("within tolerance", "%", 100.0, 1),
    "inspection_median_abs_m": Display("inspection median error", "mm", 1000.0, 1),
    "inspections": Display("inspections", "", 1.0, 0),
    "inspections_passed": Display("inspections passed", "", 1.0, 0),
    "cycles": Display("cycles", "", 1.0, 0),
    "cycles_normal": Display("normal digging cycles", "", 1.0, 0),
    "cycles_grading": Display("tip grading cycles", "", 1.0, 0),
    "machine_time_s": Display("machine time", "s", 1.0, 0),
    "wall_time_s": Display("wall time", "s", 1.0, 0),
    "max_power_ratio": Display("peak power / limit", "", 1.0, 3),
    "max_flow_ratio": Display("peak flow / limit", "", 1.0, 3),
    "goal_met": Display("slope goal met", "", 1.0, 0),
}

__all__ = ["DISPLAY", "FIGURES", "Display"]
