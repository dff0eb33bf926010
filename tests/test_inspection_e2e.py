"""End to end: the inspection in the slope45 layout, in simulation with the real plugins (slow).

missions/slope45.yaml with the face already cut (the initial ground is the target plus
2 cm of bumps), so the tree goes straight to inspecting at each base location: the
outer two have no share of the ROI (the middle base location's swing reaches all of
it) and skip, the middle one sweeps 60 deg at a boom angle of 35 deg and reconstructs
the whole 45 deg face. Judged on the simulator's true terrain.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from earthcut.executive.run import run_mission

MISSIONS = Path(__file__).resolve().parents[1] / "missions"

pytestmark = pytest.mark.slow(wall_s=60)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    text = (MISSIONS / "slope45.yaml").read_text()
    for old, new in (("machine: machines/hx300.yaml", f"machine: {MISSIONS}/machines/hx300.yaml"),
                     ("    base: {kind: slope, angle: 40, direction: 0, toe: 4.2, height: 2.4}",
                      "    base: {kind: slope, angle: 45, direction: 0, toe: 5.5, height: 1.5}"),
                     ("    amplitude: 0.05          # m, loose soil and gravel", "    amplitude: 0.02")):
        assert old in text
        text = text.replace(old, new)
    tmp = tmp_path_factory.mktemp("slope45_cut")
    path = tmp / "slope45_cut.yaml"
    path.write_text(text)
    run_mission(path, out=tmp / "run", handle_signals=False, progress_display=False)
    return json.loads((tmp / "run" / "report.json").read_text())


def test_each_base_location_inspects_its_share_and_the_face_is_seen_to_half_a_centimetre(report):
    assert report["status"] == "success", (report["reason"], report["stopped_at"])
    inspections = report["inspection"]["list"]
    assert [(e["base_index"], e["status"]) for e in inspections] == [(0, "success"), (1, "success"),
                                                                    (2, "success")]
    for entry in inspections:  # each lane of the face, from the base location in front of it
        assert entry["pairs"] == 12 and entry["passed"] is True
        truth = entry["against_truth"]
        assert truth["coverage"] >= 0.93 and truth["median_abs_m"] <= 0.005  # measured: 94-97 %, 2.9-3.1 mm
    areas = [entry["area_m2"] for entry in inspections]
    assert sum(areas) == pytest.approx(10.5, abs=0.5)  # together the whole 3.5 m x 3 m ROI
    assert report["inspection"]["passed"] is True
