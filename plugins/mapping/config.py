"""Settings of the ``kalman_grid`` landscape estimator (the mission's ``mapping:`` section).

Symbols are those of the paper's section V: ``Q_w`` (random walk), ``Q_u`` (bucket
sweep), ``C`` and ``v`` of the measurement model ``y ~ N(x, (1 + C d^2) v)``.
The robustness settings (air band, gate, change detection, freeze) and the slope
correction are explained in docs/mapping.md, and so is relocalisation after a move
(:class:`RelocalisationConfig`, the nested ``relocalisation:`` section).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from earthcut.plugins.base import PluginConfig

Link = Literal["base", "cabin", "boom", "stick", "bucket"]


class RelocalisationConfig(PluginConfig):
    """Scan registration after a crawler move (:mod:`.relocalisation`): point selection, the two fitting stages,
    and the checks that make it keep odometry instead of a wrong fit."""

    # -- points
    min_range: float = Field(1.0, ge=0, description="points nearer their sensor are dropped [m]")
    max_range: float = Field(25.0, gt=0, description="points farther from their sensor are dropped [m] (far ground "
                                                     "is sparse and grazing)")
    body_margin: float = Field(0.15, ge=0, description="body boxes are grown by this before rejecting points [m]")
    swing_sigmas: float = Field(3.0, ge=0, description="the crawler's boxes are turned through this many sigma of "
                                                       "the swing encoder's error before rejecting points; 0: off")
    map_max_std: float = Field(0.05, gt=0, description="map cells with a larger 1-sigma are not used as target [m]")
    min_points: int = Field(1000, ge=10, description="fewer ground points before, after or on the target surface: "
                                                     "keep odometry")

    # -- coarse stage: KISS-ICP point-to-point
    voxel: float = Field(0.75, gt=0, le=5, description="KISS-ICP voxel map's voxel [m]")
    max_points_per_voxel: int = Field(20, ge=1, description="KISS-ICP voxel map: points kept per voxel")
    source_voxel: float = Field(0.4, gt=0, description="the after-points are downsampled to this for KISS-ICP [m]")
    max_correspondence: float = Field(1.5, gt=0, description="KISS-ICP's max correspondence distance [m]; about the "
                                                             "largest odometry error expected")
    kernel: float = Field(0.5, gt=0, description="KISS-ICP's Geman-McClure kernel scale [m]")
    kiss_iterations: int = Field(30, ge=0, description="KISS-ICP iterations at most (each projected onto x, y, z, "
                                                       "yaw); 0: skip the coarse stage")

    # -- fine stage: point-to-surface Gauss-Newton
    surface_cell: float = Field(0.25, gt=0, le=2, description="cell of the 2.5D target surface the before-points "
                                                              "(and map cells) are rasterised on [m]")
    fine_voxel: float = Field(0.05, gt=0, description="the after-points are downsampled to this for the fine stage [m]")
    fine_iterations: int = Field(30, ge=1, description="Gauss-Newton iterations at most")
    fine_kernel: float = Field(0.1, gt=0, description="Geman-McClure kernel scale of the normal distances [m]")
    fine_max_distance: float = Field(0.5, gt=0, description="points farther than this from the surface are "
                                                            "left out of a step [m]")
    convergence: float = Field(1e-3, gt=0, description="a step smaller than this (m, and m at the lever arm for "
                                                       "yaw) ends a stage")

    # -- checks
    inlier_distance: float = Field(0.1, gt=0, description="a point this close to the surface is an inlier [m]")
    min_observability: float = Field(
        7e-3, ge=0, description="eigenvalue of the per-point normalised point-to-surface information of x, y and "
                                "yaw (lever arm 1) below which the geometry cannot tell that direction: it is kept "
                                "from odometry and the others fitted (all three below: odometry)")
    max_rms: float = Field(0.035, gt=0, description="inlier rms normal distance above which the fit is refused [m]")
    min_inlier_share: float = Field(0.9, gt=0, le=1, description="share of the after-points on the surface that must "
                                                                 "be inliers")
    max_translation: float = Field(1.0, gt=0, description="a correction moving the crawler farther is implausible [m]")
    max_yaw_deg: float = Field(10.0, gt=0, le=180, description="a correction turning it more is implausible [deg]")
    threads: int = Field(1, ge=0, description="KISS-ICP threads (0: all cores)")

    @model_validator(mode="after")
    def _limits(self) -> "RelocalisationConfig":
        if not self.min_range < self.max_range:
            raise ValueError("min_range must be below max_range")
        if self.inlier_distance > self.fine_max_distance:
            raise ValueError("inlier_distance must not exceed fine_max_distance")
        return self


class KalmanGridConfig(PluginConfig):
    """Grid, filter noises, measurement model and outlier handling of the estimator."""

    # -- grid
    cell: float = Field(0.1, gt=0, le=5, description="cell size [m]")
    x_range: tuple[float, float] = Field((-20.0, 20.0), description="site-frame x extent of the map [m]")
    y_range: tuple[float, float] = Field((-20.0, 20.0), description="site-frame y extent of the map [m]")

    # -- landscape dynamics, eq. (1)
    q_walk: float = Field(1e-4, ge=0, description="Q_w: random-walk variance growth of every cell [m^2/s]")
    q_bucket: float = Field(2.5e-3, gt=0, description="Q_u: variance of a cell set to the bucket edge's height [m^2]")
    sweep_step: float | None = Field(None, gt=0, description="spacing of cutting-edge samples [m]; default half a cell")

    # -- measurement model, eq. (2)
    slope_c: float = Field(
        1000.0, ge=0,
        description="C [1/m^2]: a point at horizontal distance d from the cell centre has variance (1 + C d^2) v; "
                    "about tan^2(max slope) / v (45 deg with 3 cm ranging: 1100)")
    slope_correction: bool = Field(
        True, description="move each point along the map's local gradient to its cell centre before fusing it "
                          "(removes the bias of points falling on one side of a cell on steep faces)")
    max_slope_deg: float = Field(60.0, gt=0, lt=90, description="steepest gradient the slope correction uses [deg]")
    range_variance: float | None = Field(
        None, gt=0, description="v [m^2]; default: each LiDAR's range_noise^2 from the machine file")
    time_window: float = Field(0.1, gt=0, description="intended interval between updates [s] (see due())")

    # -- point rejection
    min_range: float = Field(1.0, ge=0, description="points nearer their sensor are dropped [m]")
    max_range: float = Field(40.0, gt=0, description="points farther from their sensor are dropped [m]")
    z_limits: tuple[float, float] | None = Field(
        None, description="site-frame heights outside which points are dropped [m]")
    body_margin: float = Field(
        0.15, ge=0, description="body boxes are grown by this before rejecting points (ranging noise, model error) [m]")
    swing_noise_deg: float | None = Field(
        None, ge=0, le=20, description="1-sigma error of the measured swing angle the scans' poses carry [deg]; "
                                       "default: the machine file's swing encoder's error, 1 sigma")
    swing_sigmas: float = Field(
        3.0, ge=0, description="the crawler's boxes (which do not swing) are turned through this many sigma of the "
                               "swing error before rejecting the points of sensors that swing; 0: off")
    air_band: float | None = Field(
        0.3, gt=0, description="points more than this above the lowest return of their cell in the window are "
                               "dropped (dust, falling dirt, the arm) [m]; None: off")

    # -- gating and change detection
    gate_sigma: float = Field(3.0, gt=0, description="a point outside this many sigma of the predicted distribution "
                                                     "N(m, P + r) is not fused")
    change_sigma: float = Field(3.0, gt=0, description="a candidate level must differ from the estimate it began from "
                                                       "by this many sigma to replace it; also the sigma of the "
                                                       "chi-square tests that a window and a candidate are one level")
    change_min: float = Field(0.02, ge=0, description="...and by at least this much [m]; a window closer than this to "
                                                      "the estimate clears the cell's candidate")
    change_min_points: int = Field(5, ge=1, description="points a candidate needs in all before it replaces a cell")
    change_confirm: int = Field(2, ge=1, description="consecutive consistent windows a candidate needs")
    freeze_links: tuple[Link, ...] = Field(
        ("bucket",), description="no changes are accepted under these links' boxes (falling dirt, dust at the bucket)")
    freeze_margin: float = Field(0.3, ge=0, description="grows the frozen footprint of those boxes [m]")

    # -- after a crawler move
    relocalisation: RelocalisationConfig = Field(
        default_factory=RelocalisationConfig, description="scan registration after a crawler move (relocalise())")

    @model_validator(mode="after")
    def _ranges(self) -> "KalmanGridConfig":
        for name in ("x_range", "y_range"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"{name} must be [min, max] with min < max")
        if self.z_limits is not None and not self.z_limits[0] < self.z_limits[1]:
            raise ValueError("z_limits must be [min, max] with min < max")
        if not self.min_range < self.max_range:
            raise ValueError("min_range must be below max_range")
        cells = (self.x_range[1] - self.x_range[0]) * (self.y_range[1] - self.y_range[0]) / self.cell**2
        if cells > 50e6:
            raise ValueError(f"the map would have {cells:.3g} cells; use a coarser cell or a smaller extent")
        return self
