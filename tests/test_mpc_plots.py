"""Fig. 10c: power and flow against their limits, drawn from real closed-loop runs."""

from __future__ import annotations

import matplotlib.image
import numpy as np

from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.baseline import UnconstrainedTracker
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import closed_loop
from earthcut.plugins.mpc.plots import plot_power_flow


def test_power_and_flow_plot_from_runs(machine, tmp_path):
    reference, load = scenarios.dig_cycle(1, hold=0.0), scenarios.digging_load(1)
    ticks = 80  # dig, lift and swing: both limits active
    mpc = closed_loop(OsqpMpc(machine), reference, load, ticks, label="MPC")
    baseline = closed_loop(UnconstrainedTracker(machine), reference, load, ticks, label="baseline")
    # the data the figure shows: the MPC on its limits, the baseline over them
    assert mpc.power_ratio.max() > 0.99 and mpc.flow_ratio.max() > 0.99
    assert mpc.max_violation_ratio <= 0.015  # the pressure rise within a tick (docs/mpc.md)
    assert baseline.power_ratio.max() > 1.5 and baseline.flow_ratio.max() > 1.5
    path = plot_power_flow([mpc, baseline], tmp_path / "fig10c.png")
    assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(path)
    assert image.shape[0] > 300 and image.shape[1] > 500
    assert np.std(image[..., :3]) > 0.05  # something was drawn
    # the MPC's line (blue) and the baseline's (red) are both in the picture
    red = (image[..., 0] > 0.7) & (image[..., 1] < 0.3) & (image[..., 2] < 0.3)
    blue = (image[..., 2] > 0.6) & (image[..., 0] < 0.3)
    assert red.sum() > 100 and blue.sum() > 100
