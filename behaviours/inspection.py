"""Post-excavation inspection: a swing sweep of stereo pairs, a reconstruction, a verdict.

``Inspect`` moves the arm to the inspection pose (boom at the mission's angle, stick
stretched out and bucket curled, out of the camera's view), swings across this base
location's share of the ROI while capturing stereo pairs, hands them to the
inspection plugin and judges the reconstruction against the target. The
reconstruction is then fused into the map — it is the better measurement — so a
failed inspection sends the tree back to digging where it found soil left, not where
the LiDAR map thought so.

``Inspect`` lifecycle and truth table, per tick:

===========================================  ===========================================
stage / situation                            answer
===========================================  ===========================================
the base location's share is empty            result None, record "skipped"; SUCCESS
move: tracking to the sweep's start           command sent; RUNNING
sweep: tracking the swing across the share    command sent, a pair captured at each of
                                              ``stereo_pairs`` evenly spaced swings; RUNNING
sweep ended with fewer than ``min_pairs``     neutral; FAILURE ``TOO_FEW_PAIRS``
MPC safe stop or motion timeout               neutral; FAILURE (the tracker's code)
reconstruct: the plugin at work               neutral; RUNNING (see :mod:`.background`)
plugin raised, or nothing of the share        neutral; FAILURE ``RECONSTRUCTION_FAILED``
real machine: no answer in ``max_compute_time`` neutral; FAILURE ``RECONSTRUCTION_TIMEOUT``
reconstruction done                           result on ``result``, map fused; SUCCESS
stopped from above (INVALID)                  neutral; the job is abandoned
===========================================  ===========================================

``InspectionPassed?`` is a plain check of that result against the mission's
``tolerances.inspection`` (or its own parameters); a skipped inspection (empty share)
passes, no result at all fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.frames import wrap_angle
from earthcut.model.inspection_pose import inspection_configuration
from earthcut.model.messages import MachineState, StereoPair
from earthcut.model.units import degrees
from earthcut.plugins.inspection.base import InspectionCapture, InspectionPlugin, PoseSigma, Reconstruction
from earthcut.plugins.inspection.evaluation import InspectionStats, inspection_stats
from earthcut.plugins.planning.time_allocation import acceleration_limits, allocate, with_ramps

from . import keys
from .background import BackgroundJob, JobState
from .errors import TaskError
from .leaf import Leaf, LeafConfig, Port
from .plugin_gate import PluginFault
from .reference_tracking import ZONES_PORT, EndTolerance, ReferenceTracker, neutral
from .sensor_poses import EXTRINSICS_PORT, posed_pair
from .state import current_share, estimated_state


def share_bearing(polygon: np.ndarray, base: Any) -> float:
    """Swing angle (base frame) pointing at the centroid of a polygon's vertices."""
    centre = np.asarray(polygon, dtype=float).mean(axis=0)
    return float(wrap_angle(math.atan2(centre[1] - base.y, centre[0] - base.x) - base.yaw))


@dataclass(frozen=True)
class SweepSettings:
    swing_range: float  # rad
    boom_angle: float  # rad
    stereo_pairs: int


class Inspect(Leaf):
    """Swing across the share at a fixed boom angle, capture stereo pairs, reconstruct, compare to target."""

    summary = "swing sweep, stereo capture, MVS, compare to target"
    requires = ("inspection", "mpc")
    INPUT_PORTS = {
        "target": Port(keys.TARGET, "target landscape"),
        "roi": Port(keys.ROI, "region of interest"),
        "base": Port(keys.BASE_LOCATION, "base location being worked"),
        "shares": Port(keys.WORK_SHARES, "each base location's share of the ROI"),
        "tolerances": Port(keys.TOLERANCES, "the mission's tolerances (inspection criteria)"),
        "settings": Port(keys.INSPECTION, "the mission's inspection sweep (for parameters left out)"),
        "estimate": Port(keys.MACHINE_ESTIMATE, "filtered machine state"),
        "scans": Port(keys.LIDAR_SCANS, "LiDAR scans of this tick (recorded for LiDAR-based inspection)"),
        "extrinsics": EXTRINSICS_PORT,
        "zones": ZONES_PORT,
    }
    OUTPUT_PORTS = {
        "result": Port(keys.INSPECTION_RESULT, "error statistics of the reconstruction"),
        "elevation": Port(keys.ELEVATION_MAP, "the map with the reconstruction fused in"),
        "command": Port(keys.MACHINE_COMMAND, "velocities commanded this tick"),
    }

    class Config(LeafConfig):
        swing_range: degrees(gt=0, le=360) | None = Field(
            None, description="total swing of the sweep [deg]; default: the mission's")
        boom_angle: degrees(ge=-90, le=90) | None = Field(
            None, description="boom angle held during the sweep [deg]; default: the mission's")
        stereo_pairs: int | None = Field(None, ge=2, le=500,
                                         description="stereo pairs captured over the sweep; default: the mission's")
        min_pairs: int = Field(2, ge=2, description="fewest pairs a sweep may end with")
        sweep_speed: degrees(gt=0, le=60) = Field(8.0, description="fastest swing during the sweep [deg/s]; "
                                                                   "slower where the camera's rate needs it")
        compute_time: float = Field(5.0, gt=0, le=600, description="machine time after which a simulated run "
                                                                   "takes up the reconstruction [s]")
        max_compute_time: float = Field(120.0, gt=0, description="give up waiting for the plugin after this [s]")
        prior_rotation_sigma: degrees(gt=0, le=10) = Field(
            0.5, description="1-sigma error of the kinematic camera pose, each axis [deg]")
        prior_translation_sigma: float = Field(0.03, gt=0, le=1, description="... and of its position [m]")

    # ------------------------------------------------------------------ lifecycle

    def initialise(self) -> None:
        self._stage = "move"
        self._tracker: ReferenceTracker | None = None
        self._job: BackgroundJob[Reconstruction] | None = None
        self._pairs: list[StereoPair] = []
        self._scans: list[Any] = []
        self._share = current_share(self)
        now = self.context.now()
        self._record = self.context.log.begin_inspection(now)
        if self._share is None or self._share.empty:
            self._stage = "empty"
            return
        sweep = self._sweep_settings()
        if isinstance(sweep, str):
            self._stage, self._unset = "unset", sweep
            return
        machine = self.context.require_machine()
        state = estimated_state(self)
        c = self._sweep = sweep
        centre = share_bearing(self._share.polygon, self._share.base)
        self._swings = centre + np.linspace(-c.swing_range / 2.0, c.swing_range / 2.0, c.stereo_pairs)
        near_end = abs(wrap_angle(state.q[0] - self._swings[-1])) < abs(wrap_angle(state.q[0] - self._swings[0]))
        if near_end:  # sweep from the nearer end
            self._swings = self._swings[::-1]
        # unwrap the start so the move swings the short way round
        self._swings = self._swings + (state.q[0] + wrap_angle(self._swings[0] - state.q[0]) - self._swings[0])
        self._q_start = inspection_configuration(machine, float(self._swings[0]), c.boom_angle)
        self._q_end = inspection_configuration(machine, float(self._swings[-1]), c.boom_angle)
        hyd = machine.hydraulics
        self._acceleration = acceleration_limits(math.radians(machine.spec.swing.max_acceleration),
                                                 hyd.velocity_max, hyd.time_constant)
        move = with_ramps(allocate(np.stack([state.q, self._q_start]), hyd.reference_velocity, "inspect: move"),
                          self._acceleration)
        self._tracker = ReferenceTracker(self, move, now, EndTolerance(), label="inspect")
        self._next_capture = 0
        self.feedback_message = f"inspection {self._record.index}: moving to the sweep's start"

    def _sweep_settings(self) -> SweepSettings | str:
        """The sweep's parameters: this leaf's where given, the mission's ``inspection`` section otherwise
        (or what is missing)."""
        try:
            mission = self.read("settings")
        except KeyError:
            mission = None
        values = {}
        for name in ("swing_range", "boom_angle", "stereo_pairs"):
            value = getattr(self.config, name)
            if value is None:
                value = getattr(mission, name, None)
            if value is None:
                return f"{name} is not set, and the mission has no inspection section to take it from"
            values[name] = value
        return SweepSettings(**values)

    def update(self) -> Status:
        if self._stage == "unset":
            record = self._record
            record.status, record.end, record.reason = "failed", self.context.now(), self._unset
            self.feedback_message = f"{TaskError.NO_SWEEP_SETTINGS.tag()} {self._unset}"
            return Status.FAILURE
        if self._stage == "empty":  # nothing of the ROI is this base location's: nothing to prove here
            record = self._record
            record.status, record.end, record.reason = "skipped", self.context.now(), "the share is empty"
            self.write("result", None)
            self.feedback_message = f"inspection {record.index}: nothing to inspect, the share is empty"
            return Status.SUCCESS
        state = estimated_state(self)
        if self._stage == "sweep":  # the LiDAR scans of the sweep, for LiDAR-based inspection plugins
            self._scans.extend(self._read_or("scans", []))
        if self._stage in ("move", "sweep"):
            assert self._tracker is not None
            step = self._tracker.step(state)
            if step.status == Status.FAILURE:
                return self._fail(step.code, step.text)
            self.write("command", step.command)
            if self._stage == "sweep":
                self._capture(state)
            if step.status == Status.RUNNING:
                self.feedback_message = self._progress(step.text)
                return Status.RUNNING
            if self._stage == "move":
                self._begin_sweep(state)
                return Status.RUNNING
            return self._begin_reconstruction()
        return self._reconstructing()

    def terminate(self, new_status: Status) -> None:
        if getattr(self, "_job", None) is not None:
            self._job.cancel()
            self._job = None
        record = getattr(self, "_record", None)
        if new_status == Status.INVALID and record is not None and record.status == "running":
            neutral(self)
            record.status, record.end, record.reason = "stopped", self.context.now(), "stopped"

    # ------------------------------------------------------------------ stages

    def _begin_sweep(self, state: MachineState) -> None:
        machine = self.context.require_machine()
        c = self.config
        rate = float(machine.spec.sensors.stereo_camera.rate)
        step = abs(float(self._swings[1] - self._swings[0])) if len(self._swings) > 1 else self._sweep.swing_range
        speed = min(c.sweep_speed, 0.8 * step * rate)  # a pair per capture angle at the camera's rate
        v_ref = np.array(machine.hydraulics.reference_velocity, dtype=float)
        v_ref[0] = speed
        sweep = with_ramps(allocate(np.stack([state.q, self._q_end]), v_ref, "inspect: sweep"), self._acceleration)
        self._tracker = ReferenceTracker(self, sweep, state.time, EndTolerance(), label="inspect")
        self._stage = "sweep"
        self._capture(state)

    def _capture(self, state: MachineState) -> None:
        """Take the next pair once the swing has reached its capture angle (the camera may refuse: retried)."""
        if self._next_capture >= len(self._swings):
            return
        target = self._swings[self._next_capture]
        direction = np.sign(self._swings[-1] - self._swings[0]) or 1.0
        if direction * (state.q[0] - target) < -math.radians(0.5):
            return
        pair = self.context.require_backend().capture_stereo()
        if pair is None:
            return
        # the pose prior from the filtered joint state (the raw encoder is far noisier; its boom angle already
        # corrected by the calibration, behaviours/state.py) and the calibration's mounts (the nominal ones give
        # camera_pose's exactly); with a calibrate file's lenses and right camera, the pair rectified by them
        self._pairs.append(posed_pair(self, pair, state.q, state.base))
        self._next_capture += 1

    def _begin_reconstruction(self) -> Status:
        neutral(self)
        self.write("command", np.zeros(4))
        record = self._record
        record.pairs = len(self._pairs)
        if len(self._pairs) < self.config.min_pairs:
            return self._fail(TaskError.TOO_FEW_PAIRS, f"the sweep captured {len(self._pairs)} stereo pairs, "
                                                       f"at least {self.config.min_pairs} are needed")
        try:
            prior = self.call_plugin("mapping", "estimate") if "mapping" in self.context.plugins else None
        except PluginFault as fault:
            return self._fail(fault.code, fault.text)
        c = self.config
        capture = InspectionCapture(pairs=tuple(self._pairs), roi=np.array(self._share.polygon), prior=prior,
                                    scans=tuple(self._scans),
                                    pose_sigma=PoseSigma(c.prior_rotation_sigma, c.prior_translation_sigma))
        plugin: InspectionPlugin = self.context.plugins["inspection"]  # type: ignore[assignment]
        # through the plugin gate: a raise or a garbage reconstruction surfaces as a PluginFault at result()
        self._job = BackgroundJob("inspection", self.guarded("inspection", "reconstruct", plugin), self.context.now(),
                                  capture=capture)
        self._stage = "reconstruct"
        self.feedback_message = f"inspection {record.index}: reconstructing from {len(self._pairs)} stereo pairs"
        return Status.RUNNING

    def _reconstructing(self) -> Status:
        neutral(self)
        self.write("command", np.zeros(4))
        assert self._job is not None
        c = self.config
        waited = self.context.now() - self._job.start
        state = self._job.state(self.context.require_backend(), c.compute_time, c.max_compute_time)
        if state == JobState.TIMED_OUT:
            return self._fail(TaskError.RECONSTRUCTION_TIMEOUT, f"no reconstruction after {waited:.1f} s")
        if state == JobState.WAITING:
            self.feedback_message = f"inspection {self._record.index}: reconstructing ({waited:.1f} s)"
            return Status.RUNNING
        try:
            reconstruction = self._job.result()
        except PluginFault as fault:  # this inspection fails with the table's code; the runner ends the mission
            self._job = None
            return self._fail(TaskError.RECONSTRUCTION_FAILED, fault.text)
        self._job = None
        return self._judge(reconstruction)

    def _judge(self, reconstruction: Reconstruction) -> Status:
        tolerances = self.read("tolerances")
        stats = inspection_stats(reconstruction.height_map(), self.read("target"), self._share.polygon,
                                 float(tolerances.final))
        if stats.cells == 0:
            return self._fail(TaskError.RECONSTRUCTION_FAILED, "the reconstruction covers none of the share")
        record = self._record
        mapper = self.context.plugins.get("mapping")
        if mapper is not None:
            try:
                fused = self.guarded("mapping", "fuse", mapper, passthrough=(NotImplementedError,))
                record.info["map_cells_fused"] = float(fused(reconstruction.height_map()))
                self.write("elevation", self.call_plugin("mapping", "estimate"))
            except NotImplementedError as why:  # the verdict stands; re-digging then follows the LiDAR map
                record.info["map_cells_fused"] = 0.0
                record.reason = str(why)
            except PluginFault as fault:  # the map is in doubt: the inspection fails, saying why
                return self._fail(fault.code, fault.text)
        record.stats = stats.as_dict()
        record.timings = dict(reconstruction.timings)
        record.info = {**reconstruction.info, **record.info}
        record.reconstruction = reconstruction
        record.roi = np.array(self._share.polygon)
        record.status, record.end = "success", self.context.now()
        self.context.log.span(f"base {record.base_index + 1}", "inspect", record.start, record.end, True)
        self.write("result", stats)
        self.feedback_message = (f"inspection {record.index}: mean |error| {stats.mean_abs * 100:.1f} cm, std "
                                 f"{stats.std_abs * 100:.1f} cm, coverage {stats.coverage:.0%} over "
                                 f"{stats.area_m2:.1f} m^2 ({reconstruction.compute_s:.1f} s of compute)")
        return Status.SUCCESS

    # ------------------------------------------------------------------ helpers

    def _read_or(self, port: str, default: Any) -> Any:
        try:
            value = self.read(port)
        except KeyError:
            return default
        return default if value is None else value

    def _progress(self, text: str) -> str:
        index = self._record.index
        if self._stage == "move":
            return f"inspection {index}: moving to the sweep's start ({text})"
        return f"inspection {index}: sweeping, {len(self._pairs)} of {len(self._swings)} pairs ({text})"

    def _fail(self, code: TaskError, text: str) -> Status:
        neutral(self)
        self.write("command", np.zeros(4))
        record = self._record
        record.status, record.end, record.code, record.reason = "failure", self.context.now(), int(code), text
        self.context.log.span(f"base {record.base_index + 1}", "inspect", record.start, record.end, False)
        self.feedback_message = f"{code.tag()} {text}"
        return Status.FAILURE


class InspectionPassed(Leaf):
    """SUCCESS when the latest inspection meets the pass criteria (the mission's ``tolerances.inspection``)."""

    condition = True
    summary = "inspection result meets the pass criteria"
    INPUT_PORTS = {
        "result": Port(keys.INSPECTION_RESULT, "error statistics of the latest inspection"),
        "tolerances": Port(keys.TOLERANCES, "the mission's tolerances"),
    }

    class Config(LeafConfig):
        max_mean_abs_error: float | None = Field(None, gt=0, description="[m]; default: the mission's")
        max_error_std: float | None = Field(None, gt=0, description="[m]; default: the mission's")
        min_coverage: float | None = Field(None, gt=0, le=1, description="share of ROI cells reconstructed; "
                                                                        "default: the mission's")

    def update(self) -> Status:
        try:
            stats: InspectionStats | None = self.read("result")
        except KeyError:
            stats = None
        log = self.context.log
        if stats is None:
            if log.inspections and log.inspections[-1].status == "skipped":
                log.inspections[-1].passed = True
                self.feedback_message = "nothing to inspect here: passed"
                return Status.SUCCESS
            self.feedback_message = "no inspection result yet"
            return Status.FAILURE
        criteria = self._criteria()
        passed = stats.passed(criteria)
        if log.inspections:
            log.inspections[-1].passed = passed
        self.feedback_message = "inspection passed" if passed else "inspection failed: " + "; ".join(
            failed_criteria(stats, criteria))
        return Status.SUCCESS if passed else Status.FAILURE

    def _criteria(self) -> Criteria:
        c = self.config
        try:
            mission = self.read("tolerances").inspection
        except (KeyError, AttributeError):
            mission = None
        values = {}
        for name in ("max_mean_abs_error", "max_error_std", "min_coverage"):
            value = getattr(c, name)
            if value is None:
                if mission is None:
                    raise LookupError(f"no {name}: neither a parameter nor the mission's tolerances.inspection")
                value = getattr(mission, name)
            values[name] = float(value)
        return Criteria(**values)


@dataclass(frozen=True)
class Criteria:
    """When an inspection passes (the fields of the mission's ``tolerances.inspection``)."""

    max_mean_abs_error: float
    max_error_std: float
    min_coverage: float


def failed_criteria(stats: InspectionStats, criteria: Criteria) -> list[str]:
    """Each criterion the inspection misses, as a sentence for the operator."""
    reasons = []
    if stats.cells == 0:
        return ["nothing of the share was reconstructed"]
    if stats.mean_abs > criteria.max_mean_abs_error:
        reasons.append(f"mean |error| {stats.mean_abs * 100:.1f} cm > {criteria.max_mean_abs_error * 100:.1f} cm")
    if stats.std_abs > criteria.max_error_std:
        reasons.append(f"error std {stats.std_abs * 100:.1f} cm > {criteria.max_error_std * 100:.1f} cm")
    if stats.coverage < criteria.min_coverage:
        reasons.append(f"coverage {stats.coverage:.0%} < {criteria.min_coverage:.0%}")
    return reasons
