"""The machine: one object with everything the rest of earthcut needs to know about it.

Built from a machine file (:mod:`earthcut.model.machine_file`), it bundles the arm
kinematics, the hydraulic model, the body boxes and the sensor mounts, and checks
that the file's geometry really works (each cylinder's stroke closes its triangle,
the bucket linkage never locks up) — mistakes there are reported at the field
that causes them, like any other file error.
"""

from __future__ import annotations

from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import yamlfile
from .bodies import BodyModel, BoxSet
from .frames import BasePose, Transform
from .geometry import ArmGeometry
from .hydraulics import HydraulicModel
from .kinematics import ArmKinematics
from .machine_file import MachineSpec, Mount
from .reach import ReachTable
from .workspace import Workspace, WorkspaceSampler

FloatArray = NDArray[np.float64]

#: Name of the machine file shipped with earthcut (``missions/machines/hx300.yaml``).
DEFAULT_MACHINE = "hx300"

#: Smallest allowed transmission angle of the bucket linkage over the stroke.
MIN_TRANSMISSION_ANGLE = np.radians(12.0)


class Machine:
    """An excavator model: kinematics, hydraulics, bodies and sensors of one machine file."""

    def __init__(self, spec: MachineSpec, source: str = "<inline>"):
        self.spec = spec
        self.source = source
        self.name = spec.name
        self.geometry = ArmGeometry.from_spec(spec)
        cyl = spec.cylinders
        self.length_min = np.array([c.retracted_length for c in (cyl.boom, cyl.stick, cyl.bucket)])
        self.length_max = self.length_min + np.array([c.stroke for c in (cyl.boom, cyl.stick, cyl.bucket)])
        self.kinematics = ArmKinematics(self.geometry, self.length_min, self.length_max, spec.arm_offset)
        self.hydraulics = HydraulicModel.from_spec(spec)
        self.bodies = BodyModel.from_spec(spec, self.geometry)

    # ---------------------------------------------------------------- convenience

    def calibration_path(self) -> Path | None:
        """The machine file's ``calibration`` file, relative to the file the machine came from (a machine written
        inline in a mission: the mission; one built in code: the working directory); None when it names none."""
        name = self.spec.calibration
        if name is None:
            return None
        path = Path(name)
        if path.is_absolute():
            return path
        return (Path(self.source).parent if self.source != "<inline>" else Path.cwd()) / path

    @property
    def bucket_capacity(self) -> float:
        return self.spec.bucket.capacity

    @property
    def width(self) -> float:
        """Widest of crawler and upper structure [m] (base locations must be farther apart)."""
        return max(self.spec.undercarriage.width, self.spec.upper.width)

    @property
    def mass(self) -> float:
        m = self.spec.link_masses
        return self.spec.undercarriage.mass + self.spec.upper.mass + m.boom + m.stick + m.bucket

    def reference_configuration(self) -> FloatArray:
        """The pose of the machine file's drawing, as a configuration (swing 0)."""
        theta = np.concatenate([[0.0], self.geometry.reference_angles])
        return self.kinematics.cylinder_lengths(theta)

    def mid_stroke(self, swing: float = 0.0) -> FloatArray:
        return np.concatenate([[swing], (self.length_min + self.length_max) / 2.0])

    @cached_property
    def workspace(self) -> Workspace:
        return WorkspaceSampler(self.kinematics).figures()

    def reach_at_height(self, z: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Nearest and farthest tip radius at heights ``z`` above track bottom."""
        return self._sampler.reach_at_height(z)

    @cached_property
    def _sampler(self) -> WorkspaceSampler:
        return WorkspaceSampler(self.kinematics, resolution=200)

    @cached_property
    def reach_table(self) -> ReachTable:
        """Tip reach against height, tabulated once (see :mod:`earthcut.model.reach`)."""
        return ReachTable(self._sampler, inner=self.reach_annulus()[0])

    @cached_property
    def _ground_reach(self) -> tuple[float, float]:
        """Nearest and farthest tip radius at ground level: :attr:`workspace`'s ``min_reach_ground`` and
        ``max_reach_ground``, worked out alone where the workspace's other figures are not asked for (checking a
        mission needs these two only; the others take as long again)."""
        ws = self.__dict__.get("workspace")
        if ws is not None:
            return ws.min_reach_ground, ws.max_reach_ground
        near, far = WorkspaceSampler(self.kinematics).reach_at_height(0.0)  # as Workspace.figures() does
        return float(near[0]), float(far[0])

    def reach_annulus(self) -> tuple[float, float]:
        """Radii between which the tip can work at ground level, outside the crawler's footprint."""
        nearest, farthest = self._ground_reach
        crawler = 0.5 * float(np.hypot(self.spec.undercarriage.length, self.spec.undercarriage.width))
        return max(nearest, crawler), farthest

    # ---------------------------------------------------------------- geometry at a configuration

    def link_transforms(self, q: ArrayLike, base: BasePose | None = None) -> dict[str, Transform]:
        return self.kinematics.link_transforms(q, base)

    def body_boxes(self, q: ArrayLike, base: BasePose | None = None, links: tuple[str, ...] | None = None) -> BoxSet:
        """Oriented boxes of the machine's parts in the site frame."""
        model = self.bodies if links is None else self.bodies.select(links)
        return model.boxes(self.link_transforms(q, base))

    def bucket_outline(self, q: ArrayLike) -> FloatArray:
        """Bucket cross-section in the arm plane, ``(..., n, 2)``, cutting edge first."""
        pose = self.kinematics.planar(q)
        return self.kinematics.link_points(pose, "bucket", self.geometry.bucket_outline)

    def bucket_opening_direction(self, q: ArrayLike) -> FloatArray:
        """Unit vector (arm plane) out of the bucket's opening; straight up holds soil best."""
        phi = self.kinematics.planar(q).bucket_angle
        return np.stack([np.sin(phi), -np.cos(phi)], axis=-1)

    def holds_soil(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Whether the opening points within the spill angle of straight up."""
        up = self.bucket_opening_direction(q)[..., 1]
        return up >= np.cos(self.spec.bucket.spill_angle)

    def mount(self, name: str) -> Mount:
        """A sensor mount by name: ``cabin_lidar``, ``boom_lidar``, ``stereo_camera`` or ``imu.<link>``."""
        sensors = self.spec.sensors
        if name.startswith("imu."):
            return sensors.imus[name[4:]]  # type: ignore[index]
        return getattr(sensors, name)

    def sensor_transform(self, name: str, q: ArrayLike, base: BasePose | None = None) -> Transform:
        """Pose of a sensor in the site frame at configuration ``q``."""
        mount = self.mount(name)
        frames = self.link_transforms(q, base)
        return frames[mount.link] @ Transform.from_xyz_rpy(mount.xyz, mount.rpy)


# -------------------------------------------------------------------- loading


def default_machine_path() -> Path:
    """The machine file shipped with earthcut."""
    return Path(str(resources.files("earthcut.missions").joinpath("machines", f"{DEFAULT_MACHINE}.yaml")))


def load_machine(path: str | Path | None = None) -> Machine:
    """Load and check a machine file (the default HX300-class machine if no path is given)."""
    path = Path(path) if path is not None else default_machine_path()
    located = yamlfile.read_yaml(path)
    spec = yamlfile.validate(MachineSpec, located)
    return build_machine(spec, located)


def build_machine(spec: MachineSpec, located: yamlfile.LocatedData | None = None) -> Machine:
    """A :class:`Machine` from a validated spec, after the geometry checks."""
    machine = Machine(spec, located.file if located else "<inline>")
    problems = check_geometry(machine)
    if problems:
        if located is None:
            located = yamlfile.LocatedData("<inline>", spec.model_dump())
        raise yamlfile.ConfigError([located.locate(path, message=text) for path, text in problems])
    return machine


def check_geometry(machine: Machine) -> list[tuple[tuple[str | int, ...], str]]:
    """Problems with a machine's geometry, each as (field path, message)."""
    problems: list[tuple[tuple[str | int, ...], str]] = []
    g = machine.geometry
    for index, (name, triangle) in enumerate((("boom", g.boom_cylinder), ("stick", g.stick_cylinder))):
        lo, hi = triangle.valid_length_range()
        if machine.length_min[index] <= lo or machine.length_max[index] >= hi:
            problems.append((("cylinders", name, "retracted_length"),
                             f"the {name} cylinder's range {machine.length_min[index]:.3f}-"
                             f"{machine.length_max[index]:.3f} m does not fit its pin triangle, which closes "
                             f"only between {lo:.3f} and {hi:.3f} m"))
    lengths = np.linspace(machine.length_min[2], machine.length_max[2], 64)
    theta, closable = g.bucket_linkage.angle_checked(lengths)
    if not np.all(closable):
        problems.append((("cylinders", "bucket", "retracted_length"),
                         "the bucket linkage cannot close over the whole bucket-cylinder stroke"))
    else:
        transmission = g.bucket_linkage.transmission_angle(theta)
        worst = min(transmission.min(), np.pi - transmission.max())
        if worst < MIN_TRANSMISSION_ANGLE:
            problems.append((("cylinders", "bucket", "stroke"),
                             f"the bucket linkage nearly locks up within the stroke (transmission angle "
                             f"{np.degrees(worst):.1f} deg, needs at least {np.degrees(MIN_TRANSMISSION_ANGLE):.0f})"))
        elif np.any(np.diff(theta) * np.sign(theta[-1] - theta[0]) <= 0):
            problems.append((("cylinders", "bucket", "stroke"),
                             "the bucket angle does not change monotonically over the bucket-cylinder stroke"))
    area = g.bucket_cross_section() * machine.spec.bucket.width
    if not 0.5 * machine.spec.bucket.capacity <= area <= 1.5 * machine.spec.bucket.capacity:
        problems.append((("bucket", "outline"),
                         f"the outline holds {area:.2f} m^3 across the bucket width, far from the stated "
                         f"capacity {machine.spec.bucket.capacity:.2f} m^3"))
    return problems
