"""The reachable workspace of the bucket tip in the arm plane.

For a boom and stick angle the bucket pin is fixed and the tip lies on an arc of
radius *bucket length* around it, limited by the bucket's angle range. The
workspace figures (reach at a height, digging depth, dumping height) are found
exactly on each arc over a fine grid of boom and stick angles, which is far
cheaper and more accurate than sampling all three joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .kinematics import ArmKinematics

FloatArray = NDArray[np.float64]


def _angle_in(angle: FloatArray, lo: FloatArray, hi: FloatArray) -> NDArray[np.bool_]:
    """Whether ``angle`` lies in the arc [lo, hi] (hi - lo < 2 pi), modulo 2 pi."""
    return ((angle - lo) % (2 * np.pi)) <= (hi - lo)


@dataclass(frozen=True)
class Workspace:
    """Workspace figures of one arm, in metres, relative to the swing axis and track bottom."""

    max_reach_ground: float  #: farthest tip radius at ground level (z = 0)
    min_reach_ground: float  #: nearest tip radius at ground level, from kinematics alone
    max_digging_depth: float  #: deepest tip position below ground level (positive number)
    max_dumping_height: float  #: highest cutting edge with the bucket hanging straight down
    max_cutting_height: float  #: highest tip position overall


class WorkspaceSampler:
    """Tip arcs over a grid of boom and stick angles."""

    def __init__(self, kinematics: ArmKinematics, resolution: int = 400):
        self.kin = kinematics
        lo, hi = kinematics.angle_min, kinematics.angle_max
        t1 = np.linspace(lo[0], hi[0], resolution)
        t2 = np.linspace(lo[1], hi[1], resolution)
        self.theta1, self.theta2 = (a.ravel() for a in np.meshgrid(t1, t2, indexing="ij"))
        l1, l2 = kinematics.link_lengths[:2]
        foot = kinematics.geometry.boom_foot
        phi2 = self.theta1 + self.theta2
        self.pin = np.stack([foot[0] + l1 * np.cos(self.theta1) + l2 * np.cos(phi2),
                             foot[1] + l1 * np.sin(self.theta1) + l2 * np.sin(phi2)], axis=-1)
        self.phi_lo = phi2 + lo[2]  # absolute bucket angle range on each arc
        self.phi_hi = phi2 + hi[2]
        self.radius = kinematics.link_lengths[2]

    def reach_at_height(self, z: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Nearest and farthest tip radius at heights ``z`` (NaN where the tip cannot get there).

        Height by height, over the arcs whose pin lies within a bucket length of it (a fifth of them or so): the
        others cannot reach it, so the answer is the one over all arcs, for a fraction of the trigonometry.
        """
        z = np.atleast_1d(np.asarray(z, dtype=float))
        r_near = np.full(z.shape, np.nan)
        r_far = np.full(z.shape, np.nan)
        pin_z = self.pin[:, 1]
        for row, height in enumerate(z):  # per table row (a few dozen at most), each over its band of arcs
            s = (height - pin_z) / self.radius
            arcs = np.flatnonzero(np.abs(s) <= 1.0)
            if not arcs.size:
                continue
            phi_a = np.arcsin(s[arcs])
            phi_b = np.pi - phi_a
            x = self.pin[arcs, 0]
            lo, hi = self.phi_lo[arcs], self.phi_hi[arcs]
            r = np.concatenate([np.where(_angle_in(phi, lo, hi), x + self.radius * np.cos(phi), np.nan)
                                for phi in (phi_a, phi_b)])
            if np.isnan(r).all():
                continue
            r_near[row], r_far[row] = np.nanmin(r), np.nanmax(r)
        return r_near, r_far

    def _arcs_through(self, angle: float) -> NDArray[np.bool_]:
        """Which arcs' bucket-angle range contains the absolute angle ``angle``."""
        return _angle_in(np.full_like(self.phi_lo, angle), self.phi_lo, self.phi_hi)

    def lowest_tip(self) -> float:
        z_lo = self.pin[:, 1] + self.radius * np.minimum(np.sin(self.phi_lo), np.sin(self.phi_hi))
        z_lo = np.where(self._arcs_through(-np.pi / 2), self.pin[:, 1] - self.radius, z_lo)
        return float(z_lo.min())

    def highest_tip(self) -> float:
        z_hi = self.pin[:, 1] + self.radius * np.maximum(np.sin(self.phi_lo), np.sin(self.phi_hi))
        z_hi = np.where(self._arcs_through(np.pi / 2), self.pin[:, 1] + self.radius, z_hi)
        return float(z_hi.max())

    def dumping_height(self) -> float:
        """Highest cutting-edge position with the bucket hanging straight down from its pin.

        The pose of a spec sheet's dumping-height drawing: boom and stick raised so
        that the bucket pin is as high as it gets while the bucket can still hang
        vertically (its angle range allows it there), the edge below the pin.
        """
        return float(np.where(self._arcs_through(-np.pi / 2), self.pin[:, 1] - self.radius, -np.inf).max())

    def figures(self) -> Workspace:
        near, far = self.reach_at_height(0.0)
        return Workspace(
            max_reach_ground=float(far[0]),
            min_reach_ground=float(near[0]),
            max_digging_depth=-self.lowest_tip(),
            max_dumping_height=self.dumping_height(),
            max_cutting_height=self.highest_tip(),
        )
