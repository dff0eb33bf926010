"""Rehearsed faults on the simulator: each changes only the measurement or the actuation it is about, and the
backend's monitor finds it from the published data within its deadline, stops the machine (the pilot supply
cut, so even a stuck valve's spool centres) and says so with its code; never on a healthy stretch of the same
scenario. The monitor is also tested on its own with made-up states (its clock is the ``now`` it is given)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from pydantic import ValidationError

from earthcut.backends.sim import demo, scenarios
from earthcut.backends.sim.backend import FAULT_ESTOP, SimBackend
from earthcut.backends.sim.monitor import (FAULT_ANGLE_FROZEN, FAULT_ANGLE_INVALID, FAULT_CRAWLER_STUCK,
                                           FAULT_LIDAR_STALE, FAULT_PRESSURE_LOST, FAULT_SIGNAL_STALE,
                                           FAULT_VALVE_NO_RESPONSE, FAULT_VALVE_RUNAWAY, MeasurementMonitor)
from earthcut.backends.sim.config import MonitorSettings, SimConfig
from earthcut.backends.sim.fault_injection import InjectedFaults
from earthcut.model.frames import BasePose
from earthcut.model.messages import SIGNAL_GROUPS, ActuatorCommand, FaultSeverity, MachineState
from earthcut.model.units import BAR

MONITOR_CODES = {FAULT_LIDAR_STALE, FAULT_SIGNAL_STALE, FAULT_ANGLE_FROZEN, FAULT_ANGLE_INVALID, FAULT_PRESSURE_LOST,
                 FAULT_VALVE_RUNAWAY, FAULT_VALVE_NO_RESPONSE, FAULT_CRAWLER_STUCK}
DT = 0.01
#: LiDARs cut down to a few beams: the tests are about when revolutions arrive, not what they see
SMALL_LIDARS = {"cabin_lidar": {"beams": 4, "columns": 128}, "boom_lidar": {"beams": 4, "columns": 128}}


def make(machine, faults=(), monitor=True, lidars=False, site=None, **overrides) -> SimBackend:
    config = scenarios.quiet(**{"noise_scale": 1.0, "faults": list(faults), "monitor": {"enabled": monitor},
                                **overrides})
    if lidars:
        config["lidars"] = SMALL_LIDARS
    b = SimBackend(machine, site or scenarios.bank_site(size=24.0), config, seed=4)
    b.start()
    return b


def dig(b: SimBackend, until: float, record: list | None = None) -> None:
    """The demo's scripted dig cycle (tracked on the measured state, 10 Hz) until machine time ``until``."""
    if not hasattr(b, "_test_tracker"):
        b._test_tracker = demo.TrajectoryTracker(b.machine, demo.script_trajectory(
            b.machine, b.state().q, demo.cycle_waypoints(b.machine, depth=0.3)), b.now())
    while b.now() < until - 1e-9:
        b.command(b._test_tracker.command(b.state()))
        for _ in range(10):
            b.advance(DT)
            if record is not None:
                record.append((b.state(), b.true_state(), b.lidar_scans()))


def monitor_faults(b: SimBackend):
    return [f for f in b.faults() if f.code in MONITOR_CODES]


def assert_stopped_safely(b: SimBackend, fault) -> None:
    """The fault stopped the machine: e-stop latched, spools centred within 100 ms of it, the arm at rest soon."""
    assert fault.severity == FaultSeverity.STOP and "machine stopped" in fault.message
    (ms,) = [m for f, m in zip(b.faults(), b.neutral_after_ms()) if f is fault]
    assert ms is not None and ms <= 100.0
    b.advance(0.6)  # the spools close with their lag (80 ms): 0.6 s is 7 time constants
    assert np.all(np.abs(b.actuators.valves.opening) < 0.01)
    assert np.all(np.abs(b.true_state().q_rate) < 0.02 * b.machine.hydraulics.velocity_max)


# ====================================================================== config


def test_faults_are_validated_like_every_backend_setting():
    config = SimConfig.model_validate({"faults": [
        {"kind": "lidar_dropout", "sensor": "boom_lidar", "at_s": 30, "duration_s": 10},
        {"kind": "encoder_freeze", "at_s": 20}, {"kind": "pressure_dead", "actuator": "boom", "at_s": 20},
        {"kind": "valve_stuck", "actuator": "stick", "at_s": 25}, {"kind": "crawler_stuck", "at_s": 5}]})
    assert [f.kind for f in config.faults] == ["lidar_dropout", "encoder_freeze", "pressure_dead", "valve_stuck",
                                               "crawler_stuck"]
    assert SimConfig().faults == [] and SimConfig().monitor.enabled
    for bad in ({"kind": "lidar_drop", "sensor": "boom_lidar", "at_s": 1},  # unknown kind
                {"kind": "lidar_dropout", "sensor": "roof_lidar", "at_s": 1},
                {"kind": "lidar_dropout", "sensor": "boom_lidar", "at_s": -1},
                {"kind": "lidar_dropout", "sensor": "boom_lidar", "at_s": 1, "duration_s": 0},
                {"kind": "pressure_dead", "actuator": "arm", "at_s": 1},
                {"kind": "encoder_freeze", "at_s": 1, "sensor": "boom_lidar"}):  # a key of another kind
        with pytest.raises(ValidationError):
            SimConfig.model_validate({"faults": [bad]})
    with pytest.raises(ValidationError, match="disables"):
        SimConfig.model_validate({"lidars": {"boom_lidar": {"enabled": False}},
                                  "faults": [{"kind": "lidar_dropout", "sensor": "boom_lidar", "at_s": 1}]})


def test_injection_and_monitor_state_are_plain_picklable_data(machine):
    b = make(machine, [{"kind": "valve_stuck", "actuator": "stick", "at_s": 0.05},
                       {"kind": "encoder_freeze", "at_s": 0.05}], lidars=True)
    b.advance(0.2)
    for thing in (b.injected, b.monitor):
        copy = pickle.loads(pickle.dumps(thing))
        assert type(copy) is type(thing) and vars(copy).keys() == vars(thing).keys()
        for name, value in vars(thing).items():
            if isinstance(value, (np.ndarray, list, tuple)):
                np.testing.assert_array_equal(np.asarray(getattr(copy, name)), np.asarray(value))
            else:
                assert getattr(copy, name) == value, name
    assert isinstance(b.injected, InjectedFaults) and b.injected.frozen_q is not None


# ====================================================================== each fault kind


def test_lidar_dropout_silences_one_lidar_and_is_found_within_three_revolutions(machine):
    # the injection alone (monitor off): the boom LiDAR's revolutions in [1.0, 1.5) are not delivered, nothing else
    healthy, faulted = [], []
    dig(make(machine, lidars=True, monitor=False), 2.0, healthy)
    dig(make(machine, [{"kind": "lidar_dropout", "sensor": "boom_lidar", "at_s": 1.0, "duration_s": 0.5}],
             lidars=True, monitor=False), 2.0, faulted)
    times = {name: [s.time for *_, scans in faulted for s in scans if s.sensor == name]
             for name in ("cabin_lidar", "boom_lidar")}
    assert not [t for t in times["boom_lidar"] if 1.0 - 1e-9 <= t < 1.5 - 1e-9]
    assert len(times["cabin_lidar"]) == 20 and len(times["boom_lidar"]) == 15  # it comes back after 0.5 s
    for (m0, t0, s0), (m1, t1, s1) in zip(healthy, faulted):
        assert np.array_equal(m0.q, m1.q) and np.array_equal(m0.pressures, m1.pressures)
        assert np.array_equal(t0.q, t1.q)
        kept = [s for s in s0 if not (s.sensor == "boom_lidar" and 1.0 - 1e-9 <= s.time < 1.5 - 1e-9)]
        assert [(s.sensor, s.time) for s in kept] == [(s.sensor, s.time) for s in s1]
        assert all(np.array_equal(a.points, c.points) for a, c in zip(kept, s1))

    # found: three revolution periods after the last one delivered (0.9 s)
    b = make(machine, [{"kind": "lidar_dropout", "sensor": "boom_lidar", "at_s": 1.0}], lidars=True)
    dig(b, 1.1)
    assert not monitor_faults(b)  # the healthy stretch before it, and the first 0.1 s of silence
    dig(b, 2.0)
    (fault,) = monitor_faults(b)
    assert (fault.code, fault.source) == (FAULT_LIDAR_STALE, "boom_lidar")
    assert 0.9 + 0.3 < fault.time <= 0.9 + 0.3 + DT + 1e-9
    assert_stopped_safely(b, fault)

    # a dropout shorter than the deadline is not a fault: the next revolution is in time
    b = make(machine, [{"kind": "lidar_dropout", "sensor": "boom_lidar", "at_s": 1.0, "duration_s": 0.15}],
             lidars=True)
    dig(b, 2.0)
    assert not b.faults()


def test_encoder_freeze_holds_the_angles_and_is_found_against_commanded_motion(machine):
    record: list = []
    b = make(machine, [{"kind": "encoder_freeze", "at_s": 1.0}], monitor=False)
    dig(b, 2.0, record)
    after = [(m, t) for m, t, _ in record if m.time >= 1.0 - 1e-9]
    q0, rate0 = after[0][0].q, after[0][0].q_rate
    for measured, _ in after:
        assert np.array_equal(measured.q, q0) and np.array_equal(measured.q_rate, rate0)  # bit for bit
        assert all(measured.stamp(g) == pytest.approx(measured.time) for g in SIGNAL_GROUPS)  # still delivered
    assert np.abs(after[-1][1].q - after[0][1].q).max() > 0.02  # while the arm really moved
    assert not b.faults()

    b = make(machine, [{"kind": "encoder_freeze", "at_s": 1.0}])
    dig(b, 1.0)
    assert not monitor_faults(b)
    dig(b, 2.0)
    (fault,) = monitor_faults(b)
    assert fault.code == FAULT_ANGLE_FROZEN and fault.source.endswith("_angle") and "bit for bit" in fault.message
    assert 1.0 + 0.3 - 1e-9 <= fault.time <= 1.0 + 0.4
    assert_stopped_safely(b, fault)


def test_a_frozen_value_at_rest_or_stalled_is_not_a_fault(machine):
    """At rest nothing is asked of a joint, so a frozen encoder cannot be told from rest (with exact sensors a
    healthy one reads bit for bit the same too); it is found once the joint is asked to move."""
    b = make(machine, [{"kind": "encoder_freeze", "at_s": 0.5}], noise_scale=0.0)
    b.advance(3.0)  # at rest, no command, exact sensors: every angle bit for bit the same, healthy or not
    assert not b.faults()
    b.command(ActuatorCommand(b.now(), np.array([0.0, 0.0, 0.1, 0.0]), hold=5.0))
    b.advance(1.0)
    (fault,) = monitor_faults(b)
    assert (fault.code, fault.source) == (FAULT_ANGLE_FROZEN, "stick_angle") and 3.0 + 0.3 <= fault.time <= 3.0 + 0.45

    # a healthy cylinder pushing on bedrock stalls at relief, bit for bit still with exact sensors: excused
    b = make(machine, bedrock_depth=0.05, repose_rate=0.0, noise_scale=0.0, site=scenarios.flat_site())
    b.place_arm(machine.kinematics.ik_one(7.5, 0.0, math.radians(-90.0)))  # edge on the ground, rock 5 cm below
    b.command(ActuatorCommand(b.now(), np.array([0.0, -0.1, 0.0, 0.0]), hold=5.0))
    b.advance(2.5)
    assert b.true_state().pressures[1, 1] == pytest.approx(machine.hydraulics.relief_pressure, rel=0.01)
    assert not monitor_faults(b)


def test_pressure_dead_reads_nothing_flagged_invalid_and_is_found_at_once(machine):
    healthy, faulted = [], []
    dig(make(machine, monitor=False), 1.5, healthy)
    dig(make(machine, [{"kind": "pressure_dead", "actuator": "boom", "at_s": 1.0}], monitor=False), 1.5, faulted)
    for (m0, t0, _), (m1, t1, _) in zip(healthy, faulted):
        assert np.array_equal(m0.q, m1.q) and np.array_equal(t0.pressures, t1.pressures)  # only the reading
        others = [0, 2, 3]
        assert np.array_equal(m0.pressures[others], m1.pressures[others])
        if m1.time < 1.0 - 1e-9:
            assert np.array_equal(m0.pressures, m1.pressures) and m1.pressure_validity().all()
        else:
            assert np.all(m1.pressures[1] == 0.0) and not m1.pressure_validity()[1].any()
            assert m1.pressure_validity()[others].all()
            assert t1.pressures[1].max() > 50 * BAR  # the boom is holding the arm up all the while

    b = make(machine, [{"kind": "pressure_dead", "actuator": "boom", "at_s": 1.0}])
    dig(b, 1.0)
    assert not monitor_faults(b)
    dig(b, 1.5)
    (fault,) = monitor_faults(b)
    assert (fault.code, fault.source) == (FAULT_PRESSURE_LOST, "boom_pressure") and "invalid" in fault.message
    assert fault.time == pytest.approx(1.0 + 2 * DT)  # the third invalid sample
    assert_stopped_safely(b, fault)


def test_a_stuck_valve_ignores_neutral_until_the_pilot_supply_is_cut(machine):
    """The injection alone: the stick's pilot valve sticks while it is extending; neutral does not stop it, the
    e-stop does (the spool centres once the pilot lines drain). A healthy valve stops on neutral."""
    vmax = machine.hydraulics.velocity_max[2]
    for stuck in (False, True):
        faults = [{"kind": "valve_stuck", "actuator": "stick", "at_s": 0.5}] if stuck else []
        b = make(machine, faults, monitor=False)
        b.command(ActuatorCommand(b.now(), np.array([0.0, 0.0, 0.15, 0.0]), hold=0.6))
        b.advance(0.6)
        b.command(ActuatorCommand(b.now(), np.zeros(4), hold=5.0))  # neutral
        b.advance(0.8)
        rate = b.true_state().q_rate[2]
        if not stuck:
            assert abs(rate) < 0.01 * vmax
            continue
        assert rate > 0.5 * 0.15
        b.estop("test: stuck valve")
        b.advance(0.01)
        (estop,) = b.faults()
        assert estop.code == FAULT_ESTOP and estop.severity == FaultSeverity.STOP
        assert b.neutral_after_ms() == [pytest.approx(10.0)]  # centred from the first step with the supply cut
        b.advance(0.6)
        assert abs(b.true_state().q_rate[2]) < 0.01 * vmax and abs(b.actuators.valves.opening[2]) < 0.01


def test_a_stuck_open_valve_is_found_when_the_joint_runs_on(machine):
    b = make(machine, [{"kind": "valve_stuck", "actuator": "stick", "at_s": 0.5}])
    b.command(ActuatorCommand(b.now(), np.array([0.0, 0.0, 0.15, 0.0]), hold=0.6))
    b.advance(0.6)
    assert not monitor_faults(b)  # stuck, but doing what it is asked: nothing to see yet
    b.command(ActuatorCommand(b.now(), np.zeros(4), hold=5.0))
    b.advance(1.0)
    (fault,) = monitor_faults(b)
    assert (fault.code, fault.source) == (FAULT_VALVE_RUNAWAY, "stick_valve")
    assert 0.6 + 0.3 <= fault.time <= 0.6 + 0.5  # the reference's lag, then 0.3 s of running on
    assert_stopped_safely(b, fault)


def test_a_stuck_shut_valve_is_found_when_the_joint_does_not_follow(machine):
    b = make(machine, [{"kind": "valve_stuck", "actuator": "boom", "at_s": 0.2}])
    b.advance(0.5)  # stuck while neutral: shut
    b.command(ActuatorCommand(b.now(), np.array([0.0, 0.1, 0.0, 0.0]), hold=5.0))
    b.advance(1.0)
    (fault,) = monitor_faults(b)
    assert (fault.code, fault.source) == (FAULT_VALVE_NO_RESPONSE, "boom_valve")
    assert 0.5 + 0.5 <= fault.time <= 0.5 + 0.7
    assert_stopped_safely(b, fault)


def test_the_scripted_dig_cycle_raises_no_monitor_fault(machine):
    """The negative control of the motion checks: scripted dig-dump cycles into the ground and back, one asking
    twice what the pump gives (saturation) with sensor noise, one with exact sensors (angles bit for bit the
    same at rest); the stick touching the ground is the only fault (a warning)."""
    for noise, depth, speed in ((1.0, 0.5, 2.0), (0.0, 0.3, 1.0)):
        b = make(machine, noise_scale=noise, site=scenarios.bank_site())
        tracker = demo.TrajectoryTracker(machine, demo.script_trajectory(
            machine, b.state().q, demo.cycle_waypoints(machine, depth=depth), speed=speed), b.now())
        while b.now() < tracker.end + 1.0:
            b.command(tracker.command(b.state()))
            b.advance(0.1)
        assert b.now() > 15.0 and b.soil.last_cut_time > 0.0  # it dug
        assert not monitor_faults(b), monitor_faults(b)
        assert all(f.severity == FaultSeverity.WARNING for f in b.faults())


def test_a_stuck_crawler_never_arrives_and_is_found_within_its_deadline(machine):
    site = scenarios.flat_site(x_range=(-10, 20), y_range=(-10, 10))
    target = BasePose(3.0, 0.0, 0.0, 0.0)
    healthy = make(machine, site=site)
    healthy.drive_base(target)
    healthy.advance(3.5)  # 3 m at 0.9 m/s
    assert not healthy.state().moving_base and healthy.state().base.x == pytest.approx(3.0)
    assert not healthy.faults()

    b = make(machine, [{"kind": "crawler_stuck", "at_s": 1.0}], site=site, monitor=False)
    b.drive_base(target)
    b.advance(1.0)
    odometry, true = b.state().base, b.base
    b.advance(5.0)
    assert b.state().moving_base  # a drive that never arrives
    assert (b.state().base.x, b.base.x) == (odometry.x, true.x) and 0.5 < odometry.x < 1.5

    b = make(machine, [{"kind": "crawler_stuck", "at_s": 1.0}], site=site)
    b.drive_base(target)
    b.advance(2.9)
    assert not monitor_faults(b)
    b.advance(1.0)
    (fault,) = monitor_faults(b)
    assert (fault.code, fault.source) == (FAULT_CRAWLER_STUCK, "crawler")
    assert fault.time == pytest.approx(1.0 + 2.0, abs=0.02)
    assert not b.state().moving_base  # the travel valves neutral too
    assert_stopped_safely(b, fault)


def test_the_monitor_is_off_in_pilot_mode_and_when_disabled(machine):
    """In pilot mode (the CAN emulator) the CAN backend watches the machine; the sim does not stop itself."""
    b = make(machine, [{"kind": "pressure_dead", "actuator": "boom", "at_s": 0.1}])
    b.command_pilot(np.zeros((4, 2)))
    b.advance(0.5)
    assert not b.faults()
    b = make(machine, [{"kind": "pressure_dead", "actuator": "boom", "at_s": 0.1}], monitor=False)
    b.advance(0.5)
    assert b.monitor is None and not b.faults()


# ====================================================================== the monitor on made-up data


class Feed:
    """Made-up measurements for a monitor: a machine at rest unless told otherwise; ``t`` is its clock."""

    def __init__(self, machine, **settings):
        self.machine = machine
        self.monitor = MeasurementMonitor(machine, DT, MonitorSettings(**settings), {})
        self.t = 0.0
        self.q = machine.mid_stroke().astype(float)
        self.rng = np.random.default_rng(0)

    def step(self, command=(0.0, 0.0, 0.0, 0.0), rate=None, pressures=None, stale=None, noise=0.0, **fields):
        self.t = round(self.t + DT, 10)
        rate = np.zeros(4) if rate is None else np.asarray(rate, dtype=float)
        self.q = self.q + rate * DT
        p = np.full((4, 2), 50 * BAR) if pressures is None else np.asarray(pressures, dtype=float)
        state = MachineState(time=self.t, q=self.q + noise * self.rng.standard_normal(4),
                             q_rate=rate + noise * self.rng.standard_normal(4), pressures=p,
                             stamps={**dict.fromkeys(SIGNAL_GROUPS, self.t), **(stale or {})}, **fields)
        return self.monitor.check(self.t, state, np.asarray(command, dtype=float))

    def run(self, seconds, **kwargs):
        for _ in range(int(round(seconds / DT))):
            finding = self.step(**kwargs)
            if finding is not None:
                return self.t, finding
        return None


def test_monitor_a_signal_group_whose_stamp_stops_advancing(machine):
    feed = Feed(machine)
    assert feed.run(1.0) is None
    last = feed.t
    t, (code, source, message) = feed.run(1.0, stale={"pressures": last})
    assert (code, source) == (FAULT_SIGNAL_STALE, "pressures") and t - last == pytest.approx(4 * DT)  # > 3 periods
    assert "not updated for 0.04 s" in message


def test_monitor_pressure_range_and_validity(machine):
    tank = np.full((4, 2), machine.hydraulics.tank_pressure)
    feed = Feed(machine)
    # live sensors at tank pressure with 2 bar of noise, clipped at 0 as an input reads them: never a fault
    rng = np.random.default_rng(1)
    for _ in range(3000):
        assert feed.step(pressures=np.maximum(tank + 2 * BAR * rng.standard_normal((4, 2)), 0.0)) is None
    # a reading stuck below the floor, the sensor not saying so: found after dead_time
    feed = Feed(machine)
    dead = tank.copy()
    dead[2, 0] = 0.0
    t0 = feed.t
    t, (code, source, _) = feed.run(1.0, pressures=dead)
    assert (code, source) == (FAULT_PRESSURE_LOST, "stick_pressure") and t - t0 == pytest.approx(0.3)
    # a sensor flagging itself invalid: found on the third sample
    feed = Feed(machine)
    valid = np.ones((4, 2), dtype=bool)
    valid[3, 1] = False
    t, (code, source, message) = feed.run(1.0, pressures_valid=valid)
    assert (code, source) == (FAULT_PRESSURE_LOST, "bucket_pressure") and t == pytest.approx(3 * DT)
    assert "retract-side" in message
    feed = Feed(machine)
    t, (code, source, _) = feed.run(1.0, q_valid=np.array([True, False, True, True]))
    assert (code, source) == (FAULT_ANGLE_INVALID, "boom_angle") and t == pytest.approx(3 * DT)


def test_monitor_frozen_only_while_asked_to_move_and_not_when_standing_still_for_real(machine):
    vmax = machine.hydraulics.velocity_max
    ask = np.array([0.0, 0.0, 0.2 * vmax[2], 0.0])
    # a stick that moves as asked, exact sensors: fine for seconds
    feed = Feed(machine)
    assert feed.run(3.0, command=ask, rate=ask) is None
    # a frozen reading (angle and rate repeat) while asked: found after frozen_time
    feed = Feed(machine)
    feed.run(0.5)  # at rest first: nothing asked, nothing found
    t0 = feed.t
    t, (code, source, _) = feed.run(1.0, command=ask, rate=np.zeros(4))  # q, q_rate bit for bit the same
    assert (code, source) == (FAULT_ANGLE_FROZEN, "stick_angle") and 0.3 <= t - t0 <= 0.45
    # the same, the stick at its stroke end: excused (the end stop holds it)
    feed = Feed(machine)
    feed.q[2] = machine.length_max[1] - 0.005
    assert feed.run(2.0, command=ask, rate=np.zeros(4)) is None
    # standing still for real with live sensors (a valve stuck shut): not frozen, but no response
    feed = Feed(machine)
    t, (code, source, _) = feed.run(2.0, command=ask, rate=np.zeros(4), noise=1e-3)
    assert (code, source) == (FAULT_VALVE_NO_RESPONSE, "stick_valve") and 0.5 <= t <= 0.7
    # ... unless it is stalled at relief
    feed = Feed(machine)
    stalled = np.full((4, 2), 50 * BAR)
    stalled[2, 0] = machine.hydraulics.relief_pressure
    assert feed.run(2.0, command=ask, rate=np.zeros(4), noise=1e-3, pressures=stalled) is None


# ====================================================================== the CAN decoder's stamps


def test_the_can_state_decoder_stamps_each_group_with_its_oldest_frame(machine):
    from earthcut.backends.can.arm_sensors import ArmSensors
    from earthcut.backends.can.protocol import IMU_FRAMES, PRESSURE_SIGNALS
    from earthcut.backends.can.state_decoder import StateDecoder

    decoder = StateDecoder(machine.kinematics)
    pitch, rate = ArmSensors(machine.kinematics).readings(machine.mid_stroke(), np.zeros(4))
    for name, p, r in zip(IMU_FRAMES, pitch, rate):
        decoder.update(name, {"Pitch": float(p), "PitchRate": float(r)}, {"IMU_BOOM": 0.95}.get(name, 1.0))
    decoder.update("SWING", {"Angle": 0.0, "Rate": 0.0}, 1.01)
    pressures: dict[str, dict[str, float]] = {}
    for sides in PRESSURE_SIGNALS:
        for frame, signal in sides:
            pressures.setdefault(frame, {})[signal] = 50.0
    for frame, values in pressures.items():
        decoder.update(frame, values, {"PRESSURE_2": 0.90}.get(frame, 1.0))
    decoder.update("TRAVEL_STATUS", {"State": 0, "Z": 0.0, "Yaw": 0.0}, 0.97)
    decoder.update("POSITION", {"X": 0.0, "Y": 0.0}, 1.0)
    state = decoder.state()
    assert state.time == 1.01
    assert {g: state.stamp(g) for g in SIGNAL_GROUPS} == {"swing": 1.01, "joints": 0.95, "pressures": 0.90,
                                                         "base": 0.97}
