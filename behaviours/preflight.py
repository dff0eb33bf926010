"""Checks before the first dig: the backend is healthy, calibration present, the target reachable."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.calibration.extrinsics import SENSORS, Extrinsics, ExtrinsicsError, load_extrinsics
from earthcut.model.reach import reach, sample_outline
from earthcut.model.terrain import heights

from . import keys
from .errors import TaskError
from .leaf import Leaf, LeafConfig, Port
from .safety import stopping_faults


class BackendHealthy(Leaf):
    """SUCCESS when the backend reports no stopping fault and a recent machine state.

    Every tick:

    ==========================================  ===========================================
    the backend                                 answer
    ==========================================  ===========================================
    a stopping fault raised                     FAILURE, naming the latest
    state older than ``max_state_age``          FAILURE, with its age
    otherwise                                   SUCCESS
    ==========================================  ===========================================
    """

    condition = True
    summary = "backend up, no stopping fault, state recent"

    class Config(LeafConfig):
        max_state_age: float = Field(1.0, gt=0, description="oldest acceptable joint-state sample [s]")

    def update(self) -> Status:
        backend = self.context.require_backend()
        stopping = stopping_faults(backend)
        if stopping:
            self.feedback_message = f"stopping fault: {stopping[-1].source}: {stopping[-1].message}"
            return Status.FAILURE
        age = backend.now() - backend.state().time
        if age > self.config.max_state_age:
            self.feedback_message = f"machine state is {age:.2f} s old (limit {self.config.max_state_age:g} s)"
            return Status.FAILURE
        self.feedback_message = f"healthy (state {age:.2f} s old)"
        return Status.SUCCESS


class CalibrationLoaded(Leaf):
    """SUCCESS when the sensor extrinsics come from a usable calibration file, or from the machine file's
    nominal mounts where the mission allows it (the default in simulation); writes them to ``extrinsics``.

    The extrinsics (:class:`~earthcut.model.calibration.extrinsics.Extrinsics`: each sensor's mount in its
    link frame and the boom-angle offset) are what ``UpdateLandscape`` and ``Inspect`` compose the sensors'
    poses from, re-posing the backend's scans and pairs before the mapping and inspection plugins see them.
    ``source`` says where they came from (``"nominal"`` or the file's path) for the report. A file is either
    what ``earthcut calibrate`` writes (its ``sensors_to_vehicle`` section; its ``machine`` must be the
    mission's and each sensor on the machine file's link) or a YAML mapping of the sensors to
    ``{xyz: [x, y, z], rpy: [r, p, y]}`` (metres, degrees; each mount in its link frame, no boom-angle offset);
    both LiDARs and the stereo camera must be in it.

    Every tick (``allow_nominal`` unset: yes in simulation, no on a real-time backend):

    ==========================================  ===========================================
    the mission's ``calibration``               answer
    ==========================================  ===========================================
    no file, nominal allowed                    ``source`` = "nominal", ``extrinsics`` the
                                                machine file's; SUCCESS
    no file, nominal not allowed                FAILURE ``NO_CALIBRATION``
    a file that cannot be read, is not YAML,    FAILURE ``BAD_CALIBRATION``, saying what
    lacks a sensor or its numbers, or was
    calibrated on another machine
    a usable file                               ``source`` = its path, ``extrinsics`` the
                                                file's; SUCCESS
    ==========================================  ===========================================
    """

    condition = True
    summary = "sensor extrinsics from a calibration file, or nominal where allowed"
    INPUT_PORTS = {"calibration": Port(keys.CALIBRATION, "the mission's calibration section")}
    OUTPUT_PORTS = {"source": Port(keys.CALIBRATION_SOURCE, "where the extrinsics came from"),
                    "extrinsics": Port(keys.EXTRINSICS, "the sensor extrinsics the leaves pose scans and pairs from")}

    SENSORS = SENSORS

    def update(self) -> Status:
        try:
            settings = self.read("calibration")
        except KeyError:
            settings = None
        path = getattr(settings, "file", None)
        allow_nominal = getattr(settings, "allow_nominal", None)
        if allow_nominal is None:
            allow_nominal = not self.context.require_backend().realtime
        machine = self.context.require_machine()
        if path is None:
            if not allow_nominal:
                return self._fail(TaskError.NO_CALIBRATION, "no calibration file, and the mission does not allow "
                                                            "the machine file's nominal extrinsics")
            self.write("source", "nominal")
            self._publish(Extrinsics.from_machine(machine))
            self.feedback_message = "nominal extrinsics of the machine file (allowed by the mission)"
            return Status.SUCCESS
        try:
            extrinsics = load_extrinsics(Path(path), machine)
        except ExtrinsicsError as problem:
            return self._fail(TaskError.BAD_CALIBRATION, f"{path}: {problem}")
        self.write("source", str(path))
        self._publish(extrinsics)
        self.feedback_message = (f"calibration file {path} applied (boom-angle offset "
                                 f"{math.degrees(extrinsics.boom_angle_offset):.3f} deg)")
        return Status.SUCCESS

    def _publish(self, extrinsics: Extrinsics) -> None:
        """The extrinsics for the leaves that pose scans and pairs (the blackboard) and for every measured state,
        whose boom angle is corrected by their offset from now on (the context, :func:`.state.measured_state`)."""
        self.write("extrinsics", extrinsics)
        self.context.extrinsics = extrinsics

    def _fail(self, code: TaskError, text: str) -> Status:
        self.feedback_message = f"{code.tag()} {text}"
        return Status.FAILURE


class TargetReachable(Leaf):
    """SUCCESS when every point of the ROI outline can be worked from some base location.

    Every tick, the ROI outline sampled every 0.5 m at the target's height:

    ==========================================  ===========================================
    situation                                   answer
    ==========================================  ===========================================
    ROI, base locations or target not on the    FAILURE, naming the missing key
    blackboard
    a point no base location reaches            FAILURE, naming the point
    every point within reach                    SUCCESS
    ==========================================  ===========================================
    """

    condition = True
    summary = "ROI outline within reach at target height"
    INPUT_PORTS = {
        "roi": Port(keys.ROI, "region of interest polygon (N, 2) [m]"),
        "base_locations": Port(keys.BASE_LOCATIONS, "base locations to work from"),
        "target": Port(keys.TARGET, "target landscape"),
    }

    def update(self) -> Status:
        machine = self.context.require_machine()
        try:
            roi, bases, target = self.read("roi"), self.read("base_locations"), self.read("target")
        except KeyError as exc:
            self.feedback_message = f"missing mission data on the blackboard: {exc}"
            return Status.FAILURE
        points, _ = sample_outline(roi)
        z = heights(target, points[:, 0], points[:, 1])
        covered = reach(machine.reach_table, bases, points, z[:, None]).covered
        if not covered.all():
            x, y = points[int(np.argmin(covered))]
            self.feedback_message = f"ROI point ({x:.2f}, {y:.2f}) is out of reach of every base location"
            return Status.FAILURE
        self.feedback_message = f"all {len(points)} outline points within reach"
        return Status.SUCCESS
