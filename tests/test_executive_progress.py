"""The live progress line and the per-cycle and per-inspection lines written without a terminal."""

from __future__ import annotations

import io

from earthcut.behaviours.telemetry import MissionLog
from earthcut.executive.progress import Progress


def test_lines_name_the_cycle_then_the_inspection_and_what_it_found():
    log = MissionLog()
    stream = io.StringIO()
    clock = iter(float(i) for i in range(100))
    progress = Progress(log, lambda: 0.5, stream=stream, live=False, wall_clock=lambda: next(clock))
    cycle = log.begin_cycle("normal_digging", 0.0)
    progress(1, 1.0)
    assert stream.getvalue() == ""  # nothing finished yet
    cycle.status, cycle.message, cycle.expected_volume = "success", "dug", 0.8
    record = log.begin_inspection(10.0)
    assert "inspecting (inspection 1)" in progress.line(11.0)
    progress(2, 11.0)
    assert stream.getvalue().startswith("cycle 1 success: dug | ")
    record.status, record.pairs = "success", 12
    record.stats = {"mean_abs": 0.021, "coverage": 0.97}
    record.timings = {"total_s": 2.4}
    progress(3, 30.0)
    last = stream.getvalue().splitlines()[-1]
    assert last.startswith("inspection 1 success: mean |error| 2.1 cm against the target, coverage 97%, "
                           "12 pairs, 2.4 s of compute | ")
    assert "planned removal 0.80 m^3" in last and "ROI within tolerance 50%" in last
