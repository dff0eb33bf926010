"""Whether a set of board views constrains the intrinsics: the spread of the board's orientations.

Zhang's method needs the board at different orientations: with every view parallel
(the board only moved, never turned) the focal length and the board's distance trade off
and the solution is a guess. The board's normal is found in each view from the nominal
intrinsics (``cv2.solvePnP``: a few per cent of focal error barely moves a normal), and
its spread measured about the two axes across the mean normal; the weaker axis must
reach :data:`MIN_SPREAD_DEG`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.lazy import lazy_module

from .board import BoardSpec
from .lens import Lens

cv2 = lazy_module("cv2")

FloatArray = NDArray[np.float64]

MIN_SPREAD_DEG = 5.0  # 1-sigma spread of the board's normal about its weaker axis


@dataclass(frozen=True)
class Spread:
    """1-sigma spread [deg] of the board normals about the strong and the weak axis, and the weak axis
    (a unit vector in the camera's optical frame, across the mean normal)."""

    strong_deg: float
    weak_deg: float
    weak_axis: FloatArray


def board_normals(corners: Sequence[FloatArray], board: BoardSpec, nominal: Lens) -> FloatArray:
    """Unit normals ``(views, 3)`` of the board in the camera's optical frame, one per view."""
    objects = board.object_points().astype(np.float32)
    normals = []
    for uv in corners:
        ok, rvec, _ = cv2.solvePnP(objects, np.asarray(uv, np.float32), nominal.matrix(), nominal.coefficients())
        rotation, _ = cv2.Rodrigues(rvec)
        normals.append(rotation[:, 2])
    return np.asarray(normals, dtype=float)


def orientation_spread(normals: FloatArray) -> Spread:
    """How far the normals turn about the two axes across their mean."""
    mean = normals.mean(axis=0)
    mean /= np.linalg.norm(mean)
    # a basis across the mean normal; the normals' components in it are the tilts (radians, small-angle)
    helper = np.array([1.0, 0.0, 0.0]) if abs(mean[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(mean, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(mean, e1)
    tilts = np.stack([normals @ e1, normals @ e2], axis=-1)
    values, vectors = np.linalg.eigh(np.cov(tilts.T) if len(normals) > 1 else np.zeros((2, 2)))
    weak, strong = (math.degrees(math.asin(min(math.sqrt(max(v, 0.0)), 1.0))) for v in values)
    # a tilt along e_k turns the board about the axis mean x e_k: the weak axis of rotation
    direction = vectors[0, 0] * e1 + vectors[1, 0] * e2
    return Spread(strong, weak, np.cross(mean, direction))


def conditioning_problem(spread: Spread, minimum: float = MIN_SPREAD_DEG) -> str | None:
    """A sentence on what is wrong with the orientations, or None when they are spread enough."""
    if spread.weak_deg >= minimum:
        return None
    if spread.strong_deg < minimum:
        return (f"the board faced the camera the same way in every view (its tilt varies by only "
                f"{spread.strong_deg:.1f} deg): Zhang's method cannot tell the focal length from the distance. "
                f"Tilt the board by 20-40 deg toward and away from the camera and to the left and right "
                f"(at least {minimum:.0f} deg of spread about both axes is needed)")
    axis = spread.weak_axis
    which = "the image's horizontal axis (toward/away)" if abs(axis[0]) >= abs(axis[1]) else \
        "the image's vertical axis (left/right)"
    return (f"the board was tilted about one axis only (spread {spread.strong_deg:.1f} deg about one axis, "
            f"{spread.weak_deg:.1f} deg about {which}): add views tilted 20-40 deg about {which}")


__all__ = ["MIN_SPREAD_DEG", "Spread", "board_normals", "conditioning_problem", "orientation_spread"]
