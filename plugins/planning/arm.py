"""Batched arm geometry for the searches: joint angles per lattice axis, points on links.

Each cylinder drives one joint, so on a lattice of cylinder lengths the joint angles
are three 1-D tables; a batch of lattice nodes then needs only a few gathers and
trigonometric calls for its tip, bucket outline and the sample points on the boom
and stick boxes (the searches evaluate 26 or 80 children per expansion this way).

Points are in the arm plane ``(r, z)`` above track bottom; every sample point belongs
to a *part* with a lateral half width (boom, stick, bucket), used by the collision
field to take the ground's maximum across that width.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.frames import wrap_angle
from earthcut.model.machine import Machine
from earthcut.model.machine_file import BoxBody
from earthcut.model.reach import sample_outline

FloatArray = NDArray[np.float64]

PARTS = ("boom", "stick", "bucket")


def _perimeter(centre: FloatArray, angle: float, half: tuple[float, float], spacing: float) -> FloatArray:
    """Points along a rectangle's edges (link-plane coordinates), corners included."""
    c, s = np.cos(angle), np.sin(angle)
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float) * np.asarray(half)
    return centre + sample_outline(corners, spacing)[0] @ np.array([[c, s], [-s, c]])


def densify(polyline: FloatArray, spacing: float) -> FloatArray:
    """A polyline with extra points so that no segment is longer than ``spacing``."""
    out = [polyline[:1]]
    for a, b in zip(polyline[:-1], polyline[1:]):
        n = max(int(np.ceil(np.hypot(*(b - a)) / spacing)), 1)
        t = (np.arange(n) + 1.0)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


@dataclass(frozen=True)
class ArmPose:
    """Link angles and pins of a batch of configurations (arm plane)."""

    phi: FloatArray  #: (N, 3) absolute angles of boom, stick, bucket
    cos: FloatArray  #: (N, 3)
    sin: FloatArray  #: (N, 3)
    stick_pin: FloatArray  #: (N, 2)
    bucket_pin: FloatArray  #: (N, 2)
    tip: FloatArray  #: (N, 2)

    @property
    def bucket_angle(self) -> FloatArray:
        return self.phi[:, 2]


@dataclass(frozen=True)
class House:
    """Footprint of the swinging upper structure in the cabin frame and its underside height."""

    r_range: tuple[float, float]
    y_range: tuple[float, float]
    bottom: float


class ArmModel:
    """Link-frame sample points and fast forward kinematics of one machine."""

    def __init__(self, machine: Machine, spacing: float = 0.25):
        self.machine = machine
        kin = machine.kinematics
        g = machine.geometry
        self.foot = np.asarray(g.boom_foot, dtype=float)
        self.lengths = kin.link_lengths.copy()
        self.width = machine.spec.bucket.width
        #: bucket shell, edge first, densified (bucket frame)
        self.outline_local = densify(np.asarray(g.bucket_outline, dtype=float), 0.15)
        bottom = g.bucket_outline[0] - g.bucket_outline[1]
        #: angle of the bottom plate (heel -> edge) in the bucket frame [rad]
        self.bottom_angle = float(np.arctan2(bottom[1], bottom[0]))
        self.cutting_range = tuple(float(a) for a in machine.spec.bucket.cutting_angle)
        self.spill_angle = float(machine.spec.bucket.spill_angle)
        self.link_points: dict[str, FloatArray] = {}
        self.half_width: dict[str, float] = {"bucket": 0.45 * self.width}
        bodies = machine.bodies
        for part in ("boom", "stick"):
            points, widths = [], []
            for index, link in enumerate(bodies.links):
                if link != part:
                    continue
                rot = bodies.local.rotation[index]
                centre = bodies.local.translation[index][[0, 2]]
                angle = float(np.arctan2(rot[2, 0], rot[0, 0]))
                half = (float(bodies.half_extents[index, 0]), float(bodies.half_extents[index, 2]))
                points.append(_perimeter(centre, angle, half, spacing))
                widths.append(float(bodies.half_extents[index, 1]))
            self.link_points[part] = np.concatenate(points)
            self.half_width[part] = max(widths)
        boxes = [b for b in machine.spec.bodies if isinstance(b, BoxBody) and b.link == "cabin"]
        self.house = House((min(b.min[0] for b in boxes), max(b.max[0] for b in boxes)),
                           (min(b.min[1] for b in boxes), max(b.max[1] for b in boxes)),
                           min(b.min[2] for b in boxes))

    # -------------------------------------------------------------- angles

    def joint_angles(self, lengths: ArrayLike) -> FloatArray:
        """Joint angles (boom, stick, bucket) of cylinder lengths ``(..., 3)``.

        Unchecked (the model's ``check=False``): the searches evaluate lattices clipped to the
        strokes and IK answers whose failed rows are NaN, masking those rows themselves.
        """
        lengths = np.asarray(lengths, dtype=float)
        q = np.concatenate([np.zeros(lengths.shape[:-1] + (1,)), lengths], axis=-1)
        return self.machine.kinematics.joint_angles(q, check=False)[..., 1:]

    def axis_angles(self, lengths: tuple[ArrayLike, ArrayLike, ArrayLike]) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Joint angles of each cylinder axis (boom, stick, bucket) for its own lengths ``(n_i,)``, in one pass."""
        axes = [np.asarray(a, dtype=float) for a in lengths]
        n = max(len(a) for a in axes)
        full = np.tile((self.machine.length_min + self.machine.length_max) / 2.0, (n, 1))
        for i, a in enumerate(axes):
            full[:len(a), i] = a
        theta = self.joint_angles(full)
        return tuple(theta[:len(a), i] for i, a in enumerate(axes))  # type: ignore[return-value]

    # -------------------------------------------------------------- forward kinematics

    def pose(self, theta: ArrayLike) -> ArmPose:
        """Pins and tip for joint angles ``(N, 3)``."""
        theta = np.asarray(theta, dtype=float)
        phi = np.cumsum(theta, axis=-1)
        c, s = np.cos(phi), np.sin(phi)
        l1, l2, l3 = self.lengths
        stick = np.stack([self.foot[0] + l1 * c[:, 0], self.foot[1] + l1 * s[:, 0]], axis=-1)
        pin = np.stack([stick[:, 0] + l2 * c[:, 1], stick[:, 1] + l2 * s[:, 1]], axis=-1)
        tip = np.stack([pin[:, 0] + l3 * c[:, 2], pin[:, 1] + l3 * s[:, 2]], axis=-1)
        return ArmPose(phi, c, s, stick, pin, tip)

    def pose_of(self, q: ArrayLike) -> ArmPose:
        """:meth:`pose` for configurations ``(N, 4)``."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return self.pose(self.joint_angles(q[:, 1:]))

    @staticmethod
    def _place(origin: FloatArray, c: FloatArray, s: FloatArray, local: FloatArray) -> tuple[FloatArray, FloatArray]:
        r = origin[:, 0:1] + c[:, None] * local[None, :, 0] - s[:, None] * local[None, :, 1]
        z = origin[:, 1:2] + s[:, None] * local[None, :, 0] + c[:, None] * local[None, :, 1]
        return r, z

    def bucket_points(self, pose: ArmPose) -> tuple[FloatArray, FloatArray]:
        """Bucket shell ``(r, z)``, each ``(N, P)``, cutting edge first."""
        return self._place(pose.bucket_pin, pose.cos[:, 2], pose.sin[:, 2], self.outline_local)

    def part_points(self, pose: ArmPose, part: str) -> tuple[FloatArray, FloatArray]:
        """Sample points of a part's boxes (``boom``/``stick``) or shell (``bucket``), ``(N, P)`` each."""
        if part == "bucket":
            return self.bucket_points(pose)
        if part == "boom":
            return self._place(np.broadcast_to(self.foot, pose.tip.shape), pose.cos[:, 0], pose.sin[:, 0],
                               self.link_points["boom"])
        return self._place(pose.stick_pin, pose.cos[:, 1], pose.sin[:, 1], self.link_points["stick"])

    def bottom_direction(self, pose: ArmPose) -> FloatArray:
        """Absolute angle of the bucket's bottom plate (heel -> edge) [rad], ``(N,)``."""
        return pose.phi[:, 2] + self.bottom_angle

    def bucket_angle_for(self, travel_angle: ArrayLike, cutting_angle: ArrayLike) -> FloatArray:
        """Bucket angle (pin -> edge) that puts the bottom plate at ``cutting_angle`` to the travel."""
        return wrap_angle(np.asarray(travel_angle) + np.asarray(cutting_angle) - self.bottom_angle)

    def opening_up(self, bucket_angle: ArrayLike) -> FloatArray:
        """Upward component of the bucket opening's direction (1 = straight up)."""
        return -np.cos(bucket_angle)

    def holds(self, bucket_angle: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether the opening is within the spill angle (less ``margin``) of straight up."""
        return self.opening_up(bucket_angle) >= np.cos(max(self.spill_angle - margin, 0.0))


def cutting_angle(travel_angle: ArrayLike, bottom_angle: ArrayLike) -> FloatArray:
    """Signed angle from the tip's travel direction to the bottom plate, toward the uncut ground.

    The uncut ground is to the left of the travel direction (the tip moves toward the
    cabin with the soil below it), so positive angles tilt the edge into the ground
    and keep the heel clear of the cut surface.
    """
    return wrap_angle(np.asarray(bottom_angle) - np.asarray(travel_angle))


@dataclass(frozen=True)
class AxisLattice:
    """Lattice values and joint-angle tables of the three cylinder axes around an anchor."""

    anchor: FloatArray  #: (3,) cylinder lengths of index 0
    step: FloatArray  #: (3,)
    lo: NDArray[np.intp]  #: (3,) lowest index inside the strokes
    hi: NDArray[np.intp]  #: (3,) highest index inside the strokes
    theta: tuple[FloatArray, FloatArray, FloatArray]  #: per axis, angle of index lo + i

    @staticmethod
    def build(arm: ArmModel, anchor: ArrayLike, step: ArrayLike) -> "AxisLattice":
        anchor = np.asarray(anchor, dtype=float)
        step = np.asarray(step, dtype=float)
        lmin, lmax = arm.machine.length_min, arm.machine.length_max
        lo = np.ceil((lmin - anchor) / step - 1e-9).astype(np.intp)
        hi = np.floor((lmax - anchor) / step + 1e-9).astype(np.intp)
        theta = arm.axis_angles(tuple(np.clip(anchor[i] + np.arange(lo[i], hi[i] + 1) * step[i], lmin[i], lmax[i])
                                      for i in range(3)))  # type: ignore[arg-type]
        return AxisLattice(anchor, step, lo, hi, theta)

    def table(self) -> FloatArray:
        """The joint-angle tables as one ``(3, longest)`` array (NaN-padded): ``table[axis, k - lo]``."""
        span = self.hi - self.lo + 1
        out = np.full((3, int(span.max())), np.nan)
        for i in range(3):
            out[i, :span[i]] = self.theta[i]
        return out

    def inside(self, k: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Whether indices ``(N, 3)`` are within the strokes."""
        return np.all((k >= self.lo) & (k <= self.hi), axis=-1)

    def angles(self, k: NDArray[np.intp]) -> FloatArray:
        """Joint angles ``(N, 3)`` of in-stroke indices ``(N, 3)``."""
        return np.stack([self.theta[i][k[:, i] - self.lo[i]] for i in range(3)], axis=-1)

    def lengths(self, k: NDArray[np.intp]) -> FloatArray:
        return self.anchor + k * self.step
