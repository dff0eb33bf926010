"""``MoveBase``: the crawler to the base location on the blackboard, then relocalise.

A machine knows where its crawler is from track odometry, which slips on every drive;
the backend poses its states and scans from that odometry. ``MoveBase`` drives, then
registers the cabin LiDAR's scans taken after the move against those taken before it
(the mapping plugin's ``relocalise``: scan registration with a degenerate-geometry
check that keeps odometry rather than accept a wrong fit), and composes the answer
into the context's ``base_correction``, which every leaf's state and scan then carry.

Stages, tick by tick:

========== ================================================ ==========================
stage      what happens                                     ends
========== ================================================ ==========================
check      estimated pose within tolerance of the target    SUCCESS (no move needed)
before     valves neutral; cabin scans recorded             after ``scan_time``
drive      ``drive_base`` once (the target carried into     the backend stops
           odometry's frame); map held (``localised``
           false); valves neutral
settle     valves neutral                                   after ``settle_time``
after      cabin scans recorded                             after ``scan_time``
relocalise ``relocalise(before, after)`` in a worker        answer taken up (sim: at
           (as planning: taken up at a fixed machine time   ``relocalise_time``)
           in simulation)
arrive     correction composed, map released; within        SUCCESS; else ``drive``
           tolerance?                                       again, FAILURE after
                                                            ``max_drives``
========== ================================================ ==========================

FAILURE with ``DRIVE_TIMEOUT`` when a drive runs past ``max_drive_time`` or the crawler
stops off target ``max_drives`` times. Without a mapping plugin the pose stays odometry's
and the arrival record says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.frames import BasePose, wrap_angle
from earthcut.model.localisation import BaseCorrection, pose_error
from earthcut.model.units import degrees

from . import keys
from .background import BackgroundJob, JobState
from .errors import TaskError
from .leaf import Leaf, LeafConfig, Port
from .reference_tracking import neutral
from .state import base_number, measured_state


@dataclass
class ArrivalRecord:
    """One arrival at a base location, for the report (the runner adds the truth)."""

    base_index: int
    time: float
    drives: int
    pose: BasePose  # estimated (odometry corrected by relocalisation)
    odometry: BasePose
    method: str  # "scan_registration", "partial_registration" (a direction kept from odometry) or "odometry"
    reason: str
    correction_m: float  # how far this relocalisation moved the pose estimate
    correction_deg: float  # ... and turned it
    rms_m: float | None = None
    points: int | None = None
    relocalise_ms: float | None = None

    def as_dict(self) -> dict[str, Any]:
        pose, odo = self.pose, self.odometry
        return {"base_index": self.base_index + 1, "time": self.time, "drives": self.drives,
                "pose": [pose.x, pose.y, pose.z, math.degrees(pose.yaw)],
                "odometry_pose": [odo.x, odo.y, odo.z, math.degrees(odo.yaw)],
                "method": self.method, "reason": self.reason, "correction_m": self.correction_m,
                "correction_deg": self.correction_deg, "rms_m": self.rms_m, "points": self.points,
                "relocalise_ms": self.relocalise_ms}


class MoveBase(Leaf):
    """Drive the crawler to the base location on the blackboard and relocalise (see the module docstring)."""

    summary = "crawler to the next base location, then relocalise by scan registration"
    requires = ("mapping",)
    INPUT_PORTS = {"target": Port(keys.BASE_LOCATION, "the base location to drive to"),
                   "base_locations": Port(keys.BASE_LOCATIONS, "all base locations, in visiting order"),
                   "scans": Port(keys.LIDAR_SCANS, "the LiDAR scans of this tick (recorded around the move)")}

    class Config(LeafConfig):
        position_tolerance: float = Field(0.2, gt=0, description="arrival tolerance [m]")
        heading_tolerance: degrees(gt=0, le=45) = Field(3.0, description="arrival heading tolerance [deg]")
        max_drive_time: float = Field(600.0, gt=0, description="give up a drive after this [s]")
        max_drives: int = Field(3, ge=1, description="drives (the first and corrections) before giving up")
        sensor: str = Field("cabin_lidar", description="the LiDAR whose scans are registered")
        scan_time: float = Field(1.0, gt=0, le=30, description="scans recorded before and after the move [s]")
        settle_time: float = Field(0.5, ge=0, le=30, description="wait after the crawler stops [s]")
        relocalise_time: float = Field(1.0, gt=0, le=60, description="machine time after which a simulated run "
                                                                     "takes up the relocalisation [s]")
        max_relocalise_time: float = Field(30.0, gt=0, description="give up waiting for it after this [s] "
                                                                   "(odometry is kept)")

    def initialise(self) -> None:
        self._target: BasePose = self.read("target")
        self._stage = "check"
        self._drives = 0
        self._before: list[Any] = []
        self._after: list[Any] = []
        self._job: BackgroundJob[Any] | None = None
        self._start = self.context.now()
        log = self.context.log
        bases = list(self.read("base_locations"))
        log.base_count = len(bases)
        log.base_index = base_number(self._target, bases, log.base_index)

    def terminate(self, new_status: Status) -> None:
        if self._job_running():
            self._job.cancel()  # type: ignore[union-attr]
            self._job = None
        if new_status == Status.INVALID or not self.context.localised:
            self.context.localised = True  # never leave the map held

    # ------------------------------------------------------------------ ticks

    def update(self) -> Status:
        neutral(self)
        now = self.context.now()
        if self._stage == "check":
            distance, heading = self._offset()
            if self._arrived(distance, heading):
                self.feedback_message = f"at base location {self._number()} ({distance:.2f} m)"
                return Status.SUCCESS
            self._stage, self._stage_start = "before", now
        if self._stage == "before":
            self._record(self._before)
            if now - self._stage_start + 1e-9 < self.config.scan_time:
                self.feedback_message = f"recording scans before the move to base location {self._number()}"
                return Status.RUNNING
            return self._drive(now)
        if self._stage == "drive":
            return self._driving(now)
        if self._stage == "settle":
            if now - self._stage_start + 1e-9 < self.config.settle_time:
                self.feedback_message = "crawler stopped: settling"
                return Status.RUNNING
            self._stage, self._stage_start, self._after = "after", now, []
        if self._stage == "after":
            self._record(self._after)
            if now - self._stage_start + 1e-9 < self.config.scan_time:
                self.feedback_message = "recording scans after the move"
                return Status.RUNNING
            self._start_relocalisation(now)
        return self._relocalising(now)

    # ------------------------------------------------------------------ stages

    def _drive(self, now: float) -> Status:
        backend = self.context.require_backend()
        self._drives += 1
        odometry_target = self.context.base_correction.inverse().pose(self._target)
        self.context.localised = False
        backend.drive_base(odometry_target)
        self._stage, self._stage_start = "drive", now
        self.feedback_message = f"driving to base location {self._number()}"
        return Status.RUNNING

    def _driving(self, now: float) -> Status:
        distance, _ = self._offset()
        if self.context.require_backend().state().moving_base:
            if now - self._stage_start > self.config.max_drive_time:
                self.feedback_message = f"{TaskError.DRIVE_TIMEOUT.tag()} still driving, {distance:.1f} m to go"
                return Status.FAILURE
            self.feedback_message = f"driving to base location {self._number()}: {distance:.1f} m"
            return Status.RUNNING
        self.context.log.span(f"base {self._number()}", "move", self._stage_start, now, True)
        self._stage, self._stage_start = "settle", now
        return Status.RUNNING

    def _start_relocalisation(self, now: float) -> None:
        self._stage, self._stage_start = "relocalise", now
        mapper = self.context.plugins.get("mapping")
        relocalise = getattr(mapper, "relocalise", None)
        if relocalise is None:
            self._job = None
            return
        self._job = BackgroundJob("relocalise", relocalise, now, before=list(self._before), after=list(self._after))

    def _relocalising(self, now: float) -> Status:
        answer = None
        if self._job is not None:
            state = self._job.state(self.context.require_backend(), self.config.relocalise_time,
                                    self.config.max_relocalise_time)
            if state == JobState.WAITING:
                self.feedback_message = f"relocalising ({now - self._stage_start:.1f} s)"
                return Status.RUNNING
            if state == JobState.READY:
                try:
                    answer = self._job.result()
                except Exception as error:  # noqa: BLE001 - a plugin's failure keeps odometry, with the reason
                    answer = f"relocalisation raised {type(error).__name__}: {error}"
            else:
                self._job.cancel()
                answer = f"relocalisation gave no answer in {self.config.max_relocalise_time:.0f} s"
            self._job = None
        return self._arrive(now, answer)

    def _arrive(self, now: float, answer: Any) -> Status:
        odometry = self.context.require_backend().state().base
        if answer is None or isinstance(answer, str):
            method = "odometry"
            reason = answer or "no mapping plugin to relocalise with: odometry kept"
            correction, rms, points, ms = BaseCorrection(), None, None, None
        else:
            method, reason, correction = answer.method, answer.reason, answer.correction
            rms, points, ms = answer.rms_m, answer.points, 1e3 * answer.time_s
        before = self.context.base_correction.pose(odometry)
        self.context.base_correction = self.context.base_correction.then(correction)
        self.context.localised = True
        pose = self.context.base_correction.pose(odometry)
        moved, turned = pose_error(pose, before)
        self.context.log.arrivals.append(ArrivalRecord(
            self.context.log.base_index, now, self._drives, pose, odometry, method, reason,
            moved, math.degrees(turned), rms, points, ms))
        distance, heading = self._offset()
        if self._arrived(distance, heading):
            self.feedback_message = (f"arrived at base location {self._number()} ({distance:.2f} m; "
                                     f"{method.replace('_', ' ')}: {reason})")
            return Status.SUCCESS
        if self._drives >= self.config.max_drives:
            self.feedback_message = (f"{TaskError.DRIVE_TIMEOUT.tag()} stopped {distance:.2f} m, "
                                     f"{np.degrees(heading):.1f} deg from the base location after "
                                     f"{self._drives} drives")
            return Status.FAILURE
        self._before = self._after  # the scans after this drive are the reference of the next
        return self._drive(now)

    # ------------------------------------------------------------------ helpers

    def _record(self, into: list[Any]) -> None:
        try:
            scans = self.read("scans") or []
        except KeyError:
            scans = []
        into.extend(s for s in scans if s.sensor == self.config.sensor)

    def _offset(self) -> tuple[float, float]:
        base = measured_state(self).base
        distance = math.hypot(base.x - self._target.x, base.y - self._target.y)
        return distance, abs(float(wrap_angle(base.yaw - self._target.yaw)))

    def _arrived(self, distance: float, heading: float) -> bool:
        return distance <= self.config.position_tolerance and heading <= self.config.heading_tolerance

    def _number(self) -> int:
        return self.context.log.base_index + 1

    def _job_running(self) -> bool:
        return getattr(self, "_job", None) is not None
