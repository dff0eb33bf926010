"""``AreaClear?``: no person or vehicle in the machine's swing envelope or travel path, every tick.

One of the safety guard's conditions (docs/site-safety.md, "People and obstacles"). Every tick it
runs :class:`~earthcut.model.intrusion.IntrusionWatch` on the tick's LiDAR scans (site frame, as
``UpdateLandscape`` re-posed them), the filtered machine state and the elevation map: points in the
swing envelope (the current reach, enlarged by the stopping distance and the approach of a person
over the reaction time) and the travel path that the map, the machine's own boxes and the bucket's
load do not explain, clustered and seen over ``persist`` consecutive scans.

A detection does not fail the task: it *holds* it. The valves go neutral (and a base move's travel
stops) before the answer, in the tick that sees it; ``OBSTACLE_IN_ENVELOPE`` (715) with the
cluster's position and distance goes into the feedback and the mission log (the report's
``intrusions``); the condition answers RUNNING, which the guard (:class:`~.flow.ConditionGuard`)
takes as a hold: the task beneath is not ticked, and keeps its state. The machine time held is left
out of the running phase's reference time (``MissionContext.held_s``), so the task resumes where it
was. It resumes only when the area has been clear for ``clear_s`` of machine time **and** an
operator has confirmed after that (the operator station's RESUME, ``earthcut resume-run RUN``,
counted by the runner on ``/operator/confirmations``); ``confirm: false`` resumes on the clear time
alone (for tests and demonstrations only).

Every tick (a *cluster*: unexplained points that have persisted):

==========================================  ===========================================
situation                                   answer
==========================================  ===========================================
``enabled: false``                          SUCCESS, "area watch off"
no map or no estimate yet                   SUCCESS, "waiting for the map" (nothing to
                                            compare points with)
not holding, no cluster                     SUCCESS, "area clear"
not holding, a cluster                      valves neutral, travel halted; 715 recorded;
                                            RUNNING (the hold begins)
holding, a cluster                          valves neutral; RUNNING, naming it
holding, clear for less than ``clear_s``    valves neutral; RUNNING, the time left
holding, clear ``clear_s``, no operator     valves neutral; RUNNING, "waiting for an
confirmation since                          operator's confirmation"
holding, clear ``clear_s``, confirmed       SUCCESS: the hold ends, the task resumes
==========================================  ===========================================
"""

from __future__ import annotations

import time as wall
from collections import deque

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.grid import HeightMap
from earthcut.model.intrusion import Cluster, IntrusionWatch, WatchSettings

from . import keys
from .errors import TaskError
from .leaf import Leaf, LeafConfig, Port
from .reference_tracking import neutral
from .state import estimated_state

_DEFAULTS = WatchSettings()


class AreaClear(Leaf):
    """SUCCESS while no person or vehicle is in the swing envelope; RUNNING (a hold, valves neutral) from a
    detection until the area is clear and an operator confirms."""

    condition = True
    summary = "no unexplained LiDAR points (a person, a vehicle) in the swing envelope or travel path"
    INPUT_PORTS = {
        "scans": Port(keys.LIDAR_SCANS, "the LiDAR scans of this tick, site-posed (UpdateLandscape's)",
                      required=False),
        "elevation": Port(keys.ELEVATION_MAP, "current elevation estimate", required=False),
        "estimate": Port(keys.MACHINE_ESTIMATE, "filtered machine state"),
        "base_location": Port(keys.BASE_LOCATION, "where a base move drives to", required=False),
        "confirmations": Port(keys.OPERATOR_CONFIRMATIONS, "operator confirmations so far (the runner's count of "
                                                           "the operator station's RESUMEs)", required=False),
    }

    class Config(LeafConfig):
        enabled: bool = Field(True, description="off: always SUCCESS")
        stopping_time: float = Field(_DEFAULTS.stopping_time, gt=0, le=10,
                                     description="stopping time from the neutral command to rest the envelope "
                                                 "covers [s]")
        approach_speed: float = Field(_DEFAULTS.approach_speed, ge=0, le=20,
                                      description="speed a person or vehicle is assumed to approach at [m/s]")
        clearance: float = Field(_DEFAULTS.clearance, ge=0, le=20,
                                 description="distance to keep from them once stopped [m]")
        persist: int = Field(_DEFAULTS.persist, ge=1, le=50, description="consecutive scans a cluster must be in")
        min_points: int = Field(_DEFAULTS.min_points, ge=1, description="points a cluster needs")
        above_ground: float = Field(_DEFAULTS.above_ground, gt=0, le=3,
                                    description="points this far above the mapped ground are not ground [m]")
        clear_s: float = Field(3.0, ge=0, le=600, description="machine time the area must stay clear [s]")
        confirm: bool = Field(True, description="an operator's confirmation is needed to resume (off: tests only)")

    def initialise(self) -> None:
        if getattr(self, "_watch", None) is None:
            self._watch: IntrusionWatch | None = None
            self._holding = False
            self._clear_since: float | None = None
            self._baseline = 0
            self._last_now: float | None = None
            self._record: dict | None = None
            self.tick_ms: deque[float] = deque(maxlen=100_000)  # wall time of each tick [ms] (the newest)

    def _settings(self) -> WatchSettings:
        c = self.config
        return WatchSettings(stopping_time=c.stopping_time, approach_speed=c.approach_speed, clearance=c.clearance,
                             persist=c.persist, min_points=c.min_points, above_ground=c.above_ground)

    def update(self) -> Status:
        if not self.config.enabled:
            self.feedback_message = "area watch off"
            return Status.SUCCESS
        started = wall.perf_counter()
        try:
            return self._update()
        finally:
            self.tick_ms.append(1e3 * (wall.perf_counter() - started))

    def _update(self) -> Status:
        now = self.context.now()
        if self._holding and self._last_now is not None:
            self.context.held_s += max(now - self._last_now, 0.0)
        self._last_now = now
        try:
            estimate = estimated_state(self)
        except KeyError:
            estimate = None
        elevation: HeightMap | None = self._optional("elevation")
        if estimate is None or (elevation is None and self._watch is None):
            self.feedback_message = "waiting for the map"
            return self._hold_answer() if self._holding else Status.SUCCESS
        if self._watch is None:
            self._watch = IntrusionWatch(self.context.require_machine(), self._settings())
        scans = self._optional("scans") or []
        points = (np.concatenate([s.points_site() for s in scans]) if scans else np.zeros((0, 3)))
        travel = self._optional("base_location") if estimate.moving_base else None
        clusters = self._watch.update(now, points, estimate.q, estimate.base, estimate.q_rate, elevation,
                                      travel_to=travel, held=self._holding, scanned=bool(scans))
        confirmations = int(self._optional("confirmations") or 0)
        if clusters:
            if not self._holding:
                self._begin_hold(now, clusters[0])
            self._clear_since = None
            self._baseline = confirmations  # a confirmation given while someone is there does not count
            self._record["clusters_seen"] += 1  # type: ignore[index]
            self._record["closest_m"] = min(self._record["closest_m"], clusters[0].distance)  # type: ignore[index]
            self.feedback_message = f"{TaskError.OBSTACLE_IN_ENVELOPE.tag()} holding: {clusters[0].sentence()}"
            return self._hold_answer()
        if not self._holding:
            self.feedback_message = "area clear"
            return Status.SUCCESS
        if self._clear_since is None:
            self._clear_since = now
            self._baseline = confirmations
        clear_for = now - self._clear_since
        if clear_for + 1e-9 < self.config.clear_s:
            self.feedback_message = (f"{TaskError.OBSTACLE_IN_ENVELOPE.tag()} holding: area clear for "
                                     f"{clear_for:.1f} of {self.config.clear_s:g} s")
            return self._hold_answer()
        if self.config.confirm and confirmations <= self._baseline:
            self.feedback_message = (f"{TaskError.OBSTACLE_IN_ENVELOPE.tag()} holding: area clear for "
                                     f"{clear_for:.1f} s; waiting for an operator's confirmation "
                                     f"(earthcut resume-run RUN)")
            return self._hold_answer()
        self._end_hold(now, "confirmed" if self.config.confirm else "clear")
        self.feedback_message = f"area clear for {clear_for:.1f} s{', confirmed' if self.config.confirm else ''}: " \
                                f"resuming"
        return Status.SUCCESS

    # ------------------------------------------------------------------ the hold

    def _stop_machine(self) -> None:
        neutral(self)
        backend = self.context.require_backend()
        halt = getattr(backend, "halt_travel", None)  # the travel valves too (the sim; CAN: neutral stops it)
        if callable(halt) and estimated_state(self).moving_base:
            halt()

    def _hold_answer(self) -> Status:
        self._stop_machine()
        return Status.RUNNING

    def _begin_hold(self, now: float, cluster: Cluster) -> None:
        self._stop_machine()
        self._holding = True
        c = cluster
        text = f"{TaskError.OBSTACLE_IN_ENVELOPE.tag()} {c.sentence()}"
        self._record = {"code": int(TaskError.OBSTACLE_IN_ENVELOPE), "start_s": now, "end_s": None,
                        "position": [round(float(v), 3) for v in c.centre],
                        "nearest": [round(float(v), 3) for v in c.nearest], "distance_m": round(c.distance, 3),
                        "closest_m": c.distance, "points": c.points, "height_m": round(c.height, 2),
                        "envelope_radius_m": round(self._watch.last_envelope.radius, 2)  # type: ignore[union-attr]
                        if self._watch is not None and self._watch.last_envelope is not None else None,
                        "message": text, "clusters_seen": 0, "resumed_by": None}
        self.context.log.intrusions.append(self._record)

    def _end_hold(self, now: float, how: str) -> None:
        self._holding = False
        self._clear_since = None
        if self._record is not None:
            self._record["end_s"] = now
            self._record["held_s"] = now - self._record["start_s"]
            self._record["resumed_by"] = how
            self._record["closest_m"] = round(float(self._record["closest_m"]), 3)
            self.context.log.span("safety", "person or vehicle", self._record["start_s"], now, False)
        self._record = None

    def _optional(self, port: str):
        try:
            return self.read(port)
        except KeyError:
            return None

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and getattr(self, "_holding", False):
            neutral(self)  # stopped from above while holding: the machine stays still
