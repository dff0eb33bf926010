"""``earthcut bench mpc`` reports its figures from a closed loop with active constraints."""

from __future__ import annotations

import math

from earthcut import bench

FIGURES = ("mpc.step_median_ms", "mpc.step_p99_steady_ms", "mpc.step_p99_ms", "mpc.iterations_median",
           "mpc.max_violation_ratio", "mpc.baseline_max_violation_ratio", "mpc.cvxpy_step_median_ms",
           "mpc.osqp_speedup")


def test_mpc_bench_figures():
    assert "mpc" in bench.available()
    figures = bench.run("mpc", quick=True)
    assert set(FIGURES) <= set(figures)
    assert all(isinstance(v, float) and math.isfinite(v) for v in figures.values())
    assert figures["mpc.max_violation_ratio"] <= 0.015
    assert figures["mpc.baseline_max_violation_ratio"] > 0.5
    assert figures["mpc.max_flow_ratio"] > 0.99 and figures["mpc.max_power_ratio"] > 0.99  # limits active
    assert figures["mpc.failed_ticks"] == 0.0
    assert 0 < figures["mpc.step_median_ms"] <= figures["mpc.step_p99_ms"]
    assert figures["mpc.iterations_median"] >= 1
    assert figures["mpc.cvxpy_failed_ticks"] == 0.0 and figures["mpc.osqp_speedup"] > 1.0
