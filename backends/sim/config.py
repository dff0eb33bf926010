"""The simulator's config model: the mission's ``backend:`` section when ``kind: sim``.

Everything has a default, so ``backend: {kind: sim}`` runs the HX300-class machine in
loam with both LiDARs and the stereo camera as the machine file describes them.
Angles are written in degrees (radians once loaded), like every file in earthcut.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from earthcut.backends.base import BackendConfig
from earthcut.model.units import degrees

from .obstacles import ObstacleSpec
from .soil_presets import SoilParameters, preset
from .valves import ValveParameters

_VALVES = ValveParameters()
Four = tuple[float, float, float, float]

PresetName = Literal["sandy_loam", "loam", "clay_loam"]
LidarName = Literal["cabin_lidar", "boom_lidar"]
ActuatorName = Literal["swing", "boom", "stick", "bucket"]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class LidarSettings(_Section):
    """Overrides of one LiDAR of the machine file (None keeps the file's value)."""

    enabled: bool = True
    beams: Annotated[int, Field(ge=1, le=256)] | None = None
    columns: Annotated[int, Field(ge=16, le=8192)] | None = None
    rate: Annotated[float, Field(gt=0, le=50)] | None = Field(None, description="revolutions per second [Hz]")
    max_range: Annotated[float, Field(gt=0)] | None = Field(None, description="[m]")


class CameraSettings(_Section):
    """Overrides and render settings of the stereo camera."""

    enabled: bool = True
    width: Annotated[int, Field(ge=32)] | None = None
    height: Annotated[int, Field(ge=32)] | None = None
    rate: Annotated[float, Field(gt=0, le=60)] | None = Field(None, description="most pairs per second [Hz]")
    ray_step: Annotated[int, Field(ge=1, le=16)] = Field(
        4, description="exact surface intersections every this many pixels, interpolated in between")
    texel: Annotated[float, Field(gt=0.0005, le=0.05)] = Field(0.003, description="soil texture detail [m]")
    pixel_noise: Annotated[float, Field(ge=0, le=20)] = Field(1.5, description="1-sigma image noise [grey levels]")


class ValveSettings(_Section):
    """The main valves' spools, per actuator (swing, boom, stick, bucket); defaults and sources in :mod:`.valves`."""

    deadband_extend: Four = Field(_VALVES.deadband_extend, description="crack pressure of the extend port [bar]")
    deadband_retract: Four = Field(_VALVES.deadband_retract, description="crack pressure of the retract port [bar]")
    full_bar: Four = Field(_VALVES.full_bar, description="pilot pressure at full opening [bar]")
    hysteresis_bar: Four = Field(_VALVES.hysteresis_bar, description="total width of the hysteresis band [bar]")
    metering_exponent: Four = Field(_VALVES.metering_exponent, description="opening = share ** exponent")

    def parameters(self) -> ValveParameters:
        return ValveParameters(**self.model_dump())


class OdometrySettings(_Section):
    """How far a drive's true motion departs from what the track odometry counts (1 sigma, per drive) [E].

    Tracks slip a few per cent on soil; a spot turn skids, and the heading the machine ends a
    drive with is off by a fraction of a degree. Scaled by ``noise_scale``.
    """

    travel_error: Annotated[float, Field(ge=0, le=0.5)] = Field(
        0.03, description="share of the planned displacement lost or gained to slip")
    lateral_error: Annotated[float, Field(ge=0, le=0.5)] = Field(
        0.02, description="sideways creep per metre of displacement")
    heading_error: degrees(ge=0, le=20) = Field(0.5, description="heading error at the end of a drive [deg]")


# -- raw faults to rehearse (applied by :mod:`.fault_injection`; detected from the data by :mod:`.backend`'s monitor)

AtTime = Annotated[float, Field(ge=0, description="machine time since the run started at which it begins [s]")]


class LidarDropout(_Section):
    """A LiDAR delivers no revolution from ``at_s`` on, for ``duration_s`` (absent: for good)."""

    kind: Literal["lidar_dropout"]
    sensor: LidarName
    at_s: AtTime
    duration_s: Annotated[float, Field(gt=0)] | None = Field(None, description="how long it lasts [s]")


class EncoderFreeze(_Section):
    """The arm's angle sensors (swing encoder and link IMUs) repeat their last sample: ``q`` and ``q_rate``
    hold bit for bit while their stamps go on advancing (a gateway that keeps sending a hung sensor's value)."""

    kind: Literal["encoder_freeze"]
    at_s: AtTime


class PressureDead(_Section):
    """Both pressure sensors of ``actuator`` read nothing: 0 bar, flagged invalid (below the 4-20 mA live zero)."""

    kind: Literal["pressure_dead"]
    actuator: ActuatorName
    at_s: AtTime


class ValveStuck(_Section):
    """The pilot valve of ``actuator``'s spool sticks where it was: the spool keeps that opening whatever is
    commanded; only the e-stop's pilot-supply cut-off drains it."""

    kind: Literal["valve_stuck"]
    actuator: ActuatorName
    at_s: AtTime


class CrawlerStuck(_Section):
    """The tracks do not move from ``at_s`` on: a drive under way (or started later) makes no progress."""

    kind: Literal["crawler_stuck"]
    at_s: AtTime


FaultSpec = Annotated[Union[LidarDropout, EncoderFreeze, PressureDead, ValveStuck, CrawlerStuck],
                      Field(discriminator="kind")]


class MonitorSettings(_Section):
    """The backend's checks of its own measurements as they are produced (codes in docs/reliability.md).

    Each finding stops the machine (the e-stop's pilot-supply cut) with its code. Off, a
    rehearsed fault goes undetected by the backend (for tests of the injection itself).
    """

    enabled: bool = True
    lidar_periods: Annotated[float, Field(gt=1, le=100)] = Field(
        3.0, description="a LiDAR silent for this many revolution periods is lost")
    stale_periods: Annotated[float, Field(gt=1, le=1000)] = Field(
        3.0, description="a signal group whose stamp has not advanced for this many control periods is lost")
    invalid_samples: Annotated[int, Field(ge=1, le=1000)] = Field(
        3, description="consecutive samples a sensor may flag invalid before it is lost")
    min_pressure_bar: Annotated[float, Field(ge=0, le=50)] = Field(
        1.0, description="a pressure reading below this (under the tank pressure every live sensor sees) ...")
    dead_time: Annotated[float, Field(gt=0, le=10)] = Field(0.3, description="... for this long is a dead sensor [s]")
    frozen_time: Annotated[float, Field(gt=0, le=10)] = Field(
        0.3, description="an angle bit for bit the same this long while commanded to move is frozen [s]")
    valve_tolerance: Annotated[float, Field(gt=0, le=1)] = Field(
        0.15, description="share of rated speed a joint may move beyond what it is commanded (and the least "
                          "command whose lack of response is judged)")
    runaway_time: Annotated[float, Field(gt=0, le=10)] = Field(
        0.3, description="... for this long before its valve is taken for stuck open [s]")
    no_response_time: Annotated[float, Field(gt=0, le=10)] = Field(
        0.5, description="a joint commanded to move that barely does for this long has a valve that does "
                         "not respond [s]")
    drive_progress_time: Annotated[float, Field(gt=0, le=600)] = Field(
        2.0, description="a drive whose odometry has not moved for this long is stuck [s]")


class SimConfig(BackendConfig):
    """``SimBackend.Config``."""

    # -- time
    control_rate: Annotated[float, Field(ge=20, le=1000)] = Field(
        100.0, description="low-level controller and physics step rate [Hz]")
    physics_substeps: Annotated[int, Field(ge=1, le=10)] = Field(1, description="physics steps per control step")

    # -- soil and terrain
    soil: PresetName | SoilParameters = Field("loam", description="preset name or custom parameters")
    repose_angle: degrees(gt=5, lt=60) | None = Field(None, description="override of the loose angle of repose [deg]")
    cut_face_angle: degrees(gt=5, le=90) | None = Field(
        None, description="override of the steepest stable intact face [deg]")
    bedrock_depth: Annotated[float, Field(gt=0)] | None = Field(
        None, description="undiggable layer this far below the initial surface [m]; none if absent")
    initial_loose_depth: Annotated[float, Field(ge=0)] = Field(
        0.0, description="loose soil on top of the initial ground (relaxes at the repose angle) [m]")
    terrain_cell: Annotated[float, Field(ge=0.01, le=0.5)] = Field(0.05, description="soil grid cell [m]")
    repose_rate: Annotated[float, Field(ge=0, le=1000)] = Field(
        20.0, description="angle-of-repose relaxations per second (0: never) [Hz]")
    repose_sweeps: Annotated[int, Field(ge=1, le=100)] = Field(2, description="relaxation sweeps per relaxation")

    # -- PyBullet collision world (safety check of the machine against the ground)
    collision_rate: Annotated[float, Field(ge=0, le=1000)] = Field(
        10.0, description="machine-terrain contact checks per second (0: never) [Hz]")
    collision_cell: Annotated[float, Field(ge=0.02, le=1.0)] = Field(0.2, description="heightfield spacing [m]")
    collision_window: Annotated[float, Field(ge=4, le=200)] = Field(
        24.0, description="side of the heightfield window that follows the machine [m]")
    collision_tile: Annotated[float, Field(ge=1, le=50)] = Field(6.0, description="heightfield tile side [m]")

    # -- sensors
    lidars: dict[Literal["cabin_lidar", "boom_lidar"], LidarSettings] = Field(default_factory=dict)
    camera: CameraSettings = Field(default_factory=CameraSettings)
    dust_fraction: Annotated[float, Field(ge=0, le=1)] = Field(
        0.05, description="share of rays through the dust cloud around a digging bucket that return from dust")
    dust_radius: Annotated[float, Field(gt=0, le=5)] = Field(1.2, description="[m]")
    falling_dirt_fraction: Annotated[float, Field(ge=0, le=1)] = Field(
        0.5, description="share of rays through a stream of falling soil that return from it")
    noise_scale: Annotated[float, Field(ge=0, le=10)] = Field(
        1.0, description="multiplier on every sensor noise of the machine file (0: exact sensors)")
    scan_pose: Literal["measured", "true"] = Field(
        "measured", description="LiDAR scan poses from the measured (noisy) or the true configuration")
    mount_errors: bool = Field(
        False, description="mount the LiDARs where they truly are (backends/sim/true_lidars.py: centimetres and "
                           "tenths of a degree off the machine file), give the boom IMU a 0.35 deg zero error and "
                           "render the stereo camera raw (its lenses and right camera off the data sheet, "
                           "backends/sim/raw_camera.py), as the calibration run (earthcut calibrate sim) has them; "
                           "the scans and pairs still carry nominal poses, intrinsics and baseline: a calibration "
                           "file puts them right (docs/calibration.md)")
    valves: ValveSettings = Field(default_factory=ValveSettings)
    valve_pressure_drop_bar: Annotated[float, Field(ge=0, le=100)] = Field(
        15.0, description="supply-side pressure drop across a fully open valve [bar]")
    noise_seed: int | None = Field(None, description="seed of the sensor noise (default: the run's seed)")
    odometry: OdometrySettings = Field(default_factory=lambda: OdometrySettings())

    # -- faults
    faults: list[FaultSpec] = Field(
        default_factory=list, description="raw sensor and actuator faults to rehearse (docs/sim.md)")
    monitor: MonitorSettings = Field(default_factory=lambda: MonitorSettings())

    # -- people and vehicles on the site (backends/sim/obstacles.py)
    obstacles: list[ObstacleSpec] = Field(
        default_factory=list, description="people and vehicles that come onto the site: boxes the LiDARs see")

    @field_validator("faults")
    @classmethod
    def _faults_on_enabled_sensors(cls, faults: list, info: ValidationInfo) -> list:
        """A dropout of a LiDAR the config turns off would rehearse nothing: refused, not ignored."""
        lidars = info.data.get("lidars") or {}
        for i, fault in enumerate(faults):
            if isinstance(fault, LidarDropout) and fault.sensor in lidars and not lidars[fault.sensor].enabled:
                raise ValueError(f"entry {i}: lidar_dropout of {fault.sensor}, a LiDAR the lidars: section disables")
        return faults

    def soil_parameters(self) -> SoilParameters:
        """The soil with the angle overrides applied."""
        soil = preset(self.soil) if isinstance(self.soil, str) else self.soil
        updates = {}
        if self.repose_angle is not None:
            updates["repose_deg"] = math.degrees(self.repose_angle)
        if self.cut_face_angle is not None:
            updates["cut_face_deg"] = math.degrees(self.cut_face_angle)
        return soil.model_copy(update=updates) if updates else soil
