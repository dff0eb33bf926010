"""End to end: each rehearsable fault on the quick mission (its ``backend:`` section's ``faults:``) ends the run
safely — the machine stopped by the backend that found the fault in its data, the spools centred within 100 ms
of it, the fault's code and reason in report.json, the run folder complete, exit status 1, no traceback.

One ``earthcut run`` per fault, in a process of its own as a user would start it, cut short by the mission's
``max_duration_s``. The faults hit during the first cycle's cut (19.2-23.1 s of machine time on the quick
mission with seed 0); the crawler's needs a drive, so its mission adds a second base location and a tree that
drives to each in turn. The stretch before each fault is the healthy negative control: no monitor fault there.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from earthcut.backends.sim.monitor import (FAULT_ANGLE_FROZEN, FAULT_CRAWLER_STUCK, FAULT_LIDAR_STALE,
                                           FAULT_PRESSURE_LOST, FAULT_VALVE_NO_RESPONSE, FAULT_VALVE_RUNAWAY)

pytestmark = pytest.mark.slow(wall_s=60)

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
AT = 20.0  # s: the bucket is in the ground, cutting
MONITOR_CODES = {110, 111, 120, 121, 130, 310, 311, 320}
#: fault, the codes that may report it, its source, the latest it may be found [s after it began]
CASES: dict[str, tuple[dict[str, Any], set[int], str | None, float]] = {
    "lidar_dropout": ({"kind": "lidar_dropout", "sensor": "boom_lidar", "at_s": AT, "duration_s": 10.0},
                      {FAULT_LIDAR_STALE}, "boom_lidar", 0.31),
    "encoder_freeze": ({"kind": "encoder_freeze", "at_s": AT}, {FAULT_ANGLE_FROZEN}, None, 0.5),
    "pressure_dead": ({"kind": "pressure_dead", "actuator": "boom", "at_s": AT}, {FAULT_PRESSURE_LOST},
                      "boom_pressure", 0.03),
    "valve_stuck": ({"kind": "valve_stuck", "actuator": "stick", "at_s": AT},
                    {FAULT_VALVE_RUNAWAY, FAULT_VALVE_NO_RESPONSE}, "stick_valve", 3.0),
    "crawler_stuck": ({"kind": "crawler_stuck", "at_s": 0.0}, {FAULT_CRAWLER_STUCK}, "crawler", 4.0),
}


def _mission(tmp: Path, name: str) -> Path:
    fault, *_ = CASES[name]
    mission = yaml.safe_load((MISSIONS / "quick.yaml").read_text())
    mission["backend"] = {"kind": "sim", "faults": [fault]}
    mission["executive"]["max_duration_s"] = AT + 6.0  # never a hang past the mission's limits
    if name == "crawler_stuck":
        mission["base_locations"] = [{"x": 0.0, "y": 0.0}, {"x": -2.0, "y": 0.0}]
        mission["executive"]["max_duration_s"] = 10.0
        mission["tree"] = {"root": {"Parallel": {
            "name": "Mission", "policy": "success_on_selected", "synchronise": False, "selected": ["Drive"],
            "children": ["EstimateState", "UpdateLandscape", {"ForEach": {
                "name": "Drive", "source": "/mission/base_locations", "target": "/mission/base_location",
                "child": "MoveBase"}}]}}}
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """``earthcut run`` of each fault's mission, once per module: (exit status, stderr, report, run folder)."""
    tmp = tmp_path_factory.mktemp("fault_missions")
    done: dict[str, tuple[int, str, dict[str, Any], Path]] = {}

    def run(name: str) -> tuple[int, str, dict[str, Any], Path]:
        if name not in done:
            out = tmp / f"{name}-run"
            result = subprocess.run([sys.executable, "-m", "earthcut.executive.cli", "run", str(_mission(tmp, name)),
                                     "--out", str(out)], capture_output=True, text=True, timeout=600)
            report = json.loads((out / "report.json").read_text())
            done[name] = (result.returncode, result.stderr, report, out)
        return done[name]

    return run


@pytest.mark.parametrize("name", list(CASES))
def test_a_rehearsed_fault_stops_the_machine_with_its_code(runs, name):
    fault, codes, source, within = CASES[name]
    rc, stderr, report, out = runs(name)
    assert rc == 1, stderr
    assert "Traceback" not in stderr and "internal error" not in stderr
    assert report["status"] == "stopped", report["reason"]
    found = [f for f in report["faults"] if f["code"] in MONITOR_CODES]
    first = found[0]
    assert first["code"] in codes and (source is None or first["source"] == source), first
    assert first["severity"] == "STOP" and "machine stopped" in first["message"]
    assert report["reason"] == f"backend fault {first['code']} from {first['source']}: {first['message']}"
    # found from the data after the fault began, within its deadline; nothing before it (the healthy stretch)
    assert fault["at_s"] <= first["time"] <= fault["at_s"] + within
    assert all(f["time"] >= fault["at_s"] for f in found)
    # valves neutral within 100 ms of the detection, and the run ended there, not at its time limit
    assert first["neutral_after_ms"] is not None and 0.0 <= first["neutral_after_ms"] <= 100.0
    assert report["machine_time_s"] <= first["time"] + 0.2
    # the run folder is complete
    assert (out / "run.mcap").stat().st_size > 0 and report["files"].get("run_log") == "run.mcap"
    assert report["stopped_at"] is not None
