"""The inspection plugins' settings: the family's, their sections' (features, KLT, tracking, dense stereo,
gridding) and those of ``mvs_two_step``, ``single_view`` and ``lidar_only``.

Apart from the plugins so that checking a mission (``earthcut validate``) loads the settings
alone: this module imports pydantic and nothing of OpenCV, KISS-ICP or scipy. The entry
points in ``earthcut.inspection.config`` name the plugins' classes here; the modules that
use them (``base``, ``features``, ``klt``, ``tracking``, ``dense``, ``gridding`` and the
plugins) re-export them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from earthcut.plugins.base import PluginConfig


class InspectionConfig(PluginConfig):
    """Settings every inspection plugin has."""

    cell: float = Field(0.03, ge=0.01, le=0.2, description="cell of the reconstructed elevation grid [m]")
    margin: float = Field(0.2, ge=0.0, le=2.0, description="reconstruct this far beyond the ROI polygon [m]")


@dataclass(frozen=True)
class FeatureConfig:
    """Settings of :func:`.features.detect`."""

    count: int = 400  # features kept per image
    threshold: int = 50  # FAST intensity threshold (on the sim's soil: 20 -> ~48k corners, 50 -> ~11k)
    min_threshold: int = 12  # halve the threshold down to this while fewer than 4 x count corners are found
    cell: int = 40  # px, side of a bucketing cell (1280 x 720: 32 x 18 cells)
    per_cell: int = 1  # best corners kept per cell before the global ranking
    border: int = 16  # px kept free at the image edge
    void_margin: int = 12  # px kept free around areas (5 x 5 or more) of value 0


@dataclass(frozen=True)
class KltConfig:
    """Settings of :func:`.klt.track`."""

    window: int = 21  # px, odd side of the square patch (at every level)
    levels: int = 3  # pyramid levels used, 1 = full resolution only
    iterations: int = 20  # at most, per level
    epsilon: float = 0.01  # px: converged when the window's corners move less at level 0
    coarse_epsilon: float = 0.1  # level px, the same at the coarser levels (the finer ones refine)
    model: Literal["affine", "translation"] = "affine"
    affine_levels: int = 8  # the finest this many levels fit the affine; coarser ones only shift the initial one
    photometric: bool = True  # fit gain and bias of the target patch to the template
    min_det: float = 0.25  # det(A) outside [min_det, max_det]: the warp degenerated
    max_det: float = 4.0
    min_texture: float = 4.0  # smallest eigenvalue of the template's structure tensor per pixel [grey^2/px^2]
    give_up: int = 4  # iterations into level 0 after which a track above ``give_up_residual`` is dropped
    give_up_residual: float = 0.8  # (normalised residual; unrelated texture is ~1-1.4)
    chunk: int = 1024  # tracks iterated together (sorted by target image: the image stays in cache)


@dataclass(frozen=True)
class TrackingConfig:
    """Settings of :func:`.tracking.track_sweep`; the defaults suit 12-60 pairs of a 60 deg sweep at ~4 m.

    The bulk KLT runs on one pyramid level (21 px window): the pilot's 5-level tracks
    have already taken out the pose priors' error (median ~13 px -> ~0.6 px); the
    predictions of a (keyframe, pair) it could not correct are tracked, forward and
    back, with the pilot's depth instead.
    """

    features: FeatureConfig = FeatureConfig()
    klt: KltConfig = KltConfig(levels=1, iterations=10, epsilon=0.03)  # after the pilot's correction one level does
    keyframe_step: int = 4  # detect in pairs about this many apart (the first and the last among them)
    max_span: int = 4  # track into pairs at most this many away from the keyframe
    margin: float = 4.0  # px: predicted windows must lie this far inside the target image
    stereo_levels: int = 1  # pyramid levels of the left-right tracks in the keyframes (predicted to ~1 px)
    pilot: int = 16  # pilot features per keyframe and pair; 0 disables the correction
    pilot_levels: int = 5  # pyramid levels of the pilot tracks (catch ~50 px: two poses 2 sigma off)
    pilot_threshold: float = 2.0  # px, RANSAC inlier distance of the correction
    fb_threshold: float = 0.5  # px, forward-backward error
    fb_model: Literal["affine", "translation"] = "translation"  # backward tracks (the template is already unwarped)
    fb_window: int = 15  # px, window of the backward tracks (a consistency check: a smaller window will do)
    max_residual: float = 0.5  # KLT RMS residual / template standard deviation (good: ~0.3, unrelated: ~1)
    epipolar_threshold: float = 1.0  # px, RANSAC fundamental matrix inlier distance
    epipolar_min_tracks: int = 15  # fewer tracks between a keyframe and a pair: no epipolar check
    row_threshold: float = 0.5  # px, |v_left - v_right| within a rectified pair
    disparity_threshold: float = 2.0  # px, |disparity - the one the 3D point predicts|
    depth_range: tuple[float, float] = (1.5, 15.0)  # m, searched without a map
    search_level: int = 2  # pyramid level of the disparity search without a map
    search_half: int = 4  # half side of the search patch at that level
    normal_neighbours: int = 12  # stereo points per ground-plane fit
    min_frames: int = 2  # a point must be seen in this many pairs
    image_dtype: Literal["uint16", "float32"] = "uint16"  # of the pyramids: uint16 (grey x 64) halves the memory


class DenseSettings(BaseModel):
    """How one pair is matched (a section of the inspection plugins' configs)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    block: int = Field(5, ge=3, le=11, description="SGBM block size [px], odd")
    margin: float = Field(6.0, ge=1.0, le=64.0, description="search this far beyond the predicted disparities [px]")
    uniqueness: int = Field(5, ge=0, le=50, description="SGBM uniqueness ratio [%]")
    lr_max_diff: int = Field(1, ge=0, le=4, description="SGBM left-right check tolerance [px]")
    refine: bool = Field(True, description="sub-pixel Lucas-Kanade refinement (off: SGBM's own sub-pixel)")
    window: int = Field(11, ge=3, le=31, description="refinement window [px], odd")
    iterations: int = Field(3, ge=1, le=20, description="refinement iterations")
    smooth: float = Field(1.0, ge=0.0, le=3.0, description="Gaussian sigma applied before refining [px]")
    max_shift: float = Field(1.0, gt=0.0, le=4.0, description="refinement may move SGBM's disparity this far [px]")
    min_texture: float = Field(3.0, ge=0.0, description="least grey-level std in the window (flat grey: machine)")
    min_correlation: float = Field(0.8, ge=-1.0, le=1.0, description="least ZNCC of the window after warping")
    stride: int = Field(2, ge=1, le=16, description="triangulate every stride-th pixel in u and v")


class GriddingSettings(BaseModel):
    """How points become cells (a section of the inspection plugins' configs)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    fit: Literal["mean", "plane"] = Field("mean", description="cell height: mean of the carried heights or a plane")
    reject_sigma: float = Field(3.0, gt=0.0, description="drop points this many robust sigmas from the cell median")
    min_spread: float = Field(0.002, gt=0.0, description="floor of the robust sigma and of the cell std [m]")
    min_count: int = Field(3, ge=1, description="fewest kept points for a cell to count")
    correlation: float = Field(4.0, ge=1.0, description="points per independent measurement (variance inflation)")


class MultiViewStereoConfig(InspectionConfig):
    """Settings of the multi-view-stereo inspection."""

    cell: float = Field(0.04, ge=0.01, le=0.2, description="cell of the reconstructed elevation grid [m]")
    adjustment: Literal["two_step", "full"] = Field("two_step", description="two-step BA (the paper's) or full BA")
    sample_points: int = Field(3000, ge=50, description="points in step 1 of the two-step BA")
    huber_px: float = Field(2.0, gt=0, description="robust loss threshold of the BA [px]")
    dense_pairs: int = Field(3, ge=1, description="most stereo pairs matched for the dense surface: those that "
                                                  "together see the ROI dense_depth times over (views.choose_views)")
    dense_depth: int = Field(3, ge=1, description="views of each ROI cell the dense pairs are chosen for")
    tracking: TrackingConfig = Field(
        default_factory=lambda: TrackingConfig(features=FeatureConfig(count=250)),
        description="feature tracking; 250 corners per keyframe: the poses come out as well as with 400 (the "
                    "kinematic priors' common error dominates), in 0.7x the time")
    dense: DenseSettings = Field(default_factory=lambda: DenseSettings(stride=3),
                                 description="dense stereo; every 3rd pixel: ~7 points per 4 cm cell and pair, "
                                             "as accurate as every 2nd at 0.6x the gridding time")
    gridding: GriddingSettings = Field(default_factory=GriddingSettings)


class SingleViewConfig(InspectionConfig):
    """``SingleViewStereo``'s settings."""

    dense: DenseSettings = DenseSettings()
    gridding: GriddingSettings = GriddingSettings()


class LidarOnlyConfig(InspectionConfig):
    """``LidarOnlyInspection``'s settings."""

    cell: float = Field(0.05, ge=0.01, le=0.2, description="cell of the reconstructed grid [m] (sparser than stereo)")
    voxel: float = Field(0.25, gt=0.0, le=2.0, description="KISS-ICP map voxel [m]")
    threshold: float = Field(0.3, gt=0.0, le=5.0, description="KISS-ICP fixed correspondence threshold [m]")
    min_range: float = Field(1.0, ge=0.0, description="drop returns nearer than this [m]")
    max_range: float = Field(30.0, gt=0.0, description="drop returns farther than this [m]")
    body_margin: float = Field(0.2, ge=0.0, description="drop returns this close to the machine's body boxes [m]")
    normal_voxel: float = Field(0.5, gt=0.0, description="voxel of the normals behind the degeneracy test [m]")
    min_eigen_ratio: float = Field(0.02, gt=0.0, lt=1.0,
                                   description="a direction is constrained above this share of the best one")
    max_sigmas: float = Field(5.0, gt=0.0, description="drop ICP corrections beyond this many prior sigmas")
    gridding: GriddingSettings = GriddingSettings(correlation=1.0)


__all__ = ["DenseSettings", "FeatureConfig", "GriddingSettings", "InspectionConfig", "KltConfig", "LidarOnlyConfig",
           "MultiViewStereoConfig", "SingleViewConfig", "TrackingConfig"]
