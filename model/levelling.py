"""The ground as a tilted crawler sees it: site heights re-expressed in its levelled base frame.

Planners work in the crawler's base frame — the arm swings in planes about the swing
axis, heights measured along it — and assume that frame is level. On ground that tilts the
crawler by a degree or two, that is 12-24 cm at 7 m reach. Rather than carry the tilt
through every planner, the landscape and the target are *levelled*: rotated about the
crawler's base point by the inverse of its tilt, so that in the result the crawler stands
level with its heading unchanged. A configuration planned on the levelled ground is the
configuration for the tilted machine (the arm does not know which way gravity points;
the machine's kinematics put the tilt back when they place it in the site).

The rotation moves heights by up to r sin(tilt) and positions by z sin(tilt) (3.5 cm per
metre of height at 2 deg); heights are resampled at the shifted positions with one
fixed-point step, exact to second order in the tilt.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .frames import BasePose, rot_z
from .grid import HeightMap

FloatArray = NDArray[np.float64]
HeightFunction = Callable[[FloatArray, FloatArray], FloatArray]


def level_base(base: BasePose) -> BasePose:
    """The same crawler pose without its tilt."""
    return BasePose(base.x, base.y, base.z, base.yaw)


def untilt_matrix(base: BasePose) -> FloatArray:
    """Site-frame rotation about the base point that takes the tilted crawler to level (3, 3)."""
    heading = rot_z(base.yaw)
    return heading @ base.tilt().T @ heading.T


def _levelled(x: FloatArray, y: FloatArray, sample: HeightFunction, base: BasePose,
              z: FloatArray | None = None) -> FloatArray:
    """Levelled heights at ``(x, y)`` of the ground ``sample`` (``z``: its heights there, if known already)."""
    m = untilt_matrix(base)
    origin = np.array([base.x, base.y, base.z])

    def moved(px: FloatArray, py: FloatArray, pz: FloatArray) -> FloatArray:
        d = np.stack([px, py, pz], axis=-1) - origin
        return d @ m.T + origin

    z = np.asarray(sample(x, y) if z is None else z, dtype=float)
    # where the levelled point (x, y) came from: step back by the shift the rotation gives a point there
    shift = moved(x, y, np.where(np.isfinite(z), z, base.z)) - np.stack([x, y, np.zeros_like(z)], axis=-1)
    sx, sy = x - shift[..., 0], y - shift[..., 1]
    source = np.asarray(sample(sx, sy), dtype=float)
    # the shift is a centimetre or two: where it reaches an unknown neighbour, the unshifted point stands in
    fallback = ~np.isfinite(source) & np.isfinite(z)
    sx, sy, source = np.where(fallback, x, sx), np.where(fallback, y, sy), np.where(fallback, z, source)
    return moved(sx, sy, source)[..., 2]


def levelled_heights(current: HeightMap, base: BasePose) -> HeightMap:
    """The map re-expressed in the levelled frame of a crawler at ``base`` (unknown cells stay unknown)."""
    if base.level:
        return current
    xs, ys = current.grid.centres()

    def sample(x: FloatArray, y: FloatArray) -> FloatArray:
        return current.grid.sample(current.heights, np.stack([x, y], axis=-1), fill=np.nan)

    heights = _levelled(xs, ys, sample, base, current.heights)
    return HeightMap(current.grid, heights, None if current.variance is None else current.variance.copy())


def levelled_function(target: HeightFunction, base: BasePose) -> HeightFunction:
    """``z = f(x, y)`` re-expressed in the levelled frame of a crawler at ``base``."""
    if base.level:
        return target
    return lambda x, y: _levelled(np.asarray(x, dtype=float), np.asarray(y, dtype=float), target, base)
