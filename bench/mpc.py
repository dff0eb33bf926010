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

Side by side, in the same run: ``ilqr_al`` (iLQR with an augmented Lagrangian, the
paper's solver), ``osqp`` and ``unconstrained``, on that closed loop and on the paper's
power-limited case (the same cycle at 300 bar: the engine's power binds before the
pumps' flow), as ``mpc.<method>_<figure>`` and ``mpc.power_limited.<method>_<figure>``
with figures ``step_median_ms``, ``step_p99_ms``, ``max_violation_ratio`` (flow or power
the opened valves demand in the plant over the limit) and ``tracking_rmse_m`` (RMS distance
of the plant's bucket tip from the reference's over the run).

The reference formulation, the ``cvxpy`` plugin (the same problem set up anew in cvxpy each
tick and solved by Clarabel), runs the first ``CVXPY_TICKS`` ticks of the same closed loop:
``mpc.cvxpy_step_median_ms``, and ``mpc.osqp_speedup``, its median tick time over the
``osqp`` plugin's on those same ticks in the same run.

The site's zones (the MPC's zone rows): ``swing_across`` over ``pit_below_bucket`` 3.3 m down, its
reference 1.2 m inside the pit's stopping margin, run by ``osqp`` told the zone and not, and by ``ilqr_al``
told it: ``mpc.zones.<kept|plain|ilqr_kept>_step_median_ms`` / ``_step_p99_ms`` and
``_workspace_shortfall_m``, the least distance beyond the stopping margin any body box keeps from the pit
after the first 0.5 s (what ``WithinWorkspace?`` tests each tick; negative: it would stop the machine).
"""

from __future__ import annotations

import math

import numpy as np

from earthcut.backends.sim import scenarios as sim_scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model import load_machine
from earthcut.model.joint_filter import JointFilter
from earthcut.model.machine import Machine
from earthcut.model.stopping import STOPPING_TIME, stopping_margins
from earthcut.model.zones import SiteZones, clearances
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc import scenarios
from earthcut.model.units import BAR
from earthcut.plugins.mpc.baseline import UnconstrainedTracker
from earthcut.plugins.mpc.cvxpy_mpc import CvxpyMpc
from earthcut.plugins.mpc.ilqr_al import IlqrAlMpc
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import LoadProfile, RunLog, closed_loop

STEPS = 300
#: ticks after which the solver counts as warm (steady state)
WARM_TICKS = 10
#: ticks of the (slow) cvxpy reference formulation's closed loop
CVXPY_TICKS = 40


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


def tracking_rmse(log: RunLog) -> float:
    """RMS distance [m] of the plant's bucket tip from the reference's, over the run's ticks."""
    kin = log.machine.kinematics
    error = kin.tip_position(log.q) - kin.tip_position(log.q_ref)
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def power_limited_load(pressure: float = 300.0) -> LoadProfile:
    """The paper's power-limited case: every extend side at ``pressure`` bar (60 % on the retract sides).

    At full pump flow that would be 250 kW against the 167 kW the engine gives the pumps: the
    power limit binds at two thirds of the flow, throughout the cycle.
    """
    p = np.empty((4, 2))
    p[:, 0] = pressure * BAR
    p[:, 1] = 0.6 * pressure * BAR
    return LoadProfile.constant(p)


def _comparison(prefix: str, logs: dict[str, RunLog]) -> dict[str, float]:
    """The side-by-side figures of each method's run."""
    figures = {}
    for method, log in logs.items():
        figures[f"{prefix}.{method}_step_median_ms"] = float(np.median(log.step_ms))
        figures[f"{prefix}.{method}_step_p99_ms"] = float(np.percentile(log.step_ms, 99))
        figures[f"{prefix}.{method}_max_violation_ratio"] = log.max_violation_ratio
        figures[f"{prefix}.{method}_tracking_rmse_m"] = tracking_rmse(log)
        figures[f"{prefix}.{method}_failed_ticks"] = float(np.count_nonzero(~log.ok))
    return figures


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
    heavy = power_limited_load()
    mpc = OsqpMpc(machine)
    integrator = OsqpMpc(machine, OsqpMpc.Config(actuator_dynamics=False))
    ilqr = IlqrAlMpc(machine)
    closed_loop(mpc, reference, load, 20)  # warm-up: imports, allocations, caches
    closed_loop(integrator, reference, load, 20)
    closed_loop(ilqr, reference, load, 20)
    log = closed_loop(mpc, reference, load, steps)
    before = closed_loop(integrator, reference, load, steps)
    baseline = closed_loop(UnconstrainedTracker(machine), reference, load, steps)
    figures = _figures("mpc", log)
    figures.update(_figures("mpc.integrator", before))
    figures["mpc.baseline_max_violation_ratio"] = baseline.max_violation_ratio
    figures["mpc.baseline_step_median_ms"] = float(np.median(baseline.step_ms))
    ilqr_log = closed_loop(ilqr, reference, load, steps)
    figures["mpc.ilqr_iterations_median"] = float(np.median(ilqr_log.iterations))
    figures.update(_comparison("mpc", {"ilqr": ilqr_log, "osqp": log, "unconstrained": baseline}))
    figures.update(_comparison("mpc.power_limited", {
        "ilqr": closed_loop(ilqr, reference, heavy, steps),
        "osqp": closed_loop(mpc, reference, heavy, steps),
        "unconstrained": closed_loop(UnconstrainedTracker(machine), reference, heavy, steps),
    }))
    cvxpy_ticks = CVXPY_TICKS // 2 if quick else CVXPY_TICKS
    cvxpy_log = closed_loop(CvxpyMpc(machine), reference, load, cvxpy_ticks)
    osqp_same = closed_loop(mpc, reference, load, cvxpy_ticks)
    figures["mpc.cvxpy_step_median_ms"] = float(np.median(cvxpy_log.step_ms))
    figures["mpc.cvxpy_failed_ticks"] = float(np.count_nonzero(~cvxpy_log.ok))
    figures["mpc.osqp_speedup"] = figures["mpc.cvxpy_step_median_ms"] / float(np.median(osqp_same.step_ms))
    figures["mpc.sim_swing_overshoot_deg"] = sim_swing_overshoot(machine)
    figures["mpc.integrator.sim_swing_overshoot_deg"] = sim_swing_overshoot(machine, actuator_dynamics=False)
    figures.update(zone_figures(machine))
    return figures


def workspace_shortfall(machine: Machine, zones: SiteZones, q: np.ndarray) -> float:
    """The least (lattice distance - stopping margin) of any body box to any zone over configurations (n, 4)."""
    boxes = machine.body_boxes(q)
    margins = stopping_margins(machine, q, None, STOPPING_TIME, boxes)
    return float(min((distance - margin).min() for _, _, distance, margin in clearances(zones, boxes, margins)))


def zone_figures(machine: Machine) -> dict[str, float]:
    """``swing_across`` over the pit with and without the zone rows, ``osqp`` and ``ilqr_al`` (module docstring)."""
    reference, zones, load = scenarios.swing_across(machine), scenarios.pit_below_bucket(machine, 3.3), \
        scenarios.light_load()
    steps = int(reference.duration / 0.1)
    kept_mpc, ilqr_kept = OsqpMpc(machine), IlqrAlMpc(machine)
    kept_mpc.keep_out(zones, None)
    ilqr_kept.keep_out(zones, None)
    figures = {}
    for name, controller in (("kept", kept_mpc), ("plain", OsqpMpc(machine)), ("ilqr_kept", ilqr_kept)):
        log = closed_loop(controller, reference, load, steps)
        figures[f"mpc.zones.{name}_step_median_ms"] = float(np.median(log.step_ms))
        figures[f"mpc.zones.{name}_step_p99_ms"] = float(np.percentile(log.step_ms, 99))
        figures[f"mpc.zones.{name}_workspace_shortfall_m"] = workspace_shortfall(machine, zones,
                                                                                log.sub_q[log.sub_times >= 0.5])
    return figures
