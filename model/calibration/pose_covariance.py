"""How well one view fixes the board's pose: the 6 x 6 covariance of its rotation and its centre, from its corners.

A board's pose from its corners is known unevenly: its centre to a fraction of a millimetre across the
line of sight and somewhat less along it, its rotation about the line of sight well, and its tilt
about the two axes across it loosely - the more so the more squarely it faces the camera (a board
tilted 20 deg at 3.5 m: 0.05-0.1 deg; one tilted 35 deg: ~0.02 deg). The sweeps' fits weigh each
epoch by this covariance, so a square-on view counts as little as it fixes. It is the Gauss-Newton
covariance of the reprojection: ``sigma_px^2 (J^T J)^-1`` with ``J`` the corners' image motion per
small turn ``w`` of the board about its centre (in the camera frame) and per shift ``d`` of the centre
(the pinhole's derivatives; the distortion changes them by a few per cent).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform

from .board import BoardSpec
from .lens import Lens

FloatArray = NDArray[np.float64]


def pose_covariance(pose: Transform, board: BoardSpec, lens: Lens, sigma_px: float) -> FloatArray:
    """Covariance (6, 6) of ``(w, d)``: a turn [rad] of the board about its centre and a shift [m] of the centre,
    both in the camera's frame, for the board at ``pose`` (board -> camera) seen with ``sigma_px`` corner noise."""
    points = pose.apply(board.object_points())  # (N, 3) camera frame
    centre = pose.apply(board.centre())
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    zeros = np.zeros_like(z)
    # d(u, v)/d(point): the pinhole's, (N, 2, 3)
    project = np.stack([np.stack([lens.fx / z, zeros, -lens.fx * x / z ** 2], axis=-1),
                        np.stack([zeros, lens.fy / z, -lens.fy * y / z ** 2], axis=-1)], axis=-2)
    r = points - centre
    skew = np.zeros(points.shape + (3,))  # d(point)/dw = -[r]x
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = r[:, 2], -r[:, 1], r[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = -r[:, 2], r[:, 1], -r[:, 0]
    motion = np.concatenate([skew, np.broadcast_to(np.eye(3), points.shape + (3,))], axis=-1)  # (N, 3, 6)
    jac = np.einsum("nij,njk->nik", project, motion).reshape(-1, 6)
    return sigma_px ** 2 * np.linalg.inv(jac.T @ jac)


def frame_covariance(covariance: FloatArray, rotation: FloatArray) -> FloatArray:
    """A ``(w, d)`` covariance carried into another frame (``rotation``: that frame <- this one)."""
    block = np.zeros((6, 6))
    block[:3, :3] = block[3:, 3:] = rotation
    return block @ covariance @ block.T


__all__ = ["frame_covariance", "pose_covariance"]
