"""The simulator's pump against the machine's limits, measured with formulas written here, not the model's.

The MPC's constraints, its limit-violation figure, the report's demanded power and the
simulator's pump all use :mod:`earthcut.model.hydraulics`; a wrong power or flow formula
there would pass every test that measures with it. These tests drive the simulator through
the first seconds of a dig cycle (the scripted cycle of ``backends/sim/demo.py``, asked to
go twice the reference speed so that the pump must saturate) and measure, every 10 ms
control step, from PyBullet itself:

* **mechanical power**: the torque each joint motor applied times the joint's rate
  (``getJointStates``: for a cylinder-driven joint torque x rate = cylinder force x speed);
* **pump flow**: each cylinder's speed (the change of its length over the step, lengths from
  PyBullet's joint angles through the arm geometry) times its piston area, and the swing's
  rate times the motor displacement, areas computed below by hand from the machine file
  (``missions/machines/hx300.yaml``).

Those are compared with the machine file's limits (engine power x efficiency, pumps x pump
flow, also by hand) and with what the simulator reports (its pressures, the velocities its
pump supplied). A last test breaks the model's power and flow formulas on purpose and
shows that these checks then fail.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from earthcut.backends.sim import demo, scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model.hydraulics import HydraulicModel

# ---------------------------------------------------------------------- the machine file's numbers, by hand
# cylinders: boom 2 x bore 145 mm / rod 100 mm, stick 1 x 165 / 115, bucket 1 x 145 / 100; swing 3.3e-3 m^3/rad
HEAD_AREA = np.array([3.3e-3,                      # swing motor [m^3/rad]
                      2 * math.pi / 4 * 0.145**2,  # boom: 0.033026 m^2
                      math.pi / 4 * 0.165**2,      # stick: 0.021382 m^2
                      math.pi / 4 * 0.145**2])     # bucket: 0.016513 m^2
ROD_AREA = np.array([3.3e-3,
                     2 * math.pi / 4 * (0.145**2 - 0.100**2),  # boom: 0.017318 m^2
                     math.pi / 4 * (0.165**2 - 0.115**2),      # stick: 0.010996 m^2
                     math.pi / 4 * (0.145**2 - 0.100**2)])     # bucket: 0.008659 m^2
PUMP_FLOW_MAX = 2 * 250e-3 / 60.0  # 2 pumps x 250 L/min = 8.333e-3 m^3/s
POWER_MAX = 0.85 * 196e3  # efficiency 0.85 x engine 196 kW = 166.6 kW of hydraulic power
RELIEF = 343e5  # Pa

DT = 0.01  # the simulator's control step [s]
TICK = 10  # control steps per executive tick (0.1 s)
SECONDS = 6.0  # penetrate, drag at 0.5 m depth, curl and lift: where the pump saturates


@dataclass(frozen=True)
class Measured:
    """Per control step: PyBullet's joint power, the cylinder speeds and what the simulator reports."""

    joint_power: np.ndarray  # (S, 4) motor torque x joint rate [W]
    speed: np.ndarray  # (S, 4) swing rate [rad/s] and cylinder speeds [m/s] from the joint angles
    supplied: np.ndarray  # (S, 4) the velocities the simulator's pump supplied this step
    pressures: np.ndarray  # (S, 4, 2) the pressures the simulator reports after the step [Pa]
    scale: np.ndarray  # (S,) the pump's saturation factor

    @property
    def at_relief(self) -> np.ndarray:
        """(S, 4) actuators held at relief pressure: a load that overruns them pushes oil over the relief valve,
        so they may move faster than the pump supplies them."""
        return self.pressures.max(axis=-1) >= 0.99 * RELIEF

    def flow(self, speed: np.ndarray) -> np.ndarray:
        """Flow the actuators draw at ``speed`` [m^3/s] (head side extending, rod side retracting), relief excluded."""
        per = np.where(speed > 0.0, HEAD_AREA * speed, -ROD_AREA * speed)
        return np.where(self.at_relief, 0.0, per).sum(axis=-1)

    def hydraulic_power(self) -> np.ndarray:
        """(S,) flow x pressure on the supplied side, with the simulator's pressures and the measured speeds."""
        side = np.where(self.speed > 0.0, self.pressures[..., 0], self.pressures[..., 1])
        area = np.where(self.speed > 0.0, HEAD_AREA, ROD_AREA)
        return (area * np.abs(self.speed) * side).sum(axis=-1)

    def positive_work_power(self) -> np.ndarray:
        """(S,) mechanical power of the actuators doing work on the load: what the pump must at least supply."""
        return np.maximum(self.joint_power, 0.0).sum(axis=-1)


def tick_means(values: np.ndarray) -> np.ndarray:
    n = len(values) // TICK * TICK
    return values[:n].reshape(-1, TICK).mean(axis=1)


def dig(machine) -> Measured:
    """The first ``SECONDS`` of the scripted cycle at twice the reference speed, 0.5 m deep into the bank."""
    backend = SimBackend(machine, scenarios.bank_site(), scenarios.quiet(), seed=0)
    backend.start()
    world = backend.world
    tracker = demo.TrajectoryTracker(machine, demo.script_trajectory(
        machine, backend.state().q, demo.cycle_waypoints(machine, depth=0.5), speed=2.0), backend.now())

    def read() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        states = world.client.getJointStates(world.robot, world.joints)  # PyBullet's own account
        return tuple(np.array([s[i] for s in states]) for i in (0, 1, 3))  # angle, rate, applied torque

    theta, _, _ = read()
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("power", "speed", "supplied", "pressures", "scale")}
    try:
        while backend.now() < SECONDS - 1e-9:
            backend.command(tracker.command(backend.state()))
            for _ in range(TICK):
                backend.advance(DT)
                new_theta, rate, torque = read()
                lengths = machine.kinematics.cylinder_lengths(np.stack([theta, new_theta]))  # geometry only
                speed = (lengths[1] - lengths[0]) / DT
                speed[0] = (new_theta[0] - theta[0]) / DT
                theta = new_theta
                rows["power"].append(torque * rate)
                rows["speed"].append(speed)
                rows["supplied"].append(backend.actuators.output.copy())
                rows["pressures"].append(backend.true_pressures)
                rows["scale"].append(np.array(backend.actuators.scale))
    finally:
        backend.close()
    return Measured(*(np.array(rows[k]) for k in ("power", "speed", "supplied", "pressures", "scale")))


@pytest.fixture(scope="module")
def measured(machine) -> Measured:
    return dig(machine)


def test_the_hand_figures_are_the_machine_files(machine):
    """The areas and limits above, typed from the file, against the model's reading of the same file."""
    hyd = machine.hydraulics
    np.testing.assert_allclose(hyd.extend_area, HEAD_AREA, rtol=1e-12)
    np.testing.assert_allclose(hyd.retract_area, ROD_AREA, rtol=1e-12)
    assert hyd.pump_flow_max == pytest.approx(PUMP_FLOW_MAX, rel=1e-12)
    assert hyd.power_max == pytest.approx(POWER_MAX, rel=1e-12)
    assert hyd.relief_pressure == pytest.approx(RELIEF, rel=1e-12)


def test_pump_flow_measured_from_the_motion_stays_within_the_pumps(measured):
    """Flow from the cylinders' motion and the hand areas never exceeds 2 x 250 L/min, and reaches it.

    Tolerance 2 %: the speed is the change of length over one 10 ms step, while the pump
    meters the velocity at the step's start (the moment arms change within the step), and
    PyBullet's velocity motors meet their target to its solver's tolerance; measured at most
    0.1 % over. Actuators held at relief are left out: a load that overruns them drives them
    faster than the pump supplies, the excess going over the relief valve, not through the pump.
    """
    flow = measured.flow(measured.speed)
    assert flow.max() <= 1.02 * PUMP_FLOW_MAX, f"{flow.max() / PUMP_FLOW_MAX:.3f} x the pumps' flow"
    assert flow.max() >= 0.97 * PUMP_FLOW_MAX  # the motion asked for more: the limit was reached
    assert (measured.scale < 0.999).sum() > 50  # and the pump saturated for a good part of the dig


def test_pump_flow_from_the_motion_matches_what_the_simulator_says_it_supplied(measured):
    """The flow the motion takes (hand areas) against the flow of the velocities the pump supplied (hand areas too):
    within 1 % at the median and 3 % at the 95th percentile over the steps with a real flow (the same step and
    moment-arm effects as above; a cylinder stalling against the soil below relief takes less than it was given)."""
    busy = measured.flow(measured.supplied) > 0.1 * PUMP_FLOW_MAX
    taken, supplied = measured.flow(measured.speed)[busy], measured.flow(measured.supplied)[busy]
    error = np.abs(taken - supplied) / supplied
    assert busy.sum() > 200
    assert np.median(error) < 0.01 and np.percentile(error, 95) < 0.03, np.percentile(error, [50, 95, 99])


def test_mechanical_power_from_pybullet_stays_within_the_engine(measured):
    """The positive work PyBullet's motors do, averaged over each 0.1 s tick, stays within 0.85 x 196 kW.

    Energy: the pump supplies flow x supplied-side pressure >= the force x speed of every actuator
    doing work (the other side is at least at tank pressure, and overrunning actuators take no power
    from the load), so the mechanical power bounds the hydraulic power from below.

    Tolerance 3 % on tick means (measured 2.3 % below the limit). Not per 10 ms step: the pump
    meters each step with the pressures of the step before, and while the bucket drags through the
    bank the stick's pressure alternates between relief and ~150 bar from one step to the next, so
    single steps overshoot the limit by up to 60 % and the next undershoot (over 20 ms the mean is
    within the limit). A diesel's flywheel carries 10 ms peaks; the engine's limit is on the mean.
    """
    mean = tick_means(measured.positive_work_power())
    assert mean.max() <= 1.03 * POWER_MAX, f"{mean.max() / POWER_MAX:.3f} x the engine's hydraulic power"
    assert mean.max() >= 0.85 * POWER_MAX  # the dig asked for the engine's power: the check bites


def test_the_simulators_pressures_account_for_the_work_pybullet_did(measured):
    """Flow x supplied-side pressure (the simulator's pressures, the measured speeds, the hand areas) >= the
    mechanical power at every step (0.5 % of the engine's power allowed, for the step), and its tick means stay
    within the engine's limit (3 %, as above)."""
    hydraulic, mechanical = measured.hydraulic_power(), measured.positive_work_power()
    assert np.all(hydraulic >= mechanical - 0.005 * POWER_MAX), (mechanical - hydraulic).max() / POWER_MAX
    assert tick_means(hydraulic).max() <= 1.03 * POWER_MAX


@pytest.mark.parametrize("broken", ["power", "pump_flow"])
def test_a_wrong_formula_in_the_model_is_caught_by_these_checks(machine, monkeypatch, broken):
    """The model's power (or flow) formula made to read half the truth, as a wrong area or side would: the
    simulator's pump then lets twice the power (flow) through, and the independent measure sees it."""
    true = getattr(HydraulicModel, broken)
    monkeypatch.setattr(HydraulicModel, broken, lambda self, *args: 0.5 * true(self, *args))
    run = dig(machine)
    if broken == "power":
        assert tick_means(run.positive_work_power()).max() > 1.2 * POWER_MAX
    else:
        assert run.flow(run.speed).max() > 1.2 * PUMP_FLOW_MAX
