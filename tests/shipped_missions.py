"""The mission files earthcut ships, for the tests that check every one of them.

Everything under missions/ that is a mission: not the machine files, not the sweep files
(missions/sweeps/, and the benchmark sweeps in missions/benchmarks/ itself; the missions in
its subfolders, such as missions/benchmarks/short/, are missions), not the calibration files
(missions/calibration/calibration_files/).
"""

from __future__ import annotations

from pathlib import Path

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
NOT_MISSIONS = {"machines", "sweeps", "benchmarks", "calibration_files"}  # folders whose own files are not missions


def shipped_missions() -> list[Path]:
    return sorted(p for p in MISSIONS.rglob("*.yaml") if "machines" not in p.parts and p.parent.name not in NOT_MISSIONS)
