"""Post-excavation inspection: the paper's Table II on its Fig. 9 scenarios, and the compute per square metre.

Scenes are rendered by the simulator's own camera (:mod:`earthcut.backends.sim.inspection_scene`):
the boom at 20 deg, a 60 deg swing sweep of 12 stereo pairs, pose priors off by the
filtered proprioception's error (0.5 deg swing, 0.1 deg boom, 1 sigma). Every figure is
scored against the scene's true terrain.

* ``inspection.<scenario>.<plugin>.median_abs_m`` (and ``mean_abs_m``, ``std_abs_m``,
  ``coverage``) over the scene's ROI for ``mvs_two_step`` and the two baselines,
  ``single_view`` and ``lidar_only`` (30 boom-LiDAR scans over the same sweep) — the
  table in docs/results.md;
* ``inspection.s_per_m2`` — the whole compute of ``mvs_two_step`` (tracking, two-step BA,
  dense surface, gridding and orthophoto) per square metre reconstructed, on the whole
  area the sweep sees (an annular sector of about 28 m^2; the paper reconstructed 35 m^2
  from its 60 deg sweep in 0.64 s/m^2), median and p99 over repeated runs;
  ``inspection.step1_s``, ``inspection.step2_s``, ``inspection.full_ba_s`` (the full BA on
  the same tracks, the reference the two-step scheme is measured against) and
  ``inspection.median_abs_m`` on the same scene and settings.
"""

from __future__ import annotations

import math
import time

import numpy as np

from earthcut.backends.sim.inspection_scene import FIG9, InspectionScene, render_sweep, sweep_scans
from earthcut.model.machine import load_machine
from earthcut.plugins.inspection.base import InspectionCapture, InspectionPlugin
from earthcut.plugins.inspection.evaluation import truth_stats
from earthcut.plugins.inspection.lidar_only import LidarOnlyInspection
from earthcut.plugins.inspection.mvs_two_step import MultiViewStereo
from earthcut.plugins.inspection.single_view import SingleViewStereo

PLUGINS = ("mvs_two_step", "single_view", "lidar_only")


def sector(r0: float = 4.2, r1: float = 6.9, half_deg: float = 55.0, n: int = 30) -> np.ndarray:
    """The annular sector in front of the machine that a 60 deg sweep at boom 20 deg sees (~28 m^2)."""
    bearing = np.radians(np.linspace(-half_deg, half_deg, n))
    inner = np.column_stack([r0 * np.cos(bearing), r0 * np.sin(bearing)])
    outer = np.column_stack([r1 * np.cos(bearing[::-1]), r1 * np.sin(bearing[::-1])])
    return np.concatenate([inner, outer])


def _plugin(name: str, machine) -> InspectionPlugin:
    cls = {"mvs_two_step": MultiViewStereo, "single_view": SingleViewStereo, "lidar_only": LidarOnlyInspection}[name]
    return cls(machine)


def score(plugin: InspectionPlugin, scene: InspectionScene, capture: InspectionCapture) -> dict[str, float]:
    """One reconstruction of ``capture`` scored against the scene's truth over the capture's ROI."""
    clock = time.perf_counter()
    result = plugin.reconstruct(capture)
    wall = time.perf_counter() - clock
    stats = truth_stats(result, scene.true_heights, capture.roi)
    return {"median_abs_m": stats.median_abs, "mean_abs_m": stats.mean_abs, "std_abs_m": stats.std_abs,
            "coverage": stats.coverage, "area_m2": stats.area_m2, "wall_s": wall, **result.timings}


def table(scenarios: tuple[str, ...] = FIG9, plugins: tuple[str, ...] = PLUGINS, seed: int = 0
          ) -> dict[str, dict[str, dict[str, float]]]:
    """``{scenario: {plugin: figures}}`` — Table II of the paper on the simulator."""
    machine = load_machine()
    out: dict[str, dict[str, dict[str, float]]] = {}
    for scenario in scenarios:
        scene = render_sweep(scenario, pairs=12, seed=seed)
        scans = sweep_scans(scene, 30, seed) if "lidar_only" in plugins else ()
        capture = InspectionCapture(scene.pairs, scene.roi, scans=scans)
        out[scenario] = {name: score(_plugin(name, machine), scene, capture) for name in plugins}
    return out


def markdown(results: dict[str, dict[str, dict[str, float]]]) -> str:
    """The table as markdown: median / mean / std of |error| in mm per scenario and method."""
    plugins = list(next(iter(results.values())))
    lines = ["| scenario | " + " | ".join(f"{p} median / mean / std [mm]" for p in plugins) + " |",
             "|---|" + "---|" * len(plugins)]
    for scenario, row in results.items():
        cells = [f"{row[p]['median_abs_m'] * 1e3:.1f} / {row[p]['mean_abs_m'] * 1e3:.1f} / "
                 f"{row[p]['std_abs_m'] * 1e3:.1f}" for p in plugins]
        lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run(quick: bool = False) -> dict[str, float]:
    figures: dict[str, float] = {}
    scenarios = ("smooth_slope",) if quick else FIG9
    for scenario, row in table(scenarios).items():
        for plugin, values in row.items():
            for key in ("median_abs_m", "mean_abs_m", "std_abs_m", "coverage"):
                figures[f"inspection.{scenario}.{plugin}.{key}"] = float(values[key])

    # compute per square metre: the whole area the sweep sees, repeated runs of the same capture
    machine = load_machine()
    scene = render_sweep("smooth_slope", pairs=12, seed=1)
    capture = InspectionCapture(scene.pairs, sector())
    repeats = 2 if quick else 5
    runs = [score(MultiViewStereo(machine), scene, capture) for _ in range(repeats)]
    per_m2 = [r["total_s"] / r["area_m2"] for r in runs]
    figures["inspection.s_per_m2"] = float(np.median(per_m2))
    figures["inspection.s_per_m2_p99"] = float(np.percentile(per_m2, 99))
    figures["inspection.area_m2"] = float(runs[0]["area_m2"])
    for key in ("tracking_s", "step1_s", "step2_s", "dense_s", "gridding_s", "total_s"):
        figures[f"inspection.{key}"] = float(np.median([r[key] for r in runs]))
    figures["inspection.median_abs_m"] = float(np.median([r["median_abs_m"] for r in runs]))
    full = MultiViewStereo(machine, MultiViewStereo.Config(adjustment="full"))
    full_runs = [score(full, scene, capture) for _ in range(max(1, repeats // 2))]
    figures["inspection.full_ba_s"] = float(np.median([r["full_ba_s"] for r in full_runs]))
    figures["inspection.full_median_abs_m"] = float(np.median([r["median_abs_m"] for r in full_runs]))
    figures["inspection.paper_s_per_m2"] = 0.64  # the paper's two-step figure, for the ratio
    figures["inspection.swing_range_deg"] = math.degrees(scene.swing_range)
    return figures


if __name__ == "__main__":  # python -m earthcut.bench.inspection: the Table II markdown for docs/results.md
    print(markdown(table()))
