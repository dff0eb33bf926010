"""``MapCoversRoi``: wait until the map has seen the first work, and swing the arm aside to survey if it hides it.

The first check of a mission: digging plans on the map, so the LiDARs' first
revolutions must have covered the work — the share of the ROI of the base location the
machine starts at when the mission has base locations, else the whole ROI. Standing
square to a lane of a face, the arm itself hides much of it: the bucket hangs in front of
the cabin LiDAR's view of the lane, and the boom LiDAR, spinning in the arm's plane, sees
past the bucket only once the boom swings. So when the map has not seen enough after
``settle`` seconds, the leaf swings the cabin to one side by ``survey_swing``, to the other
and back (the posture held, slowly, only as far as the bucket and the arm stay
``clearance`` above the mapped ground), and then looks again.

Tick by tick:

=========================================  ==========================================
coverage and time                          result
=========================================  ==========================================
seen >= ``min_coverage`` (not surveying)   SUCCESS
waiting, < ``settle`` s (or survey done)   RUNNING, valves neutral
waiting >= ``settle`` s, no survey yet     the survey starts: RUNNING
surveying                                  RUNNING, the MPC tracks the sweep
survey failed (MPC stop, timeout)          FAILURE, valves neutral, the tracker's reason
``timeout`` s since the start              FAILURE, "only N % seen"
=========================================  ==========================================

Each dig cycle checks its own plane again (the planner's MAP_UNKNOWN).
"""

from __future__ import annotations

import math

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.grid import HeightMap
from earthcut.model.units import degrees
from earthcut.plugins.planning.time_allocation import acceleration_limits, allocate, with_ramps

from . import keys
from .leaf import Leaf, LeafConfig, Port
from .plugin_gate import PluginFault
from .reference_tracking import ZONES_PORT, EndTolerance, ReferenceTracker, neutral
from .state import estimated_state

#: swing step at which the survey's arc is checked for clearance [rad]
ARC_STEP = math.radians(1.0)


class MapCoversRoi(Leaf):
    """RUNNING until the map has seen ``min_coverage`` of the first work (surveying if the arm hides it)."""

    summary = "wait until the map has seen the first work; swing aside to survey if the arm hides it"
    requires = ("mapping", "mpc")
    INPUT_PORTS = {
        "roi": Port(keys.ROI, "region of interest polygon"),
        "shares": Port(keys.WORK_SHARES, "each base location's share of the ROI (optional)"),
        "elevation": Port(keys.ELEVATION_MAP, "current elevation estimate (clearance of the survey's arc)"),
        "estimate": Port(keys.MACHINE_ESTIMATE, "filtered machine state"),
        "zones": ZONES_PORT,
    }
    OUTPUT_PORTS = {"command": Port(keys.MACHINE_COMMAND, "velocities commanded this tick")}

    class Config(LeafConfig):
        min_coverage: float = Field(0.95, gt=0, le=1, description="share of the first work's cells the map must "
                                                                  "have seen")
        timeout: float = Field(45.0, gt=0, description="give up after this much machine time [s]")
        settle: float = Field(2.0, ge=0, description="machine time waited before surveying [s]")
        survey_swing: degrees(ge=0, le=90) = Field(30.0, description="swing to either side of the survey [deg]; "
                                                                     "0: never survey")
        survey_speed: degrees(gt=0, le=30) = Field(10.0, description="swing rate of the survey [deg/s]")
        clearance: float = Field(0.3, ge=0, description="bucket kept this far above the mapped ground on the "
                                                        "survey's arc [m]")

    def initialise(self) -> None:
        self._start = self.context.now()
        self._tracker: ReferenceTracker | None = None
        self._surveyed = False

    def update(self) -> Status:
        try:
            seen = float(self.call_plugin("mapping", "coverage", self._first_work()))
        except PluginFault as fault:  # the survey (if one is under way) stops with the valves neutral
            if self._tracker is not None:
                neutral(self)
            self.feedback_message = fault.feedback()
            return Status.FAILURE
        waited = self.context.now() - self._start
        c = self.config
        if self._tracker is not None:
            step = self._tracker.step(estimated_state(self))
            if step.status == Status.FAILURE:
                self.feedback_message = f"survey stopped: {step.code.tag()} {step.text}"
                return Status.FAILURE
            self.write("command", step.command)
            if step.status == Status.RUNNING:
                self.feedback_message = f"surveying: {seen:.0%} of the first work seen"
                return Status.RUNNING
            self._tracker, self._surveyed = None, True
            neutral(self)
        if seen >= c.min_coverage:
            self.feedback_message = f"{seen:.0%} of the first work seen after {waited:.1f} s"
            return Status.SUCCESS
        if waited >= c.timeout - 1e-9:
            self.feedback_message = (f"only {seen:.0%} of the first work seen after {waited:.0f} s "
                                     f"(need {c.min_coverage:.0%}{', surveyed' if self._surveyed else ''})")
            return Status.FAILURE
        if waited >= c.settle and not self._surveyed and c.survey_swing > 0 and self._begin_survey():
            self.feedback_message = f"{seen:.0%} of the first work seen: surveying"
            return Status.RUNNING
        self.feedback_message = f"{seen:.0%} of the first work seen"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if getattr(self, "_tracker", None) is not None:
            neutral(self)
            self._tracker = None

    # ------------------------------------------------------------------ helpers

    def _first_work(self) -> np.ndarray:
        """The first base location's share of the ROI if there is one with an area, else the ROI."""
        try:
            shares = self.read("shares")
        except KeyError:
            shares = ()
        if shares and not shares[0].empty:
            return shares[0].polygon
        return self.read("roi")

    def _begin_survey(self) -> bool:
        """Start the sweep (to each side as far as it is clear, and back); False when neither side is."""
        machine = self.context.require_machine()
        state = estimated_state(self)
        q0 = np.asarray(state.q, dtype=float)
        try:
            elevation: HeightMap | None = self.read("elevation")
        except KeyError:
            elevation = None
        left = self._clear_swing(q0, state.base, elevation, +1.0)
        right = self._clear_swing(q0, state.base, elevation, -1.0)
        knots = [q0]
        for side in (left, right):
            if abs(side) >= math.radians(5.0):
                knots.append(q0 + np.array([side, 0.0, 0.0, 0.0]))
        if len(knots) == 1:
            self._surveyed = True
            return False
        knots.append(q0)
        hyd = machine.hydraulics
        v_ref = np.array(hyd.reference_velocity, dtype=float)
        v_ref[0] = self.config.survey_speed
        accel = acceleration_limits(math.radians(machine.spec.swing.max_acceleration), hyd.velocity_max,
                                    hyd.time_constant)
        sweep = with_ramps(allocate(np.stack(knots), v_ref, "survey"), accel)
        self._tracker = ReferenceTracker(self, sweep, state.time, EndTolerance(), label="survey")
        return True

    def _clear_swing(self, q0: np.ndarray, base, elevation: HeightMap | None, sign: float) -> float:
        """How far [rad, signed] the cabin can swing to one side with the bucket ``clearance`` above the map."""
        c = self.config
        steps = np.arange(1, int(c.survey_swing / ARC_STEP) + 1) * ARC_STEP * sign
        if elevation is None or not steps.size:
            return 0.0
        machine = self.context.require_machine()
        q = np.repeat(q0[None, :], len(steps), axis=0)
        q[:, 0] += steps
        outline = machine.bucket_outline(q)  # (k, n, 2) in the arm plane
        centre = machine.kinematics.plane_to_site(q[:, 0, None], outline, base)  # (k, n, 3)
        heading = q[:, 0, None, None] + base.yaw
        across = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)  # (k, 1, 1, 2)
        half = 0.5 * float(machine.spec.bucket.width)
        xy = centre[:, :, None, :2] + across * np.array([-half, 0.0, half])[None, None, :, None]  # both side edges
        ground = elevation.at(xy)
        z = centre[:, :, None, 2]
        blocked = np.any(np.isfinite(ground) & (z < ground + c.clearance), axis=(1, 2))
        first = np.flatnonzero(blocked)
        usable = steps[: int(first[0])] if first.size else steps
        return float(usable[-1]) if usable.size else 0.0
