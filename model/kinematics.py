"""Forward and inverse kinematics of the excavator arm, vectorised.

A *configuration* ``q`` is ``(swing, l_boom, l_stick, l_bucket)``: the swing angle
[rad] and the three cylinder lengths [m] — the quantities the planners search
over and the MPC controls. *Joint angles* ``theta`` are ``(swing, theta_boom,
theta_stick, theta_bucket)`` (see :mod:`earthcut.model.geometry`). Every function
takes arrays of shape ``(..., 4)`` and evaluates all configurations at once.

The tip is the middle of the cutting edge. The *bucket angle* is the absolute
angle of the bucket's x axis (pin -> cutting edge) above horizontal in the arm
plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frames import BasePose, Transform, rot_y, rot_z
from .geometry import ArmGeometry

FloatArray = NDArray[np.float64]

#: IK failure codes (``IKResult.code``), in the order they are checked.
IK_OK = 0
IK_OUT_OF_REACH = 1  #: bucket pin farther than boom + stick can reach, or too close
IK_BOOM_STROKE = 2
IK_STICK_STROKE = 3
IK_BUCKET_STROKE = 4
IK_NON_FINITE = 5  #: r, z, bucket angle or swing is NaN or infinite (checked first)
IK_REASONS = {
    IK_OK: "reachable",
    IK_OUT_OF_REACH: "bucket pin out of the boom and stick's reach",
    IK_BOOM_STROKE: "boom cylinder would leave its stroke",
    IK_STICK_STROKE: "stick cylinder would leave its stroke",
    IK_BUCKET_STROKE: "bucket cylinder would leave its stroke",
    IK_NON_FINITE: "non-finite input",
}

#: how far [m] a cylinder length may lie outside its stroke before :meth:`ArmKinematics.joint_angles`
#: refuses it: sensor noise and a filter's overshoot at an end stop stay within a millimetre
STROKE_TOLERANCE = 1e-3
_CYLINDERS = ("boom", "stick", "bucket")


class UnreachableError(ValueError):
    """A tip pose has no configuration within the cylinders' strokes."""


class StrokeError(ValueError):
    """A configuration with a cylinder length outside its stroke (or not finite) where one within is needed.

    Outside the strokes the cylinder triangles and the bucket linkage are extrapolated or
    clipped, so the joint angles there describe no pose the machine can take; the message
    names the first offending cylinder, its length and its stroke.
    """


@dataclass(frozen=True)
class PlanarPose:
    """Arm points in the arm plane ``(r, z)`` for a batch of configurations."""

    theta: FloatArray  # (..., 4) joint angles, swing first
    link_angles: FloatArray  # (..., 3) absolute angles of boom, stick, bucket
    boom_foot: FloatArray  # (..., 2)
    stick_pin: FloatArray
    bucket_pin: FloatArray
    tip: FloatArray

    @property
    def bucket_angle(self) -> FloatArray:
        return self.link_angles[..., 2]


@dataclass(frozen=True)
class IKResult:
    """Configurations for tip poses; ``code`` says per pose why it failed (0 = reachable)."""

    q: FloatArray  # (..., 4); NaN where unreachable
    code: NDArray[np.int8]

    @property
    def ok(self) -> NDArray[np.bool_]:
        return self.code == IK_OK

    def reasons(self) -> list[str]:
        return [IK_REASONS[int(c)] for c in np.ravel(self.code)]


class ArmKinematics:
    """Cylinder-space kinematics of one machine's arm."""

    def __init__(self, geometry: ArmGeometry, length_min: ArrayLike, length_max: ArrayLike, arm_offset: float = 0.0):
        self.geometry = geometry
        self.length_min = np.asarray(length_min, dtype=float)  # (3,) boom, stick, bucket
        self.length_max = np.asarray(length_max, dtype=float)
        self.arm_offset = float(arm_offset)
        self.link_lengths = np.array([geometry.boom_length, geometry.stick_length, geometry.bucket_length])
        ends = np.stack([self._angles_of_lengths(self.length_min), self._angles_of_lengths(self.length_max)])
        #: joint-angle range of boom, stick, bucket implied by the strokes, (3,) each
        self.angle_min = ends.min(axis=0)
        self.angle_max = ends.max(axis=0)

    # ----------------------------------------------------------------- cylinder <-> joint

    def _angles_of_lengths(self, lengths: FloatArray) -> FloatArray:
        g = self.geometry
        return np.stack([
            g.boom_cylinder.angle(lengths[..., 0]),
            g.stick_cylinder.angle(lengths[..., 1]),
            g.bucket_linkage.angle(lengths[..., 2]),
        ], axis=-1)

    def joint_angles(self, q: ArrayLike, *, tolerance: float = STROKE_TOLERANCE, check: bool = True) -> FloatArray:
        """``(swing, l_boom, l_stick, l_bucket)`` -> ``(swing, theta_boom, theta_stick, theta_bucket)``.

        Raises :class:`StrokeError` when a length lies more than ``tolerance`` outside its stroke or a
        value is not finite: there the triangles are clipped and the angles describe no real pose (a
        boom cylinder 1 m past its stroke puts the tip 8.8 m up). ``check=False`` is for callers that
        handle such rows themselves (planners evaluating NaN rows of a failed IK in bulk); they get the
        extrapolation.
        """
        q = np.asarray(q, dtype=float)
        if check:
            problem = self.stroke_problem(q, tolerance)
            if problem is not None:
                raise StrokeError(problem)
        return np.concatenate([q[..., :1], self._angles_of_lengths(q[..., 1:])], axis=-1)

    def stroke_problem(self, q: ArrayLike, tolerance: float = STROKE_TOLERANCE) -> str | None:
        """Why configurations ``(..., 4)`` are not within the strokes (the first offender), or None if they are."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (4,):
            return f"a configuration needs 4 values (swing and three cylinder lengths), got shape {q.shape}"
        rows = q.reshape(-1, 4)
        bad = ~np.isfinite(rows)
        if bad.any():
            index = int(np.flatnonzero(bad.any(axis=1))[0])
            return f"configuration {np.round(rows[index], 4).tolist()} is not finite"
        lengths = rows[:, 1:]
        low = lengths < self.length_min - tolerance
        high = lengths > self.length_max + tolerance
        if not (low.any() or high.any()):
            return None
        index, cylinder = (int(v[0]) for v in np.nonzero(low | high))
        value = float(lengths[index, cylinder])
        side = "below" if low[index, cylinder] else "above"
        return (f"{_CYLINDERS[cylinder]} cylinder length {value:.3f} m is {side} its stroke "
                f"[{self.length_min[cylinder]:.3f}, {self.length_max[cylinder]:.3f}] m")

    def joint_angles_and_arms(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Joint angles ``(..., 4)`` and cylinder moment arms ``(..., 3)`` of configurations, in one pass."""
        q = np.asarray(q, dtype=float)
        g = self.geometry
        theta = np.empty(q.shape)
        arms = np.empty(q.shape[:-1] + (3,))
        theta[..., 0] = q[..., 0]
        theta[..., 1], arms[..., 0] = g.boom_cylinder.angle_and_arm(q[..., 1])
        theta[..., 2], arms[..., 1] = g.stick_cylinder.angle_and_arm(q[..., 2])
        theta[..., 3], arms[..., 2], _ = g.bucket_linkage.angle_and_arm(q[..., 3])
        return theta, arms

    def cylinder_lengths(self, theta: ArrayLike) -> FloatArray:
        """Joint angles -> configuration (inverse of :meth:`joint_angles`)."""
        return self._lengths_and_closable(theta)[0]

    def _lengths_and_closable(self, theta: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
        """:meth:`cylinder_lengths` and where the bucket linkage closes at all, in one pass."""
        theta = np.asarray(theta, dtype=float)
        g = self.geometry
        bucket, closable = g.bucket_linkage.length_checked(theta[..., 3])
        q = np.stack([
            theta[..., 0],
            g.boom_cylinder.length(theta[..., 1]),
            g.stick_cylinder.length(theta[..., 2]),
            bucket,
        ], axis=-1)
        return q, closable

    def moment_arms(self, theta: ArrayLike) -> FloatArray:
        """d(length)/d(theta) for boom, stick and bucket, shape ``(..., 3)``."""
        theta = np.asarray(theta, dtype=float)
        g = self.geometry
        return np.stack([
            g.boom_cylinder.dlength_dtheta(theta[..., 1]),
            g.stick_cylinder.dlength_dtheta(theta[..., 2]),
            g.bucket_linkage.dlength_dtheta(theta[..., 3]),
        ], axis=-1)

    def joint_rates(self, q: ArrayLike, u: ArrayLike) -> FloatArray:
        """Joint-angle rates for swing rate and cylinder velocities ``u`` at configuration ``q``."""
        _, arms = self.joint_angles_and_arms(q)
        u = np.asarray(u, dtype=float)
        return np.concatenate([u[..., :1], u[..., 1:] / arms], axis=-1)

    def within_strokes(self, q: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        q = np.asarray(q, dtype=float)
        lengths = q[..., 1:]
        return np.all((lengths >= self.length_min + margin) & (lengths <= self.length_max - margin), axis=-1)

    def clip_to_strokes(self, q: ArrayLike) -> FloatArray:
        q = np.array(q, dtype=float)
        q[..., 1:] = np.clip(q[..., 1:], self.length_min, self.length_max)
        return q

    # ----------------------------------------------------------------- forward kinematics

    def planar(self, q: ArrayLike) -> PlanarPose:
        """Arm points in the arm plane for configurations ``q``.

        Unchecked, for bulk use (planners and the MPC evaluate 100k+ configurations, some of
        them NaN rows of failed IK): outside the strokes the pose is extrapolated; use
        :meth:`within_strokes` or :meth:`stroke_problem` first where that matters.
        """
        return self.planar_from_angles(self.joint_angles(q, check=False))

    def planar_from_angles(self, theta: ArrayLike) -> PlanarPose:
        theta = np.asarray(theta, dtype=float)
        phi = np.empty(theta.shape[:-1] + (3,))
        phi[..., 0] = theta[..., 1]
        phi[..., 1] = phi[..., 0] + theta[..., 2]
        phi[..., 2] = phi[..., 1] + theta[..., 3]
        cos, sin = np.cos(phi), np.sin(phi)
        points = np.empty(theta.shape[:-1] + (4, 2))  # foot, stick pin, bucket pin, tip
        points[..., 0, :] = self.geometry.boom_foot
        for j, length in enumerate(self.link_lengths):
            points[..., j + 1, 0] = points[..., j, 0] + length * cos[..., j]
            points[..., j + 1, 1] = points[..., j, 1] + length * sin[..., j]
        return PlanarPose(theta, phi, points[..., 0, :], points[..., 1, :], points[..., 2, :], points[..., 3, :])

    def link_points(self, pose: PlanarPose, link: str, local: ArrayLike) -> FloatArray:
        """Arm-plane positions of points given in a link's 2D frame (``boom``/``stick``/``bucket``).

        ``local`` is ``(2,)`` or ``(m, 2)``; the result is ``(..., 2)`` or ``(..., m, 2)``.
        """
        index = {"boom": 0, "stick": 1, "bucket": 2}[link]
        origin = (pose.boom_foot, pose.stick_pin, pose.bucket_pin)[index]
        angle = pose.link_angles[..., index]
        c, s = np.cos(angle), np.sin(angle)
        rotation = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (..., 2, 2)
        local = np.asarray(local, dtype=float)
        points = np.einsum("...ij,mj->...mi", rotation, local.reshape(-1, 2)) + origin[..., None, :]
        return points[..., 0, :] if local.ndim == 1 else points

    def plane_to_site(self, swing: ArrayLike, planar: ArrayLike, base: BasePose | None = None) -> FloatArray:
        """Arm-plane points ``(..., 2)`` at swing angles ``(...)`` -> site-frame points ``(..., 3)``."""
        base = base or BasePose()
        planar = np.asarray(planar, dtype=float)
        r, z = planar[..., 0], planar[..., 1]
        y0 = self.arm_offset
        if base.level:
            heading = np.asarray(swing, dtype=float) + base.yaw
            c, s = np.cos(heading), np.sin(heading)
            return np.stack([base.x + c * r - s * y0, base.y + s * r + c * y0, base.z + z], axis=-1)
        c, s = np.cos(swing), np.sin(swing)  # in the tilted base frame, then to the site
        local = np.stack(np.broadcast_arrays(c * r - s * y0, s * r + c * y0, z), axis=-1)
        return local @ base.rotation().T + np.array([base.x, base.y, base.z])

    def tip_position(self, q: ArrayLike, base: BasePose | None = None) -> FloatArray:
        """Site-frame position of the middle of the cutting edge, ``(..., 3)``."""
        q = np.asarray(q, dtype=float)
        return self.plane_to_site(q[..., 0], self.planar(q).tip, base)

    def planar_jacobian(self, q: ArrayLike) -> tuple[PlanarPose, FloatArray]:
        """d(r, z, bucket_angle)/d(l_boom, l_stick, l_bucket), shape ``(..., 3, 3)``."""
        theta, arms = self.joint_angles_and_arms(q)
        pose = self.planar_from_angles(theta)
        inv_arm = 1.0 / arms  # dtheta/dl
        tip = pose.tip
        jac = np.empty(tip.shape[:-1] + (3, 3))
        for j, pivot in enumerate((pose.boom_foot, pose.stick_pin, pose.bucket_pin)):
            jac[..., 0, j] = (pivot[..., 1] - tip[..., 1]) * inv_arm[..., j]
            jac[..., 1, j] = (tip[..., 0] - pivot[..., 0]) * inv_arm[..., j]
            jac[..., 2, j] = inv_arm[..., j]
        return pose, jac

    def tip_jacobian(self, q: ArrayLike, base: BasePose | None = None) -> tuple[FloatArray, FloatArray]:
        """Site tip position and d(x, y, z, bucket_angle)/d(swing, l_boom, l_stick, l_bucket).

        Returns ``(tip (..., 3), jacobian (..., 4, 4))``. Written on coordinate arrays
        (no per-point 2-vectors) because planners and the MPC evaluate it in bulk.
        """
        base = base or BasePose()
        q = np.asarray(q, dtype=float)
        theta, arms = self.joint_angles_and_arms(q)
        l1, l2, l3 = self.link_lengths
        phi1 = theta[..., 1]
        phi2 = phi1 + theta[..., 2]
        phi3 = phi2 + theta[..., 3]
        # lever arms of the tip about each pivot, in (r, z)
        r3, z3 = l3 * np.cos(phi3), l3 * np.sin(phi3)
        r2, z2 = r3 + l2 * np.cos(phi2), z3 + l2 * np.sin(phi2)
        r1, z1 = r2 + l1 * np.cos(phi1), z2 + l1 * np.sin(phi1)
        r = self.geometry.boom_foot[0] + r1
        z = self.geometry.boom_foot[1] + z1
        level = base.level
        heading = q[..., 0] + (base.yaw if level else 0.0)  # tilted: worked in the base frame, rotated below
        c, s = np.cos(heading), np.sin(heading)
        y0 = self.arm_offset
        jac = np.zeros(q.shape[:-1] + (4, 4))
        jac[..., 0, 0] = -s * r - c * y0
        jac[..., 1, 0] = c * r - s * y0
        for j, (lr, lz) in enumerate(((r1, z1), (r2, z2), (r3, z3))):
            inv = 1.0 / arms[..., j]
            dr, dz = -lz * inv, lr * inv
            jac[..., 0, j + 1] = c * dr
            jac[..., 1, j + 1] = s * dr
            jac[..., 2, j + 1] = dz
            jac[..., 3, j + 1] = inv
        if level:
            tip = np.stack([base.x + c * r - s * y0, base.y + s * r + c * y0, base.z + z], axis=-1)
            return tip, jac
        rotation = base.rotation()
        tip = np.stack([c * r - s * y0, s * r + c * y0, z], axis=-1) @ rotation.T + np.array([base.x, base.y, base.z])
        jac[..., :3, :] = np.einsum("ij,...jk->...ik", rotation, jac[..., :3, :])
        return tip, jac

    def moment_arms_of(self, q: ArrayLike) -> FloatArray:
        """Cylinder moment arms d(length)/d(theta) at configurations ``q``, shape ``(..., 3)``."""
        return self.joint_angles_and_arms(q)[1]

    def link_transforms(self, q: ArrayLike, base: BasePose | None = None) -> dict[str, Transform]:
        """3D frames of base, cabin, boom, stick and bucket in the site frame (batched like ``q``).

        Link frames: x along the link in the arm plane, y along the cabin's y (left), z
        completing a right-handed frame (up when the link is horizontal).
        """
        base = base or BasePose()
        q = np.asarray(q, dtype=float)
        pose = self.planar(q)
        base_tf = base.transform()
        cabin = base_tf @ Transform(rot_z(q[..., 0]), np.zeros(q.shape[:-1] + (3,)))
        frames = {"base": Transform(np.broadcast_to(base_tf.rotation, q.shape[:-1] + (3, 3)),
                                    np.broadcast_to(base_tf.translation, q.shape[:-1] + (3,))),
                  "cabin": cabin}
        y0 = np.full(q.shape[:-1], self.arm_offset)
        for index, (name, origin) in enumerate((("boom", pose.boom_foot), ("stick", pose.stick_pin),
                                                ("bucket", pose.bucket_pin))):
            # rot_y(-phi) turns +x toward +z by phi: the link's pitch-up in the arm plane.
            local = Transform(rot_y(-pose.link_angles[..., index]),
                              np.stack([origin[..., 0], y0, origin[..., 1]], axis=-1))
            frames[name] = cabin @ local
        return frames

    # ----------------------------------------------------------------- inverse kinematics

    def ik(self, r: ArrayLike, z: ArrayLike, bucket_angle: ArrayLike, swing: ArrayLike = 0.0) -> IKResult:
        """Configurations placing the tip at ``(r, z)`` of the arm plane with a bucket angle.

        The stick is always folded below the boom (theta_stick < 0), the only branch a
        backhoe's cylinders allow. Unreachable poses get NaN and a reason code; a pose with a
        NaN or infinite input gets ``IK_NON_FINITE``, not a stroke or reach failure.
        """
        r, z, phi3, swing = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (r, z, bucket_angle, swing)))
        finite = np.isfinite(r) & np.isfinite(z) & np.isfinite(phi3) & np.isfinite(swing)
        if not finite.all():  # solved at a harmless stand-in, then coded and set to NaN below
            r, z, phi3, swing = (np.where(finite, v, 0.0) for v in (r, z, phi3, swing))
        l1, l2, l3 = self.link_lengths
        pin = np.stack([r - l3 * np.cos(phi3), z - l3 * np.sin(phi3)], axis=-1) - self.geometry.boom_foot
        dist2 = np.sum(pin**2, axis=-1)
        cos2 = (dist2 - l1**2 - l2**2) / (2 * l1 * l2)
        code = np.zeros(r.shape, dtype=np.int8)
        code[~finite] = IK_NON_FINITE
        code[(code == IK_OK) & (np.abs(cos2) > 1.0)] = IK_OUT_OF_REACH
        theta2 = -np.arccos(np.clip(cos2, -1.0, 1.0))
        theta1 = np.arctan2(pin[..., 1], pin[..., 0]) - np.arctan2(l2 * np.sin(theta2), l1 + l2 * np.cos(theta2))
        theta3 = (phi3 - theta1 - theta2 + np.pi) % (2 * np.pi) - np.pi
        theta = np.stack([swing, theta1, theta2, theta3], axis=-1)
        q, closable = self._lengths_and_closable(theta)
        tolerance = 1e-9
        for index, failure in ((1, IK_BOOM_STROKE), (2, IK_STICK_STROKE), (3, IK_BUCKET_STROKE)):
            outside = (q[..., index] < self.length_min[index - 1] - tolerance) | \
                      (q[..., index] > self.length_max[index - 1] + tolerance) | \
                      (theta[..., index] < self.angle_min[index - 1] - 1e-6) | \
                      (theta[..., index] > self.angle_max[index - 1] + 1e-6)
            code[(code == IK_OK) & outside] = failure
        code[(code == IK_OK) & ~closable] = IK_BUCKET_STROKE
        q = np.where((code == IK_OK)[..., None], q, np.nan)
        return IKResult(q, code)

    def ik_one(self, r: float, z: float, bucket_angle: float, swing: float = 0.0) -> FloatArray:
        """Single-pose IK that raises :class:`UnreachableError` with the reason."""
        result = self.ik(r, z, bucket_angle, swing)
        if not result.ok:
            raise UnreachableError(
                f"tip at r={r:.3f} m, z={z:.3f} m, bucket angle {np.degrees(bucket_angle):.1f} deg is "
                f"unreachable: {IK_REASONS[int(result.code)]}")
        return result.q
