"""The simulated swing encoder: a repeatable error over the turn, the encoder's step, a little noise.

An absolute encoder reports the same value every time the cabin comes back to an angle (its
error is fixed by how it is mounted, not drawn afresh), in steps of its resolution, within its
nonlinearity of the truth; only the small electrical noise changes from reading to reading.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.backends.sim.proprioception import SwingEncoderModel
from earthcut.model.machine_file import SwingEncoder


def model(noise: float = 0.0, seed: int = 3) -> SwingEncoderModel:
    spec = SwingEncoder(resolution=0.088, nonlinearity=0.25, noise=noise)  # degrees, as in a machine file
    return SwingEncoderModel(spec, np.random.default_rng(seed))


def test_the_error_is_repeatable_quantised_and_within_the_nonlinearity():
    encoder = model()
    theta = np.radians(np.linspace(-180.0, 180.0, 3601))
    first = np.array([encoder.read(t, 0.0) for t in theta])
    again = np.array([encoder.read(t, 0.0) for t in theta[::-1]])[::-1]
    assert np.array_equal(first, again)  # back at an angle: the same reading
    step = math.radians(0.088)
    assert np.allclose(first / step, np.round(first / step), atol=1e-9)  # whole steps
    error = first - theta
    assert np.abs(error).max() <= math.radians(0.25) + step / 2 + 1e-12
    assert np.abs(error).max() >= math.radians(0.2)  # the once-per-turn error is there, not averaged away
    # slowly varying: over a 10 deg swing the error changes by at most nonlinearity * 10 deg (in rad) + a step
    window = int(10.0 / 0.1)
    change = np.abs(error[window:] - error[:-window]).max()
    assert change <= math.radians(0.25) * math.radians(10.0) + step + 1e-12


def test_noise_changes_readings_a_little_and_another_machine_has_its_own_error():
    noisy = model(noise=0.02)
    rng = np.random.default_rng(0)
    readings = np.array([noisy.read(0.3, float(rng.standard_normal())) for _ in range(2000)])
    assert 0.0 < readings.std() < math.radians(0.06)
    a = model(seed=1).read(0.3, 0.0) - 0.3
    b = model(seed=2).read(0.3, 0.0) - 0.3
    assert a != pytest.approx(b, abs=1e-6)


def test_the_effective_sigma_combines_noise_step_and_nonlinearity():
    spec = SwingEncoder(resolution=0.088, nonlinearity=0.25, noise=0.02)
    expected = math.radians(math.sqrt(0.02**2 + 0.088**2 / 12 + 0.25**2 / 2))
    assert spec.sigma == pytest.approx(expected)
