"""The single-view stereo baseline (the paper's Table II, middle rows).

One stereo pair — the one whose view holds most of the ROI, the nearest to the
middle of the sweep among equals — matched densely (:mod:`.dense`) from its
*kinematic* pose prior and gridded (:mod:`.gridding`). No pose refinement: the
prior's error (half a degree of swing, a tenth of a degree of boom) goes straight
into the surface, which is what the multi-view method with bundle adjustment is
measured against. On the simulated Fig. 9 sweeps (12 pairs over 60 deg): median
|error| 1.3 cm (smooth slope) and 1.7 cm (crater), 96 % of the ROI seen, 0.25 s;
the same dense matching from the true poses of four pairs gives 1.0-1.1 mm.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from earthcut.model.grid import HeightMap
from earthcut.model.messages import StereoPair

from .base import InspectionCapture, InspectionPlugin, Reconstruction, roi_grid
from .config import SingleViewConfig  # re-exported: the settings live apart (config.py)
from .dense import dense_points
from .gridding import cell_stats, reconstruction
from .plots import fill_orthophoto
from .views import choose_views, roi_samples, visibility

FloatArray = NDArray[np.float64]

def choose_pair(pairs: Sequence[StereoPair], roi: FloatArray, prior: HeightMap | None = None) -> int:
    """Index of the pair seeing most of the ROI (at the prior's heights, else level ground at 0), middle first."""
    visible = visibility(pairs, [p.pose_prior for p in pairs], roi_samples(roi, prior))
    return choose_views(visible, 1, depth=1)[0]


class SingleViewStereo(InspectionPlugin):
    """Dense stereo of one pair from its kinematic pose, gridded: the single-view baseline."""

    name = "single_view"
    Config = SingleViewConfig

    def reconstruct(self, capture: InspectionCapture) -> Reconstruction:
        if not capture.pairs:
            raise ValueError("the single-view inspection needs a stereo pair; the capture has none")
        c: SingleViewConfig = self.config  # type: ignore[assignment]
        start = time.perf_counter()
        index = choose_pair(capture.pairs, capture.roi, capture.prior)
        chosen = time.perf_counter()
        pair = capture.pairs[index]
        cloud = dense_points(pair, pair.pose_prior, capture.prior, c.dense)
        matched = time.perf_counter()
        stats = cell_stats(cloud.points, roi_grid(capture.roi, c.cell, c.margin), c.gridding)
        gridded = time.perf_counter()
        timings = {"choose_s": chosen - start, **cloud.timings, "grid_s": gridded - matched,
                   "total_s": gridded - start}
        info = {"pair": float(index), "valid_fraction": cloud.valid_fraction}
        result = reconstruction(stats, [p.pose_prior for p in capture.pairs], timings, info)
        return fill_orthophoto(result, [pair])


__all__ = ["SingleViewConfig", "SingleViewStereo", "choose_pair"]
