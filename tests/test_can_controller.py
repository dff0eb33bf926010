"""The valve controller's logic with injected times: watchdog, arming, latching, e-stop, per-frame checks."""

from __future__ import annotations

import can
import numpy as np
import pytest

from earthcut.backends.can.codec import Codec, crc8
from earthcut.backends.can.controller import ValveController
from earthcut.backends.can.protocol import ExecState, VcFault, VcState, pilot_signals

DT = 0.01


class Executive:
    """Sends well-formed frames to a controller at given times."""

    def __init__(self, controller: ValveController):
        self.c = controller
        self.codec = controller.codec
        self.counters = {"VALVE_CMD_1": 0, "VALVE_CMD_2": 0, "HEARTBEAT": 0}

    def send(self, name: str, signals: dict, now: float) -> can.Message:
        msg = self.codec.encode(name, signals, self.counters[name])
        self.counters[name] = (self.counters[name] + 1) % 16
        self.c.on_frame(msg, now)
        return msg

    def valves(self, pilot, now: float, mode: int = 1) -> None:
        for frame, signals in pilot_signals(np.asarray(pilot, float)).items():
            self.send(frame, {**signals, "Mode": mode}, now)

    def heartbeat(self, state: ExecState, now: float, estop: int = 0) -> None:
        self.send("HEARTBEAT", {"State": int(state), "EstopRequest": estop, "DryRun": 0, "MissionId": 1}, now)

    def run(self, t0: float, t1: float, pilot=None, state: ExecState = ExecState.ACTIVE) -> float:
        """Valve frames every 10 ms, heartbeat every 50 ms, controller cycle after each; returns the end time."""
        t = t0
        pilot = np.zeros((4, 2)) if pilot is None else pilot
        while t < t1 - 1e-9:
            self.valves(pilot, t)
            if round(t / DT) % 5 == 0:
                self.heartbeat(state, t)
            self.c.update(t)
            t = round(t + DT, 6)
        return t

    def arm(self, t: float = 0.0) -> float:
        t = self.run(t, t + 0.1, state=ExecState.STANDBY)
        t = self.run(t, t + 0.1, state=ExecState.ARM_REQUEST)
        assert self.c.state == VcState.ARMED, (self.c.state, self.c.fault)
        return t


@pytest.fixture
def rig():
    controller = ValveController(Codec())
    return controller, Executive(controller)


BOOM_UP = np.array([[0, 0], [20.0, 0], [0, 0], [0, 0]])


def test_arms_only_through_the_sequence(rig):
    c, ex = rig
    t = ex.run(0.0, 0.3, state=ExecState.ARM_REQUEST)  # asking without STANDBY first: no
    assert c.state == VcState.STANDBY
    t = ex.run(t, t + 0.1, state=ExecState.STANDBY)
    t = ex.run(t, t + 0.1, pilot=BOOM_UP, state=ExecState.ARM_REQUEST)  # not neutral: no
    assert c.state == VcState.STANDBY and c.fault == VcFault.NOT_NEUTRAL_AT_ARMING
    ex.run(t, t + 0.1, state=ExecState.ARM_REQUEST)
    assert c.state == VcState.ARMED and c.pilot_supply


def test_armed_controller_passes_the_pilot_pressures(rig):
    c, ex = rig
    t = ex.arm()
    ex.run(t, t + 0.05, pilot=BOOM_UP)
    np.testing.assert_allclose(c.output(), BOOM_UP)
    ex.valves(BOOM_UP, t + 0.05, mode=0)  # mode neutral: neutral although the pressures say otherwise
    np.testing.assert_allclose(c.update(t + 0.05), 0.0)


@pytest.mark.parametrize("silence", [0.099, 0.100])
def test_watchdog_trips_at_100_ms_and_not_before(rig, silence):
    c, ex = rig
    t = ex.arm()
    t_last = ex.run(t, t + 0.1, pilot=BOOM_UP) - DT  # the last valid command went at t_last
    ex.heartbeat(ExecState.ACTIVE, t_last + 0.05)  # the heartbeat alone keeps nothing alive
    out = c.update(t_last + silence)
    if silence < 0.1:
        assert c.state == VcState.ARMED
        np.testing.assert_allclose(out, BOOM_UP)
    else:
        assert c.state == VcState.TIMEOUT and c.fault == VcFault.COMMAND_TIMEOUT
        np.testing.assert_allclose(out, 0.0)
        assert not c.pilot_supply


def test_a_timeout_is_latched_until_an_explicit_re_arm(rig):
    c, ex = rig
    t = ex.arm()
    c.update(t + 0.2)
    assert c.state == VcState.TIMEOUT
    t = ex.run(t + 0.2, t + 0.5, state=ExecState.ACTIVE)  # commands again: still latched
    assert c.state == VcState.TIMEOUT and np.all(c.output() == 0.0)
    t = ex.run(t, t + 0.2, state=ExecState.ARM_REQUEST)  # asking again without the STANDBY edge: still latched
    assert c.state == VcState.TIMEOUT
    ex.arm(t)


def test_heartbeat_timeout(rig):
    c, ex = rig
    t = ex.arm()
    t_hb = t - DT
    while t < t_hb + 0.2:
        ex.valves(np.zeros((4, 2)), t)
        c.update(t)
        if c.state != VcState.ARMED:
            break
        t = round(t + DT, 6)
    assert c.state == VcState.TIMEOUT and c.fault == VcFault.HEARTBEAT_TIMEOUT
    assert t - t_hb <= 0.15 + DT


def test_estop_request_cuts_the_pilot_supply_at_once(rig):
    c, ex = rig
    t = ex.arm()
    ex.run(t, t + 0.05, pilot=BOOM_UP)
    ex.heartbeat(ExecState.ACTIVE, t + 0.05, estop=1)
    assert c.state == VcState.ESTOP and not c.pilot_supply  # on receipt, before the next cycle
    np.testing.assert_allclose(c.output(), 0.0)


def test_both_ports_of_one_spool_latch_a_fault(rig):
    c, ex = rig
    t = ex.arm()
    both = np.array([[0, 0], [20.0, 5.0], [0, 0], [0, 0]])
    ex.valves(both, t)
    assert c.state == VcState.FAULT and c.fault == VcFault.BOTH_PORTS
    np.testing.assert_allclose(c.update(t), 0.0)


def test_invalid_frames_are_discarded_and_the_watchdog_ends_it(rig):
    """Corrupt (CRC), frozen (counter) and out-of-range command frames never reach the valves."""
    c, ex = rig
    t = ex.arm()
    ex.run(t, t + 0.05, pilot=BOOM_UP)
    t += 0.05
    good = ex.codec.encode("VALVE_CMD_1", {**pilot_signals(BOOM_UP * 1.5)["VALVE_CMD_1"], "Mode": 1},
                           ex.counters["VALVE_CMD_1"])
    corrupt = bytearray(good.data)
    corrupt[0] ^= 0x10
    message = ex.codec.db.get_message_by_name("VALVE_CMD_1")
    beyond = bytearray(message.encode({"BoomUp": 40.9, "BoomDown": 0, "StickIn": 0, "StickOut": 0, "Mode": 1,
                                       "Counter": ex.counters["VALVE_CMD_1"], "CRC": 0}, strict=False))
    beyond[7] = crc8(message.frame_id, beyond[:7])
    c.on_frame(can.Message(arbitration_id=good.arbitration_id, is_extended_id=True, data=corrupt), t)
    c.on_frame(can.Message(arbitration_id=good.arbitration_id, is_extended_id=True, data=beyond), t)
    frozen = ex.codec.encode("VALVE_CMD_1", {**pilot_signals(BOOM_UP * 1.5)["VALVE_CMD_1"], "Mode": 1},
                             ex.counters["VALVE_CMD_1"] - 1)  # the counter of the last good one again
    c.on_frame(frozen, t)
    assert c.rejected == 3
    np.testing.assert_allclose(c.update(t), BOOM_UP)  # the last valid command, not the rejected ones
    ex.heartbeat(ExecState.ACTIVE, t + 0.05)
    c.update(t + 0.1)
    assert c.state == VcState.TIMEOUT and c.fault in (VcFault.BAD_COUNTER, VcFault.OUT_OF_RANGE, VcFault.BAD_CRC)


@pytest.mark.parametrize("switch", ["manual_override", "auto_enable"])
def test_the_operator_takes_over(rig, switch):
    c, ex = rig
    t = ex.arm()
    ex.run(t, t + 0.05, pilot=BOOM_UP)
    setattr(c, switch, switch == "manual_override")  # a joystick moved / automation switched off
    np.testing.assert_allclose(c.update(t + 0.05), 0.0)
    assert c.state == VcState.FAULT
    assert c.fault == (VcFault.MANUAL_OVERRIDE if switch == "manual_override" else VcFault.AUTO_ENABLE_OFF)
