"""The CAN backend against the emulated machine on a virtual bus: tracking, arming, freshness, dry run,
stop, e-stop, travel, sensors off the bus, send errors, and the real I/O thread on the wall clock."""

from __future__ import annotations

import math
import threading

import can
import numpy as np
import pytest

from earthcut.backends.can import faults as F
from earthcut.backends.can.backend import CanBackend
from earthcut.backends.can.emulator import Emulator
from earthcut.backends.can.protocol import VcState
from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model.frames import BasePose
from earthcut.model.messages import ActuatorCommand

from can_rig import StepClock, boom_rise, make_rig, step_until


def reference(t: float) -> np.ndarray:
    """A short velocity reference: every actuator, both directions."""
    return np.array([0.3 * math.sin(1.5 * t), 0.06 * math.sin(2.0 * t), -0.12 * math.cos(1.2 * t), 0.15 * math.sin(t)])


def test_tracks_a_velocity_reference_like_the_sim_itself(machine):
    """Backend -> bus -> controller -> valves (through the calibrated table) follows the sim's own velocity mode."""
    rig = make_rig(machine)
    assert rig.backend.io.expect_armed and rig.emulator.controller.state == VcState.ARMED
    direct = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(repose_rate=0.0), seed=0)
    direct.start()
    direct.place_arm(rig.sim.true_q)
    t0 = rig.backend.now()
    worst = np.zeros(4)
    for k in range(30):  # 3 s at the executive's 10 Hz
        u = reference(0.1 * k)
        rig.backend.command(ActuatorCommand(rig.backend.now(), u, 0.2))
        direct.command(ActuatorCommand(direct.now(), u, 0.2))
        rig.backend.advance(0.1)
        direct.advance(0.1)
        worst = np.maximum(worst, np.abs(rig.sim.true_q - direct.true_q))
    assert rig.backend.now() == pytest.approx(t0 + 3.0)
    assert not rig.backend.faults()
    # swing 1 deg, cylinders 1 cm over 3 s of a moving reference
    assert worst[0] < math.radians(1.0) and np.all(worst[1:] < 0.01), worst
    measured = rig.backend.state()
    assert np.abs(measured.q[1:] - rig.sim.true_q[1:]).max() < 0.01  # the decoded state is the machine's
    rig.close()
    direct.close()


def test_a_busy_control_loop_sends_neutral_but_is_no_fault(machine):
    """A planner that holds the control thread: past the freshness window the valve frames say neutral."""
    rig = make_rig(machine)
    rig.drive([0.0, 0.05, 0.0, 0.0], 0.5, tick=0.01)
    assert rig.emulator.applied[1, 0] > 0
    t0 = rig.backend.now()
    rig.backend.command(ActuatorCommand(t0, np.array([0.0, 0.05, 0.0, 0.0]), hold=1.0))  # a long hold, even
    rig.clock.wait_until(t0 + 0.04)  # time passes, the control thread is elsewhere
    assert rig.emulator.applied[1, 0] > 0  # within the 50 ms window
    rig.clock.wait_until(t0 + 0.08)
    assert not rig.emulator.applied.any()
    assert not rig.backend.faults() and rig.emulator.controller.state == VcState.ARMED
    rig.backend.advance(0.05)  # the overrun tick: no waiting
    rig.backend.command(ActuatorCommand(rig.backend.now(), np.array([0.0, 0.05, 0.0, 0.0]), 0.2))
    rig.backend.advance(0.05)
    assert rig.emulator.applied[1, 0] > 0  # back as soon as the loop is
    rig.close()


def test_a_stale_command_goes_neutral_after_its_hold(machine):
    rig = make_rig(machine)
    rig.backend.command(ActuatorCommand(rig.backend.now(), np.array([0.0, 0.05, 0.0, 0.0]), hold=0.2))
    rig.backend.advance(0.15)
    assert rig.emulator.applied.any()
    rig.backend.advance(0.1)
    assert not rig.emulator.applied.any() and not rig.backend.faults()
    rig.close()


def test_dry_run_logs_every_command_with_the_valves_neutral(machine, tmp_path):
    rig = make_rig(machine, config={"dry_run": True}, log_dir=tmp_path)
    q0 = rig.sim.true_q
    rig.drive([0.2, 0.05, -0.1, 0.15], 1.0)
    assert not rig.emulator.applied.any() and np.abs(rig.sim.true_q - q0).max() < 1e-3
    rig.close()
    rows = (tmp_path / "dry_run_commands.csv").read_text().splitlines()
    assert len(rows) > 90  # a row per 10 ms cycle
    last = np.array(rows[-1].split(",")[1:], float)
    assert last.max() > 5.0  # what would have been sent: real pilot pressures
    assert (tmp_path / "can.blf").stat().st_size > 0


def test_stop_is_always_possible_and_disarms(machine):
    rig = make_rig(machine)
    rig.drive([0.0, 0.05, 0.0, 0.0], 0.3)
    rig.backend.stop()
    assert rig.emulator.controller.state == VcState.STANDBY and not rig.emulator.applied.any()
    rig.backend.stop()  # idempotent
    rig.close()
    never_started = CanBackend(machine, scenarios.flat_site(), {}, bus=can.Bus(interface="virtual", channel="x"),
                               clock=StepClock())
    never_started.stop()
    never_started.close()


def test_without_a_controller_arming_fails_with_a_reason(machine):
    bus = can.Bus(interface="virtual", channel="nobody-here")
    backend = CanBackend(machine, scenarios.flat_site(), {"arming_timeout_s": 0.5, "sensor_stream": None}, bus=bus,
                         clock=StepClock())
    backend.start()
    (fault,) = [f for f in backend.faults() if f.code == F.FAULT_CAN_ARMING]
    assert "no status from the valve controller" in fault.message and "VC_STATUS" in fault.message
    assert backend.estopped
    backend.close()
    bus.shutdown()


def test_drive_base_over_the_bus(machine):
    rig = make_rig(machine)
    target = BasePose(1.0, 0.5, 0.0, math.radians(10.0))
    rig.backend.drive_base(target)
    assert rig.backend.state().moving_base
    t = step_until(rig, lambda: not rig.backend.state().moving_base, 20.0)
    assert t is not None, rig.backend.faults()
    base = rig.backend.state().base
    odometry = rig.sim.odometry  # the machine's own pose: odometry, which arrived; the truth slipped
    assert math.hypot(odometry.x - 1.0, odometry.y - 0.5) < 0.01 and abs(odometry.yaw - target.yaw) < 1e-3
    assert math.hypot(base.x - odometry.x, base.y - odometry.y) < 0.002 and abs(base.yaw - odometry.yaw) < 1e-3
    true = rig.sim.true_state().base
    assert 0.0 < math.hypot(true.x - 1.0, true.y - 0.5) < 0.2
    assert not rig.backend.faults()
    rig.close()


def test_lidar_scans_and_truth_come_through_the_side_channels(machine):
    lidars = {"cabin_lidar": {"beams": 8, "columns": 256}, "boom_lidar": {"enabled": False}}
    rig = make_rig(machine, sim_config={"lidars": lidars})
    rig.drive([0.0, 0.0, 0.0, 0.0], 0.5)
    scans = rig.backend.lidar_scans()
    assert scans and all(s.sensor == "cabin_lidar" and len(s.points) > 0 for s in scans)
    true_pose = machine.sensor_transform("cabin_lidar", rig.sim.true_q, rig.sim.true_state().base)
    # placed from the configuration decoded off the bus (the swing encoder's noise: 2 deg)
    assert np.linalg.norm(scans[-1].pose.translation - true_pose.translation) < 0.1
    assert rig.backend.true_state().q == pytest.approx(rig.sim.true_q)
    assert rig.backend.ground_truth() is not None
    rig.close()


class FailingBus(can.BusABC):
    """A bus whose transmit fails from a given count on (a bus-off controller, a pulled cable)."""

    def __init__(self, inner: can.BusABC, fail_after: int):
        self.inner, self.sends, self.fail_after = inner, 0, fail_after
        super().__init__(channel=None)

    def send(self, msg, timeout=None):
        self.sends += 1
        if self.sends > self.fail_after:
            raise can.CanOperationError("transmit buffer full (bus-off)")
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        return self.inner.recv(timeout), False

    def shutdown(self):
        super().shutdown()


def test_a_failed_send_is_a_fault_and_stops(machine):
    rig = make_rig(machine, start=False)
    rig.backend._bus = failing = FailingBus(rig.buses[1], fail_after=10**9)
    rig.backend.start()
    rig.drive([0.0, 0.05, 0.0, 0.0], 0.3)
    failing.fail_after = failing.sends
    rig.drive([0.0, 0.05, 0.0, 0.0], 0.2)
    (fault,) = [f for f in rig.backend.faults() if f.code == F.FAULT_CAN_SEND]
    assert "bus-off" in fault.message and rig.backend.estopped
    assert not rig.emulator.applied.any()  # the controller's watchdog: no valid command arrives any more
    rig.close()
    failing.shutdown()


def test_io_thread_on_the_wall_clock(machine):
    """The real arrangement: the backend's own I/O thread and the emulator paced by the wall clock (loose timing)."""
    site = scenarios.flat_site()
    sim = SimBackend(machine, site, scenarios.quiet(repose_rate=0.0), seed=0)
    sim.start()
    sim.place_arm(machine.kinematics.ik_one(7.0, 2.0, math.radians(-90.0)))
    machine_bus, exec_bus = (can.Bus(interface="virtual", channel="wall") for _ in range(2))
    emulator = Emulator(sim, machine_bus)
    stop = threading.Event()
    runner = threading.Thread(target=emulator.run_realtime, kwargs={"stop": stop}, daemon=True)
    runner.start()
    backend = CanBackend(machine, site, {"io_stall_s": 0.5}, bus=exec_bus, sensors=emulator.sensors)
    try:
        backend.start()
        assert backend.io.expect_armed, backend.faults()
        assert boom_rise(backend) > 0.02  # the boom rose
        assert 60 < backend.io.cycles / (backend.now() or 1) < 140  # ~100 Hz (loose: this VM stalls)
    finally:
        backend.close()
        stop.set()
        runner.join(2.0)
        sim.close()
        machine_bus.shutdown()
        exec_bus.shutdown()


def test_error_frames_beyond_the_limit_are_a_fault(machine):
    rig = make_rig(machine)
    machine_bus = rig.buses[0]
    error = can.Message(arbitration_id=0, is_error_frame=True, is_extended_id=True, data=b"\x00")
    for _ in range(5):  # five in a second are tolerated
        machine_bus.send(error)
        rig.drive([0.0, 0.0, 0.0, 0.0], 0.1)
    assert not rig.backend.faults()
    machine_bus.send(error)  # the sixth is not
    rig.drive([0.0, 0.0, 0.0, 0.0], 0.1)
    (fault,) = rig.backend.faults()
    assert fault.code == F.FAULT_CAN_BUS_ERROR and "6 error frames" in fault.message
    rig.close()
