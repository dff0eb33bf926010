"""End to end: a person walks onto the site of the two-cycle level_patch mission mid-cycle; ``AreaClear?`` holds the
machine (715 in the report), the person leaves, an operator confirms over the operator station (a RESUME, what
``earthcut resume-run RUN`` sends), and the mission finishes successfully, the interrupted cycle continued."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.obstacles import truth_boxes
from earthcut.executive import run as run_module
from earthcut.executive.operator_station import Kind, OperatorSender, read_run_file
from earthcut.model.zones import box_points

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "missions" / "benchmarks" / "short" / "level_patch.yaml"
#: on the dump's side of the ROI, in the arm's swing to the dump: in from the site's corner, a wait, out again
PERSON = ("{kind: person, start_s: 14, speed_mps: 1.2, leave_s: 32, "
          "path: [[11.5, -6.5], [9.5, -3.5, 6], [11.5, -6.5]]}")

pytestmark = [pytest.mark.slow(wall_s=150)]


def test_a_person_mid_cycle_holds_the_machine_until_clear_and_confirmed(tmp_path, monkeypatch):
    text = MISSION.read_text().replace("$schema=../../../docs", f"$schema={MISSION.parents[3] / 'docs'}")
    text = text.replace("backend: {kind: sim}", f"backend: {{kind: sim, obstacles: [{PERSON}]}}")
    text = text.replace("max_dig_cycles: 8", "max_dig_cycles: 8\n  operator_station: {heartbeat: false}\n"
                                             "  area_watch: true")
    path = tmp_path / "level_patch_person.yaml"
    path.write_text(text)
    out = tmp_path / "run"
    roots = []
    real = run_module._operator_station

    def spy(mission, out_dir, built):
        roots.append(built.root)
        return real(mission, out_dir, built)

    monkeypatch.setattr(run_module, "_operator_station", spy)
    truth: list[tuple[float, np.ndarray, float]] = []  # time, true joint rates, the person's box to the machine's
    step = SimBackend._step

    def recorded(self):
        step(self)
        if self._step_count % 5 == 0:
            gt = self.ground_truth()
            people = truth_boxes(gt.obstacles)
            distance = np.inf
            if people is not None:  # a lower bound: the body boxes' lattice points less its slack, to the box
                points, _, slack = box_points(self.machine.body_boxes(gt.state.q, gt.state.base), 0.5)
                local = (points - people.centres[0]) @ people.rotations[0]
                gap = np.maximum(np.abs(local) - people.half_extents[0], 0.0)
                distance = float(np.linalg.norm(gap, axis=1).min()) - slack
            truth.append((gt.time, np.abs(gt.state.q_rate), distance))

    monkeypatch.setattr(SimBackend, "_step", recorded)
    status: list[int] = []
    thread = threading.Thread(target=lambda: status.append(run_module.run_mission(
        path, out=out, seed=0, handle_signals=False, progress_display=False, run_log=False)), daemon=True)
    thread.start()
    confirmed: list[float] = []  # machine times of the operator's confirmations
    deadline = time.monotonic() + 900
    while thread.is_alive() and time.monotonic() < deadline:
        leaf = next((n for n in roots[0].iterate() if n.name == "AreaClear?"), None) if roots else None
        asked = leaf is not None and "waiting for an operator's confirmation" in (leaf.feedback_message or "")
        # the operator looks before confirming: only once the person has truly left the site
        if asked and truth and not np.isfinite(truth[-1][2]) and (not confirmed or leaf.context.now() > confirmed[-1]):
            sender = OperatorSender(read_run_file(out))
            assert sender.request(Kind.RESUME) is not None
            sender.close()
            confirmed.append(leaf.context.now())
        time.sleep(0.02)
    thread.join(5)
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "success", (report["reason"], report["stopped_at"])
    assert status == [0]
    holds = report["intrusions"]
    print(f"\nholds: {holds}\nconfirmed at {confirmed}; machine time {report['duration']['machine_s']} s, cycles "
          f"{report['cycles']['count']}, final error {report['final_error']}")
    assert len(holds) >= 1, holds
    first = holds[0]
    assert first["code"] == 715 and "unexplained LiDAR points" in first["message"]
    assert 14.0 <= first["start_s"] <= 32.0  # while the person was on the site
    assert all(h["start_s"] < 32.0 for h in holds)  # nothing held the machine once they had gone
    assert all(h["resumed_by"] == "confirmed" for h in holds), holds
    assert holds[-1]["end_s"] >= 32.0 and confirmed and holds[-1]["end_s"] >= confirmed[0] - 0.2
    for hold in holds:  # held where it was: at rest (the sim's true joint rates) from 1 s after each stop to its end
        during = [(t, r) for t, r, _ in truth if hold["start_s"] + 1.0 <= t <= hold["end_s"] - 0.1]
        assert during and max(float(r[0]) for _, r in during) < np.radians(0.5)
        assert max(float(r[1:].max()) for _, r in during) < 0.005
    # the person came no nearer than 1 m to a part of the machine while it was moving
    moving = [d for t, r, d in truth if float(r[0]) > np.radians(0.5) or float(r[1:].max()) > 0.005]
    print(f"nearest while moving {min(moving):.2f} m, at all {min(d for _, _, d in truth):.2f} m")
    assert min(moving) > 1.0
    # the interrupted cycle continued: every cycle succeeded
    statuses = [c["status"] for c in report["cycles"]["list"]]
    assert statuses and all(s == "success" for s in statuses), statuses
