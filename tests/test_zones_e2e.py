"""End to end: the shortest benchmark mission with an exclusion zone beside the dump site and an overhead line over
the work completes, and no body of the machine at the sim's *true* pose enters a zone at any control step."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from earthcut.backends.sim.backend import SimBackend
from earthcut.executive.mission import load_mission
from earthcut.executive.run import run_mission
from earthcut.model.zones import intrusions

MISSION = Path(__file__).resolve().parents[1] / "missions" / "benchmarks" / "short" / "level_patch.yaml"

ZONES = """
zones:
  exclusion:
    # a skip beside the dump site, on the far side of its direct swing from the ROI
    - {name: skip, vertices: [[-5.5, -6.8], [-3.0, -6.8], [-3.0, -4.5], [-5.5, -4.5]]}
  overhead_lines:
    # a 132 kV line crossing over the ROI, 17 m up, kept 4 m clear
    - {name: 132 kV line, points: [[6.5, -15.0, 17.0], [6.5, 15.0, 17.0]], clearance: 4.0}
"""

pytestmark = [pytest.mark.slow(wall_s=70)]  # level_patch with zones, its true pose checked at every step


def test_level_patch_with_zones_succeeds_and_never_enters_them(tmp_path, monkeypatch):
    text = MISSION.read_text().replace("$schema=../../../docs", f"$schema={MISSION.parents[3] / 'docs'}")
    path = tmp_path / "level_patch_zones.yaml"
    path.write_text(text + ZONES)
    poses: list[tuple[np.ndarray, object]] = []
    step = SimBackend._step

    def recorded(self):  # the true pose after every control step
        step(self)
        truth = self.true_state()
        poses.append((np.array(truth.q, dtype=float), truth.base))

    monkeypatch.setattr(SimBackend, "_step", recorded)
    out = tmp_path / "run"
    run_mission(path, out=out, seed=0, handle_signals=False, progress_display=False, run_log=False)
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "success", (report["reason"], report["stopped_at"])
    assert len(poses) > 1000
    mission = load_mission(path)
    zones, machine = mission.site_zones(), mission.machine
    entered = []
    by_base: dict[object, list[np.ndarray]] = {}
    for q, base in poses:  # one batch per base pose the run stood at
        by_base.setdefault(base, []).append(q)
    for base, configurations in by_base.items():
        q = np.array(configurations)
        for chunk in range(0, len(q), 500):
            boxes = machine.body_boxes(q[chunk:chunk + 500], base)
            entered += intrusions(zones, boxes, 0.0, step=0.5)  # margin 0: entering the zone itself
    assert not entered, [i.sentence() for i in entered]
