"""One tick's tracking problem in physical terms, independent of any solver.

The prediction model is the paper's kinematics (eq. (3)) in cylinder space with the
actuators' own dynamics. The state is ``q = (swing, l_boom, l_stick, l_bucket)``,
the decision variables ``u_k`` the actuators' velocities at the end of each step
(``h_k = dt`` but for a shortened first step, see :func:`time_grid`), from the
valves' openings at the tick ``u_{-1} = v0`` (what the commands sent imply,
:mod:`.spool_state`, else the measured velocity). Each valve follows its reference ``r`` with a
first-order lag (``machine.hydraulics.time_constant`` = tau): over a step with
``r_k`` held the velocity goes ``u_k = u_{k-1} + a_k (r_k - u_{k-1})``,
``a_k = 1 - exp(-h_k / tau)``, and the actuator moves, exactly,

    q_{k+1} = q_k + c_k u_k + (h_k - c_k) u_{k-1},    c_k = h_k / a_k - tau.

The references stay within the velocity limits, so a velocity can change only so
fast: ``|u_k - (1 - a_k) u_{k-1}| <= a_k v_max`` (the *ramp* rows); the swing's
change is limited by the machine file's ``swing.max_acceleration`` instead,
``|u_k - u_{k-1}| <= a_max h_k`` (the cabin's inertia; far below what its valve
allows). The command sent is the valve reference that, held over the tick, lands on
the planned velocity at its end (:meth:`~.result.LocalTrajectory.mean_input`).
Config ``actuator_dynamics: false`` gives back the pure integrator ``q_{k+1} = q_k
+ h_k u_k`` (``a = 1, c = h``, no ramp limits), as does the ablation baseline for the
limits (it keeps the lag model, but no ramp limit).

The nonlinearity ``q' = J(q) u`` of the paper enters through the tracking cost,
which (by default) measures the error of the bucket tip position and bucket
angle: that output ``h(q)`` is linearised along the *predicted* trajectory
``q_lin`` (the previous plan's inputs rolled out from the measured state), so
each step's cost is

    w_k |W^(1/2) (h(q_lin_k) + J_k (q_k - q_lin_k) - h(q_ref_k))|^2 + |R^(1/2) (q_k - q_ref_k)|^2

and the input cost is ``r_i (u_i - u_ref_i)^2`` written on the split ``u = u+ - u-``
as ``r_i (u+^2 + u-^2 - 2 u_ref (u+ - u-))``, which equals it whenever the split is
complementary and makes the split complementary at the optimum.

Constraints (eq. (4)) at every step: pump flow ``a_ext . u+ + a_ret . u- <= Q_max``,
power ``c+ . u+ + c- . u- <= P_max`` with the measured pressures held constant (on
the velocities: the pump saturates what the opened valves demand, and that is the
lagged reference), stroke bounds on the cylinder states (relaxed to a guaranteed
recovery path when the start is outside a stroke or too fast to stop inside it,
so the problem stays feasible), velocity bounds and the ramp rows. The reference is clipped to the strokes before it is
tracked (a reference beyond a stroke is followed up to the stroke end). With a site's
zones (:meth:`ProblemBuilder.keep_out`), soft rows keep the moving parts their stopping
distance from each zone at every ``zone_stride``-th step (:mod:`.zone_rows`). The
OSQP build, the ``cvxpy`` plugin (the reference formulation) and ``ilqr_al`` consume a :class:`TrackingProblem`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.machine import Machine
from earthcut.model.trajectory import Trajectory
from earthcut.model.zones import SiteZones

from .base import MpcConfig
from .result import MpcNote
from .zone_rows import ZoneRowData, ZoneRows, zone_knots

FloatArray = NDArray[np.float64]

#: tolerance [m] below which a state or reference counts as inside its stroke
STROKE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class TrackingProblem:
    """Data of one tracking QP. Arrays over steps: ``(N+1, ...)`` for states, ``(N, ...)`` for inputs."""

    times: FloatArray  # (N+1,) machine time of each step [s] (see :func:`time_grid`)
    q0: FloatArray  # (4,) measured configuration
    v0: FloatArray  # (4,) actuator velocities at the start (within the velocity limits)
    q_ref: FloatArray  # (N+1, 4) reference, clipped to the strokes
    u_ref: FloatArray  # (N, 4) reference rates (q_ref differences / dt)
    q_lin: FloatArray  # (N+1, 4) linearisation states
    h_lin: FloatArray  # (N+1, 4) output at q_lin
    h_ref: FloatArray  # (N+1, 4) output at q_ref
    jac: FloatArray  # (N+1, 4, 4) output Jacobian at q_lin
    output_weight: FloatArray  # (4,) W
    step_weight: FloatArray  # (N+1,) w_k: step length / dt, times terminal_weight at the end
    config_weight: FloatArray  # (4,) R
    input_weight: FloatArray  # (N, 4) r_k,i per step and actuator [1/(m/s)^2], scaled by step length / dt
    lag: FloatArray  # (N,) a_k: share of the way the velocity goes to the valve reference over step k
    lead: FloatArray  # (N,) c_k: the end velocity's share of the step's displacement (times h_k)
    time_constant: float  # s, the valves' lag tau (0: the integrator model)
    ramp_gain: FloatArray  # (N, 4) g_k,i in the ramp rows u_k - g u_{k-1}
    ramp_max: FloatArray  # (N, 4) |u_k - g u_{k-1}| <= ramp_max (inf: no limit)
    constrained: bool  # False: no physical limits (the ablation baseline)
    velocity_max: FloatArray  # (4,)
    area_extend: FloatArray  # (4,) m^3 per m (swing: per rad)
    area_retract: FloatArray  # (4,)
    flow_limit: float  # m^3/s the pumps give
    flow_max: float  # m^3/s the plan may use (limit x margin)
    power_plus: FloatArray  # (4,) W per (m/s) of u+ at the measured pressures
    power_minus: FloatArray  # (4,)
    power_limit: float  # W the engine gives to the pumps
    power_max: float  # W the plan may use
    stroke_lo: FloatArray  # (N, 3) cylinder length bounds at steps 1..N
    stroke_hi: FloatArray  # (N, 3)
    notes: tuple[MpcNote, ...] = ()
    zones: ZoneRowData | None = None  # the zone rows (None: the site has none, or the builder was not told)
    zone_penalty: float = 0.0  # cost per metre of a zone row's slack

    @property
    def steps(self) -> int:
        return len(self.u_ref)

    @property
    def time(self) -> float:
        return float(self.times[0])

    @property
    def step_lengths(self) -> FloatArray:
        """Duration of each step (N,): the first is shortened, the others are ``dt``."""
        return np.diff(self.times)

    def state_cost(self) -> tuple[FloatArray, FloatArray]:
        """``H (N+1, 4, 4)`` and ``g (N+1, 4)`` with step cost ``q^T H q + 2 g^T q + const``."""
        c = self.h_lin - (self.jac @ self.q_lin[:, :, None])[:, :, 0] - self.h_ref  # e = J q + c
        wj = (self.step_weight[:, None] * self.output_weight)[:, :, None] * self.jac  # w_k W J
        hess = self.jac.transpose(0, 2, 1) @ wj
        grad = (wj.transpose(0, 2, 1) @ c[:, :, None])[:, :, 0]
        reg = self.step_weight[:, None] * self.config_weight
        hess[:, np.arange(4), np.arange(4)] += reg
        grad -= reg * self.q_ref
        return hess, grad


def lag_coefficients(step_lengths: FloatArray, time_constant: float) -> tuple[FloatArray, FloatArray]:
    """``(a_k, c_k)`` of the first-order lag over each step (``tau = 0``: ``a = 1, c = h``, no lag)."""
    h = np.asarray(step_lengths, dtype=float)
    if time_constant <= 0.0:
        return np.ones_like(h), h.copy()
    a = -np.expm1(-h / time_constant)
    return a, h / a - time_constant


def time_grid(time: float, dt: float, steps: int) -> FloatArray:
    """Step times ``(steps + 1,)``: ``time``, then whole multiples of ``dt`` of machine time.

    Aligning the grid to machine time makes successive ticks share their grid points
    whatever the tick period (0.1 s is 2.5 steps of 0.04 s), so the previous plan
    shifts onto the new grid exactly — a fractional shift blurs it and costs the
    warm-started solver about twice the iterations. The first step is shortened to
    between 0.25 and 1.25 ``dt``.
    """
    first = int(np.ceil((time + 0.25 * dt) / dt - 1e-9))
    return np.concatenate([[time], (first + np.arange(steps)) * dt])


class ProblemBuilder:
    """Builds :class:`TrackingProblem` s for one machine and config."""

    def __init__(self, machine: Machine, config: MpcConfig, constrained: bool = True):
        self.machine = machine
        self.config = config
        self.constrained = constrained
        self.steps = config.steps
        self.dt = config.dt
        hyd = machine.hydraulics
        self.velocity_max = hyd.velocity_max.astype(float)
        self.time_constant = hyd.time_constant if config.actuator_dynamics else 0.0
        #: swing acceleration limit [rad/s^2] (the file gives deg/s^2)
        self.swing_accel = float(np.radians(machine.spec.swing.max_acceleration))
        self.ramps = config.actuator_dynamics and constrained
        # inputs measured in units of each actuator's reference velocity
        self.input_weight = config.input_weight / hyd.reference_velocity**2
        #: the site's zone rows (:meth:`keep_out`) and the knots they sit at
        self.zone_rows: ZoneRows | None = None
        self.zone_knots = zone_knots(self.steps, config.zone_stride)
        if config.cost_space == "tip":
            self.output_weight = np.array([config.position_weight] * 3 + [config.angle_weight])
            self.config_weight = np.full(4, config.regularization)
        else:
            self.output_weight = np.asarray(config.configuration_weight, dtype=float)
            self.config_weight = np.zeros(4)

    def keep_out(self, zones: SiteZones | None, base: BasePose | None) -> None:
        """Zone rows for the site's ``zones`` with the machine standing at ``base`` from now on (None or empty: none)."""
        if zones is None or zones.empty or not self.constrained:
            self.zone_rows = None
            return
        cfg = self.config
        self.zone_rows = ZoneRows(self.machine, zones, base, cfg.zone_buffer, cfg.zone_activation)

    @property
    def zone_count(self) -> int:
        """Zone rows per knot (0: none)."""
        return 0 if self.zone_rows is None else self.zone_rows.count

    # ------------------------------------------------------------------ outputs

    def outputs(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Tracked output ``h(q)`` and its Jacobian ``dh/dq`` for configurations ``(n, 4)``.

        Tip space: ``h = (tip x, y, z, bucket angle)``, the quantities of
        :meth:`ArmKinematics.tip_jacobian`, composed here from one pass of the arm-plane
        Jacobian (which also yields the bucket angle) and the swing rotation.
        """
        if self.config.cost_space == "configuration":
            return q.copy(), np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
        kin = self.machine.kinematics
        pose, planar = kin.planar_jacobian(q)  # d(r, z, bucket angle)/d(l_boom, l_stick, l_bucket)
        swing = q[..., 0]
        site = kin.plane_to_site(swing, pose.tip)
        c, s = np.cos(swing), np.sin(swing)
        r, y0 = pose.tip[..., 0], kin.arm_offset
        jac = np.zeros(q.shape[:-1] + (4, 4))
        jac[..., 0, 0] = -s * r - c * y0
        jac[..., 1, 0] = c * r - s * y0
        jac[..., 0, 1:] = c[..., None] * planar[..., 0, :]
        jac[..., 1, 1:] = s[..., None] * planar[..., 0, :]
        jac[..., 2:, 1:] = planar[..., 1:, :]
        return np.concatenate([site, pose.bucket_angle[..., None]], axis=-1), jac

    # ------------------------------------------------------------------ limits

    def stroke_bounds(self, times: FloatArray, q0: FloatArray, v0: FloatArray, pressures: FloatArray
                      ) -> tuple[FloatArray, FloatArray, bool]:
        """Cylinder bounds at steps 1..N; a recovery ramp for a cylinder that cannot keep its stroke.

        That is one outside its stroke, or moving so fast towards an end that even
        full reverse stops it beyond (the valve lag: it coasts on ``tau v`` when the
        reference drops to zero, less when reversed). Its bound becomes the path that
        reversing at the recovery speed ``s`` keeps: ``q0 + (v_out + s) tau - s t``.
        """
        lo_fix, hi_fix = self.machine.length_min, self.machine.length_max
        tau = self.time_constant
        lengths = q0[1:]
        vmax = self.velocity_max[1:]
        out_hi, out_lo = np.maximum(v0[1:], 0.0), np.maximum(-v0[1:], 0.0)  # speed towards each end
        reach_hi = lengths + tau * (out_hi - vmax * np.log1p(out_hi / vmax))  # farthest point, full reverse
        reach_lo = lengths - tau * (out_lo - vmax * np.log1p(out_lo / vmax))
        below = reach_lo < lo_fix - STROKE_TOLERANCE
        above = reach_hi > hi_fix + STROKE_TOLERANCE
        if not (below.any() or above.any()):
            return np.tile(lo_fix, (self.steps, 1)), np.tile(hi_fix, (self.steps, 1)), False
        t = (times[1:] - times[0])[:, None]
        speed = self.recovery_speeds(below, above, pressures)
        lo = np.where(below, np.minimum(lo_fix, lengths - (out_lo + speed) * tau + speed * t), lo_fix)
        hi = np.where(above, np.maximum(hi_fix, lengths + (out_hi + speed) * tau - speed * t), hi_fix)
        return lo, hi, True

    def recovery_speeds(self, below: NDArray[np.bool_], above: NDArray[np.bool_], pressures: FloatArray) -> FloatArray:
        """Speeds (3,) at which the out-of-stroke cylinders can all return at once within every limit."""
        hyd = self.machine.hydraulics
        cfg = self.config
        outside = below | above
        speed = np.where(outside, cfg.recovery_speed * self.velocity_max[1:], 0.0)
        plus, minus = hyd.power_coefficients(pressures)
        area = np.where(below, hyd.extend_area[1:], hyd.retract_area[1:])
        power = np.where(below, plus[1:], minus[1:])
        flow_max = cfg.limit_margin * hyd.pump_flow_max
        power_max = cfg.limit_margin * hyd.power_max
        flow, watts = float(area @ speed), float(power @ speed)
        scale = min(1.0, 0.9 * flow_max / flow if flow > 0 else 1.0, 0.9 * power_max / watts if watts > 0 else 1.0)
        return speed * scale

    # ------------------------------------------------------------------ the problem

    def time_grid(self, time: float) -> FloatArray:
        """Step times (N+1,) from ``time``; see :func:`time_grid`."""
        return time_grid(time, self.dt, self.steps)

    def build(self, times: FloatArray, q0: FloatArray, pressures: FloatArray, reference: Trajectory, t_ref: float,
              q_lin: FloatArray | None = None, v0: FloatArray | None = None) -> TrackingProblem:
        """The QP data for one tick on the step ``times`` (from :meth:`time_grid`).

        ``t_ref`` is the reference time at ``times[0]``; ``q_lin`` defaults to the
        (clipped) reference; ``v0`` (default: standing still) is clipped to the
        velocity limits.
        """
        n = self.steps
        machine, cfg = self.machine, self.config
        notes: list[MpcNote] = []
        raw = reference.sample(t_ref + (times - times[0]))
        q_ref = machine.kinematics.clip_to_strokes(raw)
        if np.any(np.abs(q_ref - raw) > STROKE_TOLERANCE):
            notes.append(MpcNote.REFERENCE_OUTSIDE_STROKE)
        u_ref = np.diff(q_ref, axis=0) / np.diff(times)[:, None]
        q_lin = q_ref if q_lin is None else machine.kinematics.clip_to_strokes(q_lin)
        # one kinematics pass for both: small batches are dominated by per-call overhead
        h, jacs = self.outputs(np.concatenate([q_lin, q_ref]))
        h_lin, h_ref, jac = h[:n + 1], h[n + 1:], jacs[:n + 1]
        hyd = machine.hydraulics
        plus, minus = hyd.power_coefficients(pressures)
        v0 = np.zeros(4) if v0 is None else np.clip(v0, -self.velocity_max, self.velocity_max)
        lo, hi, outside = self.stroke_bounds(times, q0, v0, pressures)
        h = np.diff(times)
        lag, lead = lag_coefficients(h, self.time_constant)
        gain = np.repeat((1.0 - lag)[:, None], 4, axis=1)
        gain[:, 0] = 1.0  # the swing: its acceleration limit
        ramp = np.column_stack([self.swing_accel * h, lag[:, None] * self.velocity_max[1:]])
        if not self.ramps:
            ramp[:] = np.inf
        # weights per unit time, so that the shortened first step counts for what it lasts and
        # successive ticks solve nearly the same problem (what the warm start relies on)
        fraction = np.diff(times) / self.dt
        step_weight = np.concatenate([[1.0], fraction])
        step_weight[-1] *= cfg.terminal_weight
        if outside:
            notes.append(MpcNote.START_OUTSIDE_STROKE)
        zones = None if self.zone_rows is None else self.zone_rows.linearise(q_lin, self.zone_knots)
        if zones is not None and zones.active:
            notes.append(MpcNote.ZONES_NEAR)
        return TrackingProblem(
            times=times, q0=q0.copy(), v0=v0, q_ref=q_ref, u_ref=u_ref, q_lin=q_lin, h_lin=h_lin, h_ref=h_ref,
            jac=jac, output_weight=self.output_weight, step_weight=step_weight, config_weight=self.config_weight,
            input_weight=fraction[:, None] * self.input_weight, lag=lag, lead=lead,
            time_constant=self.time_constant, ramp_gain=gain, ramp_max=ramp, constrained=self.constrained,
            velocity_max=self.velocity_max, area_extend=hyd.extend_area, area_retract=hyd.retract_area,
            flow_limit=hyd.pump_flow_max, flow_max=cfg.limit_margin * hyd.pump_flow_max, power_plus=plus,
            power_minus=minus, power_limit=hyd.power_max, power_max=cfg.limit_margin * hyd.power_max,
            stroke_lo=lo, stroke_hi=hi, notes=tuple(notes), zones=zones, zone_penalty=cfg.zone_penalty)
