"""Speed ramps from and to rest in time allocation, against hand-worked trapezoids and triangles."""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model.trajectory import Trajectory
from earthcut.plugins.planning.time_allocation import with_ramps

ACCEL = np.array([0.5, 1.0, 1.0, 1.0])


def _velocity_and_acceleration(trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    v = np.diff(trajectory.q, axis=0) / np.diff(trajectory.t)[:, None]
    mid = 0.5 * (trajectory.t[1:] + trajectory.t[:-1])
    padded = np.concatenate([np.zeros((1, 4)), v, np.zeros((1, 4))])  # at rest before and after
    times = np.concatenate([[trajectory.t[0]], mid, [trajectory.t[-1]]])
    return v, np.diff(padded, axis=0) / np.diff(times)[:, None]


def test_a_long_swing_gets_a_trapezoid_one_ramp_time_longer():
    # 1.5 rad at 0.5 rad/s (3 s); at 0.5 rad/s^2 full speed takes 1 s: 4 s in all, path unchanged
    nominal = Trajectory(np.array([0.0, 1.0, 3.0]), np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [1.5, 0, 0, 0.0]]))
    ramped = with_ramps(nominal, ACCEL)
    assert ramped.duration == pytest.approx(4.0)
    assert np.allclose(ramped.q[[0, -1]], nominal.q[[0, -1]])
    v, a = _velocity_and_acceleration(ramped)
    assert np.abs(v[:, 0]).max() <= 0.5 + 1e-9
    assert np.abs(a[:, 0]).max() <= 0.5 * (1 + 1e-6)  # trapezoid: the ramps at exactly the limit
    assert ramped.sample(2.0)[0] == pytest.approx(0.75)  # half way in time is half way along (symmetric)


def test_a_short_move_gets_a_triangle():
    # 0.1 rad at 0.5 rad/s would take 0.2 s; accelerating at 0.5 rad/s^2 for half the way and braking for the
    # other half: 0.05 = 0.5 * 0.5 * t^2 each, t = sqrt(0.2): 2 sqrt(0.2) s in all
    nominal = Trajectory(np.array([0.0, 0.2]), np.array([[0, 0, 0, 0], [0.1, 0, 0, 0.0]]))
    ramped = with_ramps(nominal, ACCEL)
    assert ramped.duration == pytest.approx(2.0 * np.sqrt(0.2))
    _, a = _velocity_and_acceleration(ramped)
    assert np.abs(a[:, 0]).max() <= 0.5 * (1 + 1e-6)


def test_without_added_knots_only_the_existing_knots_are_retimed():
    nominal = Trajectory(np.linspace(0.0, 3.0, 31), np.outer(np.linspace(0.0, 1.5, 31), [1.0, 0, 0, 0]))
    ramped = with_ramps(nominal, ACCEL, add_knots=False)
    assert len(ramped.t) == len(nominal.t) and np.array_equal(ramped.q, nominal.q)
    assert ramped.duration == pytest.approx(4.0)
