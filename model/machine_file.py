"""The machine file: what a person writes to describe an excavator.

All arm geometry is given as one *reference drawing*: the pins, cylinder
attachments and bucket outline in the arm plane (``[r, z]``: metres forward of the
swing axis and above track bottom) at a single pose of the arm, as on a
manufacturer's side-view drawing. Link frames, link lengths and triangle
constants are derived from it (:mod:`earthcut.model.geometry`), so the drawing
cannot disagree with itself.

Units: metres, seconds and kilograms; angles in degrees (radians once loaded);
fields named ``*_mm``, ``*_lpm``, ``*_bar``, ``*_kw`` hold that unit.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .units import Degrees, degrees

#: a coordinate on the machine [m]: within 100 m of the swing axis (an excavator is at most tens of metres
#: long; beyond that a number is a typing mistake, and squared pin distances would overflow)
Coordinate = Annotated[float, Field(ge=-100.0, le=100.0)]
#: a size of a part of the machine [m]
Extent = Annotated[float, Field(gt=0, le=100.0)]
Point2 = tuple[Coordinate, Coordinate]
Point3 = tuple[Coordinate, Coordinate, Coordinate]
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(gt=0, le=1)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


class Undercarriage(_Strict):
    """The crawler: a box on the ground, driven between base locations."""

    length: Positive = Field(description="track length overall [m]")
    width: Positive = Field(description="width over tracks [m]")
    height: Positive = Field(description="height of the tracks [m]")
    track_gauge: Positive = Field(description="distance between track centres [m]")
    track_width: Positive = Field(0.6, description="shoe width [m]")
    drive_speed: Positive = Field(0.9, description="travel speed, low range [m/s]")
    turn_rate: Annotated[float, Field(gt=0, le=90)] = Field(12.0, description="spot-turn rate [deg/s]")
    mass: Positive = Field(description="[kg]")


class UpperStructure(_Strict):
    """Everything that swings except the arm: house, counterweight, cab."""

    bottom: Positive = Field(description="height of the underside above track bottom [m]")
    top: Positive = Field(description="height of the cab roof [m]")
    front: float = Field(description="frontmost point forward of the swing axis [m]")
    tail_swing_radius: Positive = Field(description="rearmost point behind the swing axis [m]")
    width: Positive = Field(description="[m]")
    cab_width: Positive = Field(1.0, description="[m]; the cab sits on the left of the boom")
    mass: Positive = Field(description="including counterweight [kg]")


class ReferencePins(_Strict):
    """Pins of the arm at the reference pose, ``[r, z]`` in metres (cabin frame)."""

    boom_foot: Point2
    boom_cylinder_base: Point2 = Field(description="on the upper structure")
    boom_cylinder_rod: Point2 = Field(description="on the boom")
    stick_cylinder_base: Point2 = Field(description="on the boom")
    stick_pin: Point2 = Field(description="boom-stick joint")
    stick_cylinder_rod: Point2 = Field(description="on the stick")
    bucket_cylinder_base: Point2 = Field(description="on the stick")
    side_link_pin: Point2 = Field(description="side link pivot on the stick")
    bucket_pin: Point2 = Field(description="stick-bucket joint")
    bucket_cylinder_rod: Point2 = Field(description="rod end, where side link and H-link meet")
    bucket_link_pin: Point2 = Field(description="H-link pin on the bucket")
    cutting_edge: Point2 = Field(description="tooth tips, middle of the bucket width")


class Cylinder(_Strict):
    """A hydraulic cylinder (or a pair acting together, ``count: 2``)."""

    count: Annotated[int, Field(ge=1, le=4)] = 1
    bore_mm: Positive
    rod_mm: Positive
    stroke: Positive = Field(description="[m]")
    retracted_length: Positive = Field(description="pin-to-pin length fully retracted [m]")
    max_speed: Positive = Field(description="no-load speed limit either way [m/s]")
    reference_speed: Positive = Field(description="speed the planner allocates time with [m/s]")

    @model_validator(mode="after")
    def _rod_fits(self) -> "Cylinder":
        if self.rod_mm >= self.bore_mm:
            raise ValueError(f"rod diameter {self.rod_mm} mm must be smaller than the bore {self.bore_mm} mm")
        if self.reference_speed > self.max_speed:
            raise ValueError("reference_speed must not exceed max_speed")
        return self


class Cylinders(_Strict):
    boom: Cylinder
    stick: Cylinder
    bucket: Cylinder


class Swing(_Strict):
    """Swing drive: hydraulic motor through a reduction gear."""

    displacement: Positive = Field(description="oil volume per radian of cabin rotation, incl. gear [m^3/rad]")
    max_rate: Annotated[float, Field(gt=0, le=180)] = Field(description="[deg/s]")
    reference_rate: Annotated[float, Field(gt=0, le=180)] = Field(description="[deg/s] for time allocation")
    max_acceleration: Annotated[float, Field(gt=0, le=360)] = Field(30.0, description="[deg/s^2]")

    @model_validator(mode="after")
    def _order(self) -> "Swing":
        if self.reference_rate > self.max_rate:
            raise ValueError("reference_rate must not exceed max_rate")
        return self


class Hydraulics(_Strict):
    pumps: Annotated[int, Field(ge=1, le=4)] = 2
    pump_flow_lpm: Positive = Field(description="maximum flow of each pump [L/min]")
    engine_power_kw: Positive = Field(description="net engine power [kW]")
    efficiency: Fraction = Field(0.85, description="share of engine power the pumps can turn into hydraulic power")
    relief_pressure_bar: Positive = Field(description="main relief [bar]")
    tank_pressure_bar: NonNegative = Field(2.0, description="return-line back pressure [bar]")
    valve_time_constant: Positive = Field(0.08, description="first-order lag of spool + cylinder [s]")


class Bucket(_Strict):
    width: Positive = Field(description="cutting width [m]")
    capacity: Positive = Field(description="heaped capacity (SAE) [m^3]")
    outline: list[Point2] = Field(
        min_length=4,
        description="inside of the bucket shell at the reference pose, [r, z] from the cutting edge round to the back "
                    "near the bucket pin; with the edge it closes the cross-section that holds soil")
    cutting_angle: tuple[Degrees, Degrees] = Field(
        description="allowed angle between the tip's direction of travel and the bucket bottom [deg]")
    spill_angle: degrees(gt=0, le=90) = Field(
        30.0, description="tilt of the bucket opening from straight up beyond which soil spills [deg]")

    @model_validator(mode="after")
    def _angles(self) -> "Bucket":
        if self.cutting_angle[0] >= self.cutting_angle[1]:
            raise ValueError("cutting_angle must be [min, max] with min < max")
        return self


class LinkMasses(_Strict):
    boom: Positive
    stick: Positive
    bucket: Positive


class BoxBody(_Strict):
    """A box fixed to the crawler or the upper structure: corners in that frame [m]."""

    name: str
    link: Literal["base", "cabin"]
    min: Point3
    max: Point3

    @model_validator(mode="after")
    def _ordered(self) -> "BoxBody":
        if any(lo >= hi for lo, hi in zip(self.min, self.max)):
            raise ValueError("every coordinate of min must be below max")
        return self


class SegmentBody(_Strict):
    """A box around a segment of an arm link, drawn at the reference pose."""

    name: str
    link: Literal["boom", "stick", "bucket"]
    start: Point2 = Field(description="[r, z] at the reference pose")
    end: Point2 = Field(description="[r, z] at the reference pose")
    thickness: Extent = Field(description="extent across the segment in the arm plane [m]")
    width: Extent = Field(description="lateral extent [m]")
    offset: Coordinate = Field(0.0, description="shift of the box centre across the segment, towards +z of the link [m]")


Body = Annotated[BoxBody | SegmentBody, Field(discriminator="link")]


class Mount(_Strict):
    """Where a sensor sits: a link and a pose in that link's frame."""

    link: Literal["base", "cabin", "boom", "stick", "bucket"]
    xyz: Point3 = Field(description="[m] in the link frame")
    rpy: tuple[Degrees, Degrees, Degrees] = Field((0.0, 0.0, 0.0), description="roll, pitch, yaw [deg]")


class Lidar(Mount):
    """A rotating multi-beam LiDAR; its spin axis is its own z axis."""

    beams: Annotated[int, Field(ge=1, le=256)] = 32
    columns: Annotated[int, Field(ge=16, le=8192)] = 1024
    rate: Annotated[float, Field(gt=0, le=50)] = Field(10.0, description="revolutions per second [Hz]")
    vertical_fov: tuple[Degrees, Degrees] = Field((-22.5, 22.5), description="[deg] lowest and highest beam")
    min_range: NonNegative = 0.5
    max_range: Positive = 100.0
    range_noise: NonNegative = Field(0.03, description="1-sigma ranging noise [m]")


class StereoCamera(Mount):
    """A stereo pair; the mount is the left camera (optical frame: z forward, x right, y down)."""

    baseline: Positive = Field(description="[m] along the left camera's x axis")
    width: Annotated[int, Field(ge=32)] = 1280
    height: Annotated[int, Field(ge=32)] = 720
    focal_px: Positive = Field(900.0, description="focal length [pixels]")
    rate: Annotated[float, Field(gt=0, le=60)] = Field(2.0, description="pairs per second while capturing [Hz]")


class Imu(Mount):
    noise: degrees(ge=0, le=10) = Field(0.1, description="1-sigma attitude noise [deg]")


class SwingEncoder(_Strict):
    """An absolute swing encoder as one is: quantised, with a repeatable error over the turn, a little noise.

    The paper's "2 deg accuracy" is a bound on the error of an uncalibrated absolute encoder, most
    of it fixed and repeatable (the zero set at installation, the once-per-turn error of the
    encoder on the swing ring), not fresh noise on every reading. [E] A 12-bit magnetic absolute
    encoder: 0.088 deg resolution, integral nonlinearity of a few tenths of a degree once zeroed,
    electrical noise of a few hundredths.
    """

    resolution: degrees(ge=0, le=5) = Field(0.088, description="step of the reported angle (12 bits) [deg]")
    nonlinearity: degrees(ge=0, le=5) = Field(0.25, description="amplitude of the repeatable once-per-turn "
                                                                "error left after zeroing [deg]")
    noise: degrees(ge=0, le=20) = Field(0.02, description="1-sigma white noise on each reading [deg]")

    @property
    def sigma(self) -> float:
        """1-sigma of the reading error over the turn [rad]: noise, quantisation and the nonlinearity together
        (what a filter or a rejection margin should allow for)."""
        return float(np.sqrt(self.noise**2 + self.resolution**2 / 12.0 + self.nonlinearity**2 / 2.0))


class Sensors(_Strict):
    cabin_lidar: Lidar
    boom_lidar: Lidar
    stereo_camera: StereoCamera
    imus: dict[Literal["cabin", "boom", "stick", "bucket"], Imu]
    swing_encoder: SwingEncoder = Field(default_factory=SwingEncoder, description="the swing angle's encoder")
    pressure_noise_bar: NonNegative = Field(2.0, description="1-sigma cylinder pressure noise [bar]")


class MachineSpec(_Strict):
    """A whole machine file."""

    name: str
    undercarriage: Undercarriage
    upper: UpperStructure
    arm_offset: float = Field(0.0, description="lateral offset of the arm plane from the swing axis, +y left [m]")
    pins: ReferencePins
    cylinders: Cylinders
    swing: Swing
    hydraulics: Hydraulics
    bucket: Bucket
    link_masses: LinkMasses
    bodies: list[Body] = Field(min_length=1)
    sensors: Sensors
    calibration: str | None = Field(
        None, min_length=1, description="this machine's calibration file, relative to the machine file: what "
                                        "earthcut calibrate writes (calibration.yaml), or YAML sensor -> {xyz, rpy}; "
                                        "used by a mission that names none (its calibration.file wins)")

    @model_validator(mode="after")
    def _names_unique(self) -> "MachineSpec":
        names = [b.name for b in self.bodies]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"body names must be unique; repeated: {', '.join(duplicates)}")
        return self

    @model_validator(mode="after")
    def _arm_links_have_bodies(self) -> "MachineSpec":
        """Every arm link needs a collision body: without one, nothing keeps that link out of the ground."""
        missing = [link for link in ("boom", "stick", "bucket")
                   if not any(b.link == link for b in self.bodies)]
        if missing:
            raise ValueError(f"bodies: no body on the {', '.join(missing)} (each arm link needs at least one, "
                             "so that collisions with the ground can be checked)")
        return self
