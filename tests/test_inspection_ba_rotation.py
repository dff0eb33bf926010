"""Rotation vectors and the small numerical pieces of the BA solvers, against scipy and finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from earthcut.plugins.inspection.ba.robust import huber_rho, huber_weights, robust_cost
from earthcut.plugins.inspection.ba.rotation import (exp_so3, hat, left_jacobian, log_so3, right_jacobian,
                                                     right_jacobian_inverse, rotate_jacobian, vee)
from earthcut.plugins.inspection.ba.schur import inverse_sym3, summing_matrix

RNG = np.random.default_rng(7)


def rotation_vectors() -> np.ndarray:
    """Random vectors of every size the solvers meet: zero, tiny, small, large, and just below pi."""
    axes = RNG.standard_normal((60, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([[0.0, 1e-12, 1e-9, 1e-6, 5e-5, 2e-4], RNG.uniform(1e-3, 0.1, 18),
                             RNG.uniform(0.1, 3.0, 30), np.pi - np.array([1e-2, 1e-3, 5e-4, 1e-5, 1e-7, 0.0])])
    return axes * angles[:, None]


def test_hat_and_vee():
    w, v = RNG.standard_normal((10, 3)), RNG.standard_normal((10, 3))
    assert np.allclose(np.einsum("nij,nj->ni", hat(w), v), np.cross(w, v))
    assert np.allclose(vee(hat(w)), w)


def test_exp_matches_scipy():
    w = rotation_vectors()
    assert np.allclose(exp_so3(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-14, rtol=0)
    assert exp_so3(np.zeros(3)).shape == (3, 3)


def test_log_matches_scipy_and_inverts_exp():
    w = rotation_vectors()
    r = Rotation.from_rotvec(w).as_matrix()
    got = log_so3(r)
    expected = Rotation.from_matrix(r).as_rotvec()
    below_pi = np.linalg.norm(w, axis=1) < np.pi - 1e-6
    assert np.allclose(got[below_pi], expected[below_pi], atol=1e-10, rtol=0)
    assert np.allclose(got[below_pi], w[below_pi], atol=1e-10, rtol=0)
    # at pi the sign of the axis is free: both give the same rotation
    assert np.allclose(exp_so3(got), r, atol=1e-10)
    assert np.all(np.linalg.norm(got, axis=1) <= np.pi + 1e-12)


def test_log_of_random_rotations():
    r = Rotation.random(200, random_state=3).as_matrix()
    assert np.allclose(exp_so3(log_so3(r)), r, atol=1e-12)


def _numeric(fn, w: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Columns ``(fn(w + h e_i) - fn(w - h e_i)) / 2h``."""
    cols = [(fn(w + h * e) - fn(w - h * e)) / (2 * h) for e in np.eye(3)]
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("w", [np.zeros(3), np.array([1e-7, -2e-7, 5e-8]), np.array([0.01, -0.02, 0.005]),
                               np.array([0.4, -1.1, 0.7]), np.array([2.0, 1.0, -1.5])])
def test_right_and_left_jacobians_by_finite_differences(w):
    r = exp_so3(w)
    # Exp(w + dw) ~ Exp(w) Exp(Jr dw)  and  Exp(w + dw) ~ Exp(Jl dw) Exp(w)
    jr = _numeric(lambda x: log_so3(r.T @ exp_so3(x)), w)
    jl = _numeric(lambda x: log_so3(exp_so3(x) @ r.T), w)
    assert np.allclose(right_jacobian(w), jr, atol=1e-8)
    assert np.allclose(left_jacobian(w), jl, atol=1e-8)
    assert np.allclose(right_jacobian_inverse(w) @ right_jacobian(w), np.eye(3), atol=1e-12)


def test_jacobians_are_batched():
    w = rotation_vectors()[:-6]  # away from pi, where Jr^-1 is singular
    jr = right_jacobian(w)
    assert jr.shape == (len(w), 3, 3)
    assert np.allclose(jr, np.stack([right_jacobian(x) for x in w]))
    assert np.allclose(right_jacobian_inverse(w) @ jr, np.eye(3), atol=1e-9)


def test_rotate_jacobian_by_finite_differences():
    w, x = np.array([0.3, -0.2, 0.9]), np.array([1.0, -2.0, 0.5])
    numeric = _numeric(lambda v: exp_so3(v) @ x, w)
    assert np.allclose(rotate_jacobian(w, x), numeric, atol=1e-8)


def test_huber_cost_and_weights():
    k = 2.0
    r = np.array([0.0, 1.0, 2.0, 3.0, 20.0])
    s = r * r
    assert np.allclose(huber_rho(s, k), [0.0, 1.0, 4.0, 2 * k * 3 - k * k, 2 * k * 20 - k * k])
    assert np.allclose(huber_weights(s, k), [1.0, 1.0, 1.0, k / 3.0, k / 20.0])
    h = 1e-6  # the weight is d rho / d s
    assert np.allclose((huber_rho(s[1:] + h, k) - huber_rho(s[1:] - h, k)) / (2 * h), huber_weights(s[1:], k))
    assert robust_cost(s, None) == pytest.approx(0.5 * s.sum())
    assert np.all(huber_weights(s, None) == 1.0)


def test_inverse_sym3_and_summing_matrix():
    a = RNG.standard_normal((50, 3, 3))
    spd = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(3)
    assert np.allclose(inverse_sym3(spd), np.linalg.inv(spd), rtol=1e-9, atol=1e-9)
    index = np.array([2, 0, 2, 1, 2])
    values = np.arange(10.0).reshape(5, 2)
    assert np.allclose(summing_matrix(index, 4) @ values, [[2, 3], [6, 7], [12, 15], [0, 0]])
