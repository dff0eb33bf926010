"""The paper's Table II on the simulator: multi-view stereo against its two baselines on the Fig. 9 scenarios.

Each scenario is a 60 deg sweep of 12 pairs rendered by the sim's camera from ground of
known heights, with pose priors off by the filtered proprioception's error. Scored on
the true terrain over the scene's ROI: multi-view stereo must reach a median absolute
elevation error of 5 mm and beat single-view stereo and LiDAR only (the paper's ordering).
"""

from __future__ import annotations

import pytest

from earthcut.backends.sim.inspection_scene import FIG9
from earthcut.bench.inspection import table

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def results():
    return table(FIG9)


@pytest.mark.parametrize("scenario", FIG9)
def test_multi_view_stereo_reaches_half_a_centimetre_and_beats_both_baselines(results, scenario):
    row = results[scenario]
    mvs = row["mvs_two_step"]
    assert mvs["median_abs_m"] <= 0.005
    assert mvs["coverage"] >= 0.95
    assert mvs["median_abs_m"] < row["single_view"]["median_abs_m"]
    assert mvs["median_abs_m"] < row["lidar_only"]["median_abs_m"]
    assert mvs["mean_abs_m"] < min(row["single_view"]["mean_abs_m"], row["lidar_only"]["mean_abs_m"])
