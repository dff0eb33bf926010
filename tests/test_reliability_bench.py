"""``earthcut bench reliability``: its cheap parts give sane figures (the checkpoint part runs a mission: bench only)."""

from __future__ import annotations

import math

from earthcut import bench
from earthcut.bench import reliability


def test_the_bench_is_listed_and_runs_by_default():
    assert "reliability" in bench.available() and "reliability" in bench.by_default()


def test_snapshot_step_and_monitor_figures():
    figures = reliability.sim_figures(repeats=2)
    assert all(math.isfinite(v) and v > 0.0 for v in figures.values()), figures
    assert figures["reliability.sim_snapshot_mb"] > 1.0  # the terrain and the machine, not an empty pickle
    assert 0.0 < figures["reliability.monitor_share"] < 1.0  # a part of each control step, never all of it


def test_the_stall_watch_figures_come_from_a_cut_that_stalls():
    figures = reliability.stall_watch_figures(ticks=100)
    # relief from tick 50 with the edge still: a stall once it has held 1.0 s (10 ticks), on every tick after
    assert figures["reliability.stall_watch_stalled_ticks"] == 40.0
    assert 0.0 < figures["reliability.stall_watch_median_us"] <= figures["reliability.stall_watch_p99_us"]
