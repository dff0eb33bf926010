"""The reachable workspace of the bucket tip in the arm plane.

For a boom and stick angle the bucket pin is fixed and the tip lies on an arc of
radius *bucket length* around it, limited by the bucket's angle range. The
workspace figures (reach at a height, digging depth, dumping height) are found
exactly on each arc over a fine grid of boom and stick angles, which is far
cheaper and more accurate than sampling all three joints.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .kinematics import ArmKinematics

FloatArray = NDArray[np.float64]

_TURN = 2 * np.pi


def _angle_in(angle: FloatArray | float, lo: FloatArray, hi: FloatArray) -> NDArray[np.bool_]:
    """Whether ``angle`` lies in the arc [lo, hi] (hi - lo < 2 pi), modulo 2 pi.

    ``(angle - lo) % 2 pi`` spelt as numpy computes it for a positive divisor (C ``fmod``, plus the
    divisor where that is negative), so the answer is the same to the bit: a third of the time of
    ``%``, which also works out the quotient it then throws away.
    """
    offset = np.fmod(np.subtract(angle, lo), _TURN)
    np.add(offset, _TURN, out=offset, where=offset < 0)
    return offset <= (hi - lo)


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
        self._t1 = np.linspace(lo[0], hi[0], resolution)  # boom angles
        self._t2 = np.linspace(lo[1], hi[1], resolution)  # stick angles
        l1, self._l2 = kinematics.link_lengths[:2]
        foot = kinematics.geometry.boom_foot
        # arc k is boom angle k // resolution with stick angle k % resolution (np.meshgrid(..., indexing="ij"),
        # raveled); the boom's share of the pin is worked out once per boom angle, the same numbers as per arc
        phi2 = np.add.outer(self._t1, self._t2).ravel()
        self._phi2 = phi2
        self._boom_x = foot[0] + l1 * np.cos(self._t1)
        boom_z = foot[1] + l1 * np.sin(self._t1)
        self._pin_z = (boom_z[:, None] + (self._l2 * np.sin(phi2)).reshape(len(self._t1), -1)).ravel()
        self.phi_lo = phi2 + lo[2]  # absolute bucket angle range on each arc
        self.phi_hi = phi2 + hi[2]
        self.radius = kinematics.link_lengths[2]
        self._through: dict[float, NDArray[np.bool_]] = {}  # _arcs_through, by angle

    @cached_property
    def theta1(self) -> FloatArray:
        """Boom angle of each arc."""
        return np.repeat(self._t1, len(self._t2))

    @cached_property
    def theta2(self) -> FloatArray:
        """Stick angle of each arc."""
        return np.tile(self._t2, len(self._t1))

    @cached_property
    def pin(self) -> FloatArray:
        """Bucket pin ``[r, z]`` of each arc (N, 2). The figures need its height everywhere but its radius only on
        the arcs that reach a height asked about (:meth:`_pin_r`), so the whole is made only when asked for."""
        return np.stack([self._pin_r(np.arange(len(self._pin_z))), self._pin_z], axis=-1)

    def _pin_r(self, arcs: NDArray[np.intp]) -> FloatArray:
        """The pin's radius on the given arcs (the same numbers as :attr:`pin`'s first column there)."""
        return self._boom_x[arcs // len(self._t2)] + self._l2 * np.cos(self._phi2[arcs])

    def reach_at_height(self, z: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Nearest and farthest tip radius at heights ``z`` (NaN where the tip cannot get there).

        Height by height, over the arcs whose pin lies within a bucket length of it (a fifth of them or so): the
        others cannot reach it, so the answer is the one over all arcs, for a fraction of the trigonometry.
        """
        z = np.atleast_1d(np.asarray(z, dtype=float))
        r_near = np.full(z.shape, np.nan)
        r_far = np.full(z.shape, np.nan)
        pin_z = self._pin_z
        for row, height in enumerate(z):  # per table row (a few dozen at most), each over its band of arcs
            s = (height - pin_z) / self.radius
            arcs = np.flatnonzero(np.abs(s) <= 1.0)
            if not arcs.size:
                continue
            phi_a = np.arcsin(s[arcs])
            phi_b = np.pi - phi_a
            x = self._pin_r(arcs)
            lo, hi = self.phi_lo[arcs], self.phi_hi[arcs]
            r = np.concatenate([np.where(_angle_in(phi, lo, hi), x + self.radius * np.cos(phi), np.nan)
                                for phi in (phi_a, phi_b)])
            if np.isnan(r).all():
                continue
            r_near[row], r_far[row] = np.nanmin(r), np.nanmax(r)
        return r_near, r_far

    def _arcs_through(self, angle: float) -> NDArray[np.bool_]:
        """Which arcs' bucket-angle range contains the absolute angle ``angle`` (worked out once per angle: the
        lowest tip and the dumping height both ask about straight down)."""
        through = self._through.get(angle)
        if through is None:
            through = self._through[angle] = _angle_in(angle, self.phi_lo, self.phi_hi)
        return through

    @cached_property
    def _sin_ends(self) -> tuple[FloatArray, FloatArray]:
        """Sines of each arc's bucket-angle limits, shared by the lowest and the highest tip."""
        return np.sin(self.phi_lo), np.sin(self.phi_hi)

    def lowest_tip(self) -> float:
        sin_lo, sin_hi = self._sin_ends
        z_lo = self._pin_z + self.radius * np.minimum(sin_lo, sin_hi)
        z_lo = np.where(self._arcs_through(-np.pi / 2), self._pin_z - self.radius, z_lo)
        return float(z_lo.min())

    def highest_tip(self) -> float:
        sin_lo, sin_hi = self._sin_ends
        z_hi = self._pin_z + self.radius * np.maximum(sin_lo, sin_hi)
        z_hi = np.where(self._arcs_through(np.pi / 2), self._pin_z + self.radius, z_hi)
        return float(z_hi.max())

    def dumping_height(self) -> float:
        """Highest cutting-edge position with the bucket hanging straight down from its pin.

        The pose of a spec sheet's dumping-height drawing: boom and stick raised so
        that the bucket pin is as high as it gets while the bucket can still hang
        vertically (its angle range allows it there), the edge below the pin.
        """
        return float(np.where(self._arcs_through(-np.pi / 2), self._pin_z - self.radius, -np.inf).max())

    def figures(self) -> Workspace:
        near, far = self.reach_at_height(0.0)
        return Workspace(
            max_reach_ground=float(far[0]),
            min_reach_ground=float(near[0]),
            max_digging_depth=-self.lowest_tip(),
            max_dumping_height=self.dumping_height(),
            max_cutting_height=self.highest_tip(),
        )
