"""Each fault the emulator injects ends with the valves neutral and a reported reason, within its deadline.

Detection is the backend's, from what arrives on the bus; "neutral" is what the
emulated valves really get (the pilot pressures the controller applies). Times are
machine times on the lockstep clock: 10 ms control steps.
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.backends.can import faults as F
from earthcut.backends.can.protocol import VcState

from can_rig import inject, make_rig, step_until

MOVING = np.array([0.2, 0.05, -0.1, 0.15])  # every spool open
STEP = 0.01

#: kind, frames, direction, expected code, source, detection deadline [s] (from the injection)
CASES = [
    ("drop", ("IMU_BOOM",), "tx", F.FAULT_CAN_DEADLINE, "IMU_BOOM", 0.03 + 2 * STEP),
    ("freeze", ("SWING",), "tx", F.FAULT_CAN_COUNTER, "SWING", 0.01 + 2 * STEP),
    ("corrupt", ("PRESSURE_1",), "tx", F.FAULT_CAN_CRC, "PRESSURE_1", 0.02 + 2 * STEP),
    ("delay", ("IMU_STICK",), "tx", F.FAULT_CAN_DEADLINE, "IMU_STICK", 0.03 + 2 * STEP),
    ("out_of_range", ("IMU_BUCKET",), "tx", F.FAULT_CAN_RANGE, "IMU_BUCKET", 0.01 + 2 * STEP),
    ("dead_sensor", ("POSITION",), "tx", F.FAULT_CAN_DEADLINE, "POSITION", 0.15 + 2 * STEP),
    ("dead_sensor", ("IMU_CABIN",), "tx", F.FAULT_CAN_DEADLINE, "IMU_CABIN", 0.15 + 2 * STEP),
    ("bus_off", (), "tx", F.FAULT_CAN_DEADLINE, None, 0.03 + 2 * STEP),
    ("drop", ("VALVE_CMD_1",), "rx", F.FAULT_CAN_CONTROLLER, "valve_controller", 0.10 + 0.02 + 2 * STEP),
    ("corrupt", ("HEARTBEAT",), "rx", F.FAULT_CAN_CONTROLLER, "valve_controller", 0.15 + 0.02 + 2 * STEP),
    ("freeze", ("VALVE_CMD_2",), "rx", F.FAULT_CAN_CONTROLLER, "valve_controller", 0.10 + 0.02 + 2 * STEP),
]


@pytest.fixture
def moving_rig(machine):
    rig = make_rig(machine)
    assert rig.backend.io.expect_armed, rig.backend.faults()
    rig.drive(MOVING, 0.5, tick=STEP)
    assert np.all(rig.emulator.applied.max(axis=1) > 0.0)  # every spool open before the fault
    yield rig
    rig.close()


@pytest.mark.parametrize("kind, frames, direction, code, source, deadline", CASES,
                         ids=[f"{c[0]}-{c[2]}-{'+'.join(c[1]) or 'all'}" for c in CASES])
def test_injected_fault_ends_neutral_with_a_reason(moving_rig, kind, frames, direction, code, source, deadline):
    rig = moving_rig
    t0 = inject(rig, kind, frames, direction)
    t_fault = step_until(rig, lambda: any(f.code == code for f in rig.backend.faults()), 1.0, MOVING)
    assert t_fault is not None, rig.backend.faults()
    fault = next(f for f in rig.backend.faults() if f.code == code)
    assert source is None or fault.source == source, fault
    assert fault.time - t0 <= deadline + 1e-9, (fault, t0)
    t_neutral = step_until(rig, lambda: not rig.emulator.applied.any(), 0.2, MOVING) if rig.emulator.applied.any() \
        else rig.backend.now()
    # off the bus the controller hears nothing more: its own watchdog makes it neutral
    neutral_deadline = 0.1 + 2 * STEP if kind == "bus_off" else deadline + 2 * STEP
    assert t_neutral is not None and t_neutral - t0 <= neutral_deadline + 1e-9, (t_neutral, t0)
    assert rig.backend.estopped
    step_until(rig, lambda: False, 0.5, MOVING)  # and it stays neutral, whatever the executive still sends
    assert not rig.emulator.applied.any()
    assert np.abs(rig.sim.true_state().q_rate).max() < 0.01  # the machine stopped (the swing at its deceleration)
    # the report's figure: from the fault to the controller's status confirming the pilot supply cut
    (ms,) = [m for f, m in zip(rig.backend.faults(), rig.backend.neutral_after_ms()) if f is fault]
    if kind == "bus_off":
        assert ms is None  # nothing can confirm it from a controller that is off the bus (its watchdog does it)
    else:
        assert ms is not None and ms <= 20.0 + 2 * STEP * 1e3 + 1e-6


def test_injection_before_the_deadline_is_not_yet_a_fault(moving_rig):
    """A sensor that misses two periods is not a fault; the third makes it one."""
    rig = moving_rig
    inject(rig, "drop", ("IMU_BOOM",), duration_s=0.02)  # two frames lost
    step_until(rig, lambda: False, 0.1, MOVING)
    assert not rig.backend.faults() and rig.emulator.applied.any()


def test_estop_cuts_the_pilot_supply_within_a_cycle(moving_rig):
    rig = moving_rig
    t0 = rig.backend.now()
    rig.backend.estop("operator")
    t = step_until(rig, lambda: rig.emulator.controller.state == VcState.ESTOP, 0.1, MOVING)
    assert t is not None and t - t0 <= 2 * STEP + 1e-9
    assert not rig.emulator.controller.pilot_supply and not rig.emulator.applied.any()
    assert rig.backend.faults()[0].code == F.FAULT_ESTOP
