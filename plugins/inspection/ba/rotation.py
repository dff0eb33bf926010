"""Rotation vectors (Rodrigues / so(3)) and their Jacobians, batched over leading axes.

Bundle adjustment parametrises rotations by rotation vectors: BAL cameras store one,
and a pose correction is ``R_prior Exp(omega)``. The solvers need the exponential, the
logarithm and the right Jacobian ``Jr`` (``Exp(w + dw) ~ Exp(w) Exp(Jr(w) dw)``) in
closed form for many rotations at once; small angles use Taylor series so nothing
divides by zero.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_SMALL = 1e-4  # rad: below this the series are exact to double precision
_NEAR_PI = 1e-3  # rad from pi: the skew part no longer gives the axis accurately


def hat(w: ArrayLike) -> FloatArray:
    """Skew-symmetric matrices ``[w]x`` (``hat(w) @ v == cross(w, v)``), shape ``(..., 3, 3)``."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def vee(m: ArrayLike) -> FloatArray:
    """The vector of the skew part of ``m`` (inverse of :func:`hat` on skew matrices)."""
    m = np.asarray(m, dtype=float)
    return 0.5 * np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)


def _coefficients(theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``sin t / t``, ``(1 - cos t) / t^2`` and ``(t - sin t) / t^3``, series near zero."""
    small = theta < _SMALL
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(t) / t)
    b = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - np.cos(t)) / (t * t))
    c = np.where(small, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0, (t - np.sin(t)) / (t * t * t))
    return a, b, c


def exp_so3(w: ArrayLike) -> FloatArray:
    """Rotation matrices ``Exp(w) = I + a [w]x + b [w]x^2`` of rotation vectors ``(..., 3)``."""
    w = np.asarray(w, dtype=float)
    a, b, _ = _coefficients(np.linalg.norm(w, axis=-1))
    k = hat(w)
    return np.eye(3) + a[..., None, None] * k + b[..., None, None] * (k @ k)


def log_so3(r: ArrayLike) -> FloatArray:
    """Rotation vectors (angle in [0, pi]) of rotation matrices ``(..., 3, 3)``; inverse of :func:`exp_so3`."""
    r = np.asarray(r, dtype=float)
    v = vee(r)  # sin(theta) * axis
    s = np.linalg.norm(v, axis=-1)
    c = 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(s, c)
    small = theta < _SMALL
    factor = np.where(small, 1.0 + theta * theta / 6.0, theta / np.where(small, 1.0, s))
    w = factor[..., None] * v
    near_pi = theta > np.pi - _NEAR_PI
    if np.any(near_pi):  # axis from the symmetric part (1 - cos) a a^T, sign from the skew part
        rs, ts, vs, cs = r[near_pi], theta[near_pi], v[near_pi], c[near_pi]
        m = 0.5 * (rs + np.swapaxes(rs, -1, -2)) - cs[:, None, None] * np.eye(3)
        i = np.argmax(np.diagonal(m, axis1=-2, axis2=-1), axis=-1)
        rows = np.arange(len(i))
        axis = m[rows, :, i] / np.sqrt(np.maximum(m[rows, i, i] * (1.0 - cs), 1e-300))[:, None]
        sign = np.where(np.einsum("ni,ni->n", axis, vs) < 0.0, -1.0, 1.0)
        w[near_pi] = (sign * ts)[:, None] * axis
    return w


def right_jacobian(w: ArrayLike) -> FloatArray:
    """``Jr(w) = I - b [w]x + c [w]x^2``: ``Exp(w + dw) ~ Exp(w) Exp(Jr(w) dw)``."""
    w = np.asarray(w, dtype=float)
    _, b, c = _coefficients(np.linalg.norm(w, axis=-1))
    k = hat(w)
    return np.eye(3) - b[..., None, None] * k + c[..., None, None] * (k @ k)


def left_jacobian(w: ArrayLike) -> FloatArray:
    """``Jl(w) = Jr(-w)``: ``Exp(w + dw) ~ Exp(Jl(w) dw) Exp(w)``."""
    return right_jacobian(-np.asarray(w, dtype=float))


def right_jacobian_inverse(w: ArrayLike) -> FloatArray:
    """``Jr(w)^-1 = I + [w]x / 2 + d [w]x^2`` with ``d = 1/t^2 - (1 + cos t) / (2 t sin t)``."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1)
    small = theta < _SMALL
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    d = np.where(small, 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0,
                 1.0 / (t * t) - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)))
    k = hat(w)
    return np.eye(3) + 0.5 * k + d[..., None, None] * (k @ k)


def rotate_jacobian(w: ArrayLike, points: ArrayLike) -> FloatArray:
    """``d(Exp(w) X) / dw = -Exp(w) [X]x Jr(w)``, shape ``(..., 3, 3)`` (broadcast over w and X)."""
    w = np.asarray(w, dtype=float)
    return -exp_so3(w) @ hat(points) @ right_jacobian(w)


__all__ = ["exp_so3", "hat", "left_jacobian", "log_so3", "right_jacobian", "right_jacobian_inverse",
           "rotate_jacobian", "vee"]
