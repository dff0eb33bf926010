"""The sim's valve-level hydraulics: pilot pressure -> spool (deadband, hysteresis, lag) -> flow."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.valves import ValveBank, ValveParameters

VMAX = np.array([1.0, 0.25, 0.35, 0.42])
PARAMS = ValveParameters(deadband_extend=(6.0, 6.5, 6.0, 5.5), deadband_retract=(6.0, 7.0, 6.5, 6.0),
                         full_bar=(34.0,) * 4, hysteresis_bar=(1.0,) * 4, metering_exponent=(1.3,) * 4)


def expected_opening(p_eff: float, crack: float, full: float = 34.0, exponent: float = 1.3) -> float:
    """The metering curve written out for one port (independent of the code's vectorised form)."""
    if p_eff <= crack:
        return 0.0
    return min((p_eff - crack) / (full - crack), 1.0) ** exponent


def settle(bank: ValveBank, pilot: np.ndarray, seconds: float = 1.5) -> np.ndarray:
    for _ in range(int(seconds / bank.dt)):
        out = bank.step(pilot)
    return out


def boom_pilot(a: float, b: float = 0.0) -> np.ndarray:
    p = np.zeros((4, 2))
    p[1] = a, b
    return p


def test_no_flow_inside_the_deadband_and_the_curve_above_it():
    bank = ValveBank(VMAX, 0.01, 0.08, PARAMS)
    assert settle(bank, boom_pilot(6.9))[1] == 0.0  # rising: crack 6.5 + half the 1 bar band
    bank.reset()
    for p in (10.0, 20.0, 30.0):
        bank.reset()
        speed = settle(bank, boom_pilot(p))[1]
        assert speed == pytest.approx(0.25 * expected_opening(p - 0.5, 6.5), rel=1e-6)
    bank.reset()
    speed = settle(bank, boom_pilot(0.0, 20.0))[1]  # the other port, its own crack
    assert speed == pytest.approx(-0.25 * expected_opening(20.0 - 0.5, 7.0), rel=1e-6)


def test_hysteresis_falling_branch_lies_a_band_lower():
    bank = ValveBank(VMAX, 0.01, 0.08, PARAMS)
    rising = settle(bank, boom_pilot(20.0))[1]
    settle(bank, boom_pilot(40.0))
    falling = settle(bank, boom_pilot(20.0))[1]
    assert falling == pytest.approx(0.25 * expected_opening(20.5, 6.5), rel=1e-6)
    assert falling > rising
    settle(bank, boom_pilot(20.4))  # within the band: the spool does not move
    assert bank.opening[1] == pytest.approx(falling / 0.25, rel=1e-6)


def test_spool_lag_is_first_order():
    bank = ValveBank(VMAX, 0.001, 0.08, PARAMS)
    final = 0.25 * expected_opening(29.5, 6.5)
    for _ in range(80):
        out = bank.step(boom_pilot(30.0))
    assert out[1] == pytest.approx(final * (1 - math.exp(-1)), rel=0.02)


def test_velocity_mode_inverse_lands_on_the_reference_both_ways():
    """References up and down through the hysteresis band: the spools settle exactly where asked."""
    bank = ValveBank(VMAX, 0.01, 0.08, PARAMS)
    for ref in (0.1, 0.2, 0.05, -0.1, -0.22, 0.0, 0.15, 0.149):
        u = np.array([0.5, ref, -ref, ref * 0.5])
        for _ in range(150):
            out = bank.step(bank.pilot_for(u))
        np.testing.assert_allclose(out, u, atol=1e-6)
        assert np.all(bank.pilot.min(axis=1) == 0.0)  # never both ports of one spool


def test_command_pilot_drives_the_simulated_arm(machine):
    b = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(repose_rate=0.0), seed=0)
    b.start()
    b.place_arm(machine.kinematics.ik_one(7.0, 3.0, math.radians(-90.0)))
    b.command_pilot(boom_pilot(5.0))  # inside the deadband
    b.advance(0.5)
    assert abs(b.true_state().q_rate[1]) < 1e-6
    b.command_pilot(boom_pilot(40.0))
    b.advance(0.8)
    assert b.true_state().q_rate[1] == pytest.approx(machine.hydraulics.velocity_max[1], rel=0.01)
    b.estop("test")  # the pilot supply is cut: neutral whatever the controller still commands
    b.advance(0.8)
    assert abs(b.true_state().q_rate[1]) < 1e-4
    b.close()
