"""Checks before the first dig: the backend is healthy, calibration present, the target reachable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from py_trees.common import Status
from pydantic import Field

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
    """SUCCESS when the sensor extrinsics come from a readable calibration file, or from the machine file's
    nominal mounts where the mission allows it (the default in simulation).

    Writes where they came from to ``source`` (``"nominal"`` or the file's path) for the
    report. A calibration file is a YAML mapping of sensor mount names to ``{xyz: [x, y, z],
    rpy: [r, p, y]}`` (metres, degrees); every LiDAR and the stereo camera must be in it.
    Applying a file's extrinsics to the machine model comes with the calibration issue;
    until then a file is checked, reported, and the nominal mounts are still what the
    plugins use — the report says so.

    Every tick (``allow_nominal`` unset: yes in simulation, no on a real-time backend):

    ==========================================  ===========================================
    the mission's ``calibration``               answer
    ==========================================  ===========================================
    no file, nominal allowed                    ``source`` = "nominal"; SUCCESS
    no file, nominal not allowed                FAILURE ``NO_CALIBRATION``
    a file that cannot be read, is not YAML or  FAILURE ``BAD_CALIBRATION``, saying what
    lacks a sensor's ``xyz``/``rpy``
    a usable file                               ``source`` = its path; SUCCESS
    ==========================================  ===========================================
    """

    condition = True
    summary = "sensor extrinsics from a calibration file, or nominal where allowed"
    INPUT_PORTS = {"calibration": Port(keys.CALIBRATION, "the mission's calibration section")}
    OUTPUT_PORTS = {"source": Port(keys.CALIBRATION_SOURCE, "where the extrinsics came from")}

    SENSORS = ("cabin_lidar", "boom_lidar", "stereo_camera")

    def update(self) -> Status:
        try:
            settings = self.read("calibration")
        except KeyError:
            settings = None
        path = getattr(settings, "file", None)
        allow_nominal = getattr(settings, "allow_nominal", None)
        if allow_nominal is None:
            allow_nominal = not self.context.require_backend().realtime
        if path is None:
            if not allow_nominal:
                return self._fail(TaskError.NO_CALIBRATION, "no calibration file, and the mission does not allow "
                                                            "the machine file's nominal extrinsics")
            self.write("source", "nominal")
            self.feedback_message = "nominal extrinsics of the machine file (allowed by the mission)"
            return Status.SUCCESS
        problem = calibration_problem(Path(path), self.SENSORS)
        if problem:
            return self._fail(TaskError.BAD_CALIBRATION, f"{path}: {problem}")
        self.write("source", str(path))
        self.feedback_message = f"calibration file {path} read (extrinsics checked; applied with the calibration issue)"
        return Status.SUCCESS

    def _fail(self, code: TaskError, text: str) -> Status:
        self.feedback_message = f"{code.tag()} {text}"
        return Status.FAILURE


def calibration_problem(path: Path, sensors: tuple[str, ...]) -> str:
    """Why a calibration file is unusable ("" when it is usable)."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        return f"cannot read it ({exc.strerror or exc})"
    except yaml.YAMLError as exc:
        return f"not YAML ({exc})"
    if not isinstance(data, dict):
        return "expected a mapping of sensor names to {xyz, rpy}"
    for name in sensors:
        entry = data.get(name)
        if not isinstance(entry, dict):
            return f"no extrinsics for {name}"
        for field, size in (("xyz", 3), ("rpy", 3)):
            value = entry.get(field)
            if not (isinstance(value, list) and len(value) == size
                    and all(isinstance(v, (int, float)) and np.isfinite(v) for v in value)):
                return f"{name}.{field}: expected a list of {size} finite numbers"
    return ""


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
