"""The valve calibration identifies the sim's valves from step tests alone, and the shipped table is its output.

The plant the calibration sees is wrapped so that only ``command_pilot``, ``advance``,
``state`` and ``now`` exist: it cannot read the valve parameters it is meant to find.
The sim's valves get parameters unlike the defaults, so a table that matched only the
defaults would fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.backends.can.calibration import TEST_POSES, Calibrator, calibration_plant, spring_crack
from earthcut.backends.can.valve_table import ACTUATORS, DEFAULT_TABLE, DIRECTIONS, PilotMap, ValveTable

from can_rig import make_rig

VALVES = {"deadband_extend": (7.5, 5.0, 8.0, 6.5), "deadband_retract": (5.5, 7.5, 6.0, 7.0),
          "full_bar": (32.0, 33.0, 35.0, 31.0), "hysteresis_bar": (1.6, 0.8, 1.2, 1.4),
          "metering_exponent": (1.5, 1.2, 1.4, 1.1)}
#: tolerances: crack (deadband) and hysteresis [bar], speeds [share of the top speed]
CRACK_TOL, HYST_TOL, SPEED_TOL = 0.35, 0.35, 0.02


class OnlyThePlant:
    """What a machine offers a commissioning engineer: pilot pressures in, measured state out."""

    def __init__(self, sim):
        self.command_pilot, self.advance, self.state, self.now = sim.command_pilot, sim.advance, sim.state, sim.now


def expected_speed(p_rising: np.ndarray, axis: int, port: int, vmax: float) -> np.ndarray:
    crack = VALVES["deadband_extend" if port == 0 else "deadband_retract"][axis]
    full, h, e = VALVES["full_bar"][axis], VALVES["hysteresis_bar"][axis], VALVES["metering_exponent"][axis]
    share = np.clip((p_rising - h / 2 - crack) / (full - crack), 0.0, 1.0)
    return vmax * share ** e


@pytest.mark.slow
def test_one_direction_crack_and_curve(machine):
    sim, prepare = calibration_plant(machine, VALVES)
    calibrator = Calibrator(OnlyThePlant(sim), machine, sim.dt, prepare)
    prepare(1)
    curve, top = calibrator.curve(1, -1.0)  # boom down
    vmax = machine.hydraulics.velocity_max[1]
    half_band = VALVES["hysteresis_bar"][1] / 2
    assert curve.crack_bar - half_band == pytest.approx(VALVES["deadband_retract"][1], abs=CRACK_TOL)
    np.testing.assert_allclose(curve.speed / vmax, expected_speed(curve.pressure_bar, 1, 1, vmax) / vmax,
                               atol=SPEED_TOL)
    sim.close()


@pytest.mark.slow
def test_full_calibration_matches_the_configured_valves(machine, tmp_path):
    sim, prepare = calibration_plant(machine, VALVES)
    table = Calibrator(OnlyThePlant(sim), machine, sim.dt, prepare).run(machine.name)
    sim.close()
    vmax = machine.hydraulics.velocity_max
    for axis, name in enumerate(ACTUATORS):
        assert table.hysteresis_bar[name] == pytest.approx(VALVES["hysteresis_bar"][axis], abs=HYST_TOL), name
        for port, d in enumerate(DIRECTIONS):
            configured = VALVES["deadband_extend" if port == 0 else "deadband_retract"][axis]
            assert spring_crack(table, name, d) == pytest.approx(configured, abs=CRACK_TOL), (name, d)
            c = table.curves[name][d]
            np.testing.assert_allclose(c.speed / vmax[axis],
                                       expected_speed(c.pressure_bar, axis, port, vmax[axis]) / vmax[axis],
                                       atol=SPEED_TOL, err_msg=f"{name} {d}")
    path = table.write(tmp_path / "valves.json")
    again = ValveTable.load(path)
    assert again.hysteresis_bar == pytest.approx(table.hysteresis_bar, abs=1e-3)


def test_shipped_table_is_the_default_sims_calibration():
    """The table the backend ships with: cracks near the sim's default deadbands (figures in backends/sim/valves.py)."""
    from earthcut.backends.sim.valves import ValveParameters

    table, params = ValveTable.load(DEFAULT_TABLE), ValveParameters()
    for axis, name in enumerate(ACTUATORS):
        assert spring_crack(table, name, "extend") == pytest.approx(params.deadband_extend[axis], abs=CRACK_TOL)
        assert spring_crack(table, name, "retract") == pytest.approx(params.deadband_retract[axis], abs=CRACK_TOL)


def test_pilot_map_inverts_the_table_and_compensates_hysteresis():
    table = ValveTable.load(DEFAULT_TABLE)
    pm = PilotMap(table)
    boom = table.curves["boom"]["extend"]
    v = 0.5 * float(boom.speed[-1])
    up = pm.pilot(np.array([0.0, v, 0.0, 0.0]))
    assert boom.speed_at(np.array([up[1, 0]]))[0] == pytest.approx(v, rel=1e-6)  # rising: on the table
    down = pm.pilot(np.array([0.0, 0.9 * v, 0.0, 0.0]))  # falling: a band lower than the table says
    rising_for = float(boom.pressure_for(np.array([0.9 * v]))[0])
    assert down[1, 0] == pytest.approx(rising_for - table.hysteresis_bar["boom"], abs=1e-9)
    assert pm.pilot(np.zeros(4)).max() == 0.0
    limited = pm.limit(np.array([0.0, 10.0, 0.0, 0.0]))  # beyond what the valve gives: scaled down
    assert limited[1] == pytest.approx(min(table.curves["boom"][d].speed[-1] for d in DIRECTIONS))


@pytest.mark.slow
def test_calibration_over_the_bus(machine):
    """Commissioning through the CAN backend (the emulated machine's valves, the frames' quantisation)."""
    rig = make_rig(machine, sim_config={"valves": VALVES})
    rig.sim.place_arm(np.asarray(TEST_POSES[1]))  # the operator puts the arm up
    calibrator = Calibrator(rig.backend, machine, 0.01)
    curve, _ = calibrator.curve(1, 1.0)  # boom up
    half_band = VALVES["hysteresis_bar"][1] / 2
    assert curve.crack_bar - half_band == pytest.approx(VALVES["deadband_extend"][1], abs=CRACK_TOL)
    vmax = machine.hydraulics.velocity_max[1]
    np.testing.assert_allclose(curve.speed / vmax, expected_speed(curve.pressure_bar, 1, 0, vmax) / vmax,
                               atol=SPEED_TOL)
    assert not rig.backend.faults()
    rig.close()
