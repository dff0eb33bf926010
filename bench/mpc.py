"""MPC benchmark: a 300-step closed loop (30 s at 10 Hz) with the flow and power limits active.

The reference is two dig cycles allocated about twice as fast as the pumps allow,
with pressures that build up while digging (``plugins/mpc/scenarios.py``), run
against the plant (``plugins/mpc/plant.py``: the sim's valve lag, pump saturation
and swing acceleration). Reports the tick time of ``OsqpMpc.step`` (wall clock, one
core, everything in the tick included), solver iterations and the largest flow or
power the opened valves demand in the plant over the limit — for the MPC, for the
same MPC with the integrator prediction (``actuator_dynamics: false``, the model
before the valve lag and swing acceleration were added) and for the constraint-free
baseline (the ablation). Then a 90 deg swing on the sim backend from the filtered
state, with either prediction: the swing's overshoot past the dump.
"""

from __future__ import annotations

import math

import numpy as np

from earthcut.backends.sim import scenarios as sim_scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model import load_machine
from earthcut.model.joint_filter import JointFilter
from earthcut.model.machine import Machine
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.baseline import UnconstrainedTracker
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import RunLog, closed_loop

STEPS = 300
#: ticks after which the solver counts as warm (steady state)
WARM_TICKS = 10


def _figures(prefix: str, log: RunLog) -> dict[str, float]:
    ms = log.step_ms
    return {
        f"{prefix}.step_median_ms": float(np.median(ms)),
        f"{prefix}.step_p99_ms": float(np.percentile(ms, 99)),
        f"{prefix}.step_p99_steady_ms": float(np.percentile(ms[WARM_TICKS:], 99)),
        f"{prefix}.step_max_ms": float(ms.max()),
        f"{prefix}.iterations_median": float(np.median(log.iterations)),
        f"{prefix}.iterations_max": float(log.iterations.max()),
        f"{prefix}.max_violation_ratio": log.max_violation_ratio,
        f"{prefix}.max_flow_ratio": float(log.flow_ratio.max()),
        f"{prefix}.max_power_ratio": float(log.power_ratio.max()),
        f"{prefix}.max_stroke_excess_mm": 1e3 * log.stroke_excess,
        f"{prefix}.failed_ticks": float(np.count_nonzero(~log.ok)),
    }


def sim_swing_overshoot(machine: Machine, actuator_dynamics: bool = True) -> float:
    """Degrees the true swing goes past a 90 deg dump reached at 30 deg/s, on the sim from the filtered state."""
    kin = machine.kinematics
    q0 = kin.ik_one(6.5, 2.0, math.radians(-110.0))
    q1 = q0 + np.array([math.radians(90.0), 0.3, 0.0, 0.0])
    reference = Trajectory(np.array([0.0, 1.0, 4.0, 9.0]), np.stack([q0, q0, q1, q1]))
    b = SimBackend(machine, sim_scenarios.flat_site(), sim_scenarios.quiet(noise_scale=1.0, repose_rate=0.0), seed=1)
    b.start()
    b.place_arm(q0)
    mpc = OsqpMpc(machine, OsqpMpc.Config(actuator_dynamics=actuator_dynamics))
    estimator = JointFilter(machine)
    command, start, swing = np.zeros(4), b.now(), []
    for _ in range(90):
        result = mpc.track(estimator.update(b.state(), command), reference, b.now() - start)
        command = result.command
        b.command(result.actuator_command())
        for _ in range(10):
            b.advance(0.01)
            swing.append(b.true_q[0])
    b.close()
    return math.degrees(max(swing)) - 90.0


def run(quick: bool = False) -> dict[str, float]:
    machine = load_machine()
    steps = 100 if quick else STEPS
    reference = scenarios.dig_cycle(cycles=2)
    load = scenarios.digging_load(cycles=2)
    mpc = OsqpMpc(machine)
    integrator = OsqpMpc(machine, OsqpMpc.Config(actuator_dynamics=False))
    closed_loop(mpc, reference, load, 20)  # warm-up: imports, allocations, caches
    closed_loop(integrator, reference, load, 20)
    log = closed_loop(mpc, reference, load, steps)
    before = closed_loop(integrator, reference, load, steps)
    baseline = closed_loop(UnconstrainedTracker(machine), reference, load, steps)
    figures = _figures("mpc", log)
    figures.update(_figures("mpc.integrator", before))
    figures["mpc.baseline_max_violation_ratio"] = baseline.max_violation_ratio
    figures["mpc.baseline_step_median_ms"] = float(np.median(baseline.step_ms))
    figures["mpc.sim_swing_overshoot_deg"] = sim_swing_overshoot(machine)
    figures["mpc.integrator.sim_swing_overshoot_deg"] = sim_swing_overshoot(machine, actuator_dynamics=False)
    return figures
