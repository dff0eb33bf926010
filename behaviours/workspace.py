"""``WithinWorkspace?``: the arm's strokes, its body boxes against the mapped ground and the site's zones, every tick.

One of the safety guard's conditions. It fails when a measured cylinder length is beyond
its stroke by more than ``stroke_margin``, when a box of the boom, stick or house reaches more than
``ground_penetration`` below the mapped ground (the bucket is left out: it digs), or when a body
box comes within its stopping distance of one of the mission's zones (:mod:`earthcut.model.zones`:
an exclusion zone, an overhead line's clearance, a buried service's depth for the bucket). The
stopping distance is each box's fastest speed at the pose with every joint at its largest rate,
times ``stopping_time`` (:mod:`earthcut.model.stopping`). When it fails the valves go neutral
*before* the failure is reported, so the machine has stopped by the time the guard terminates the
running phase.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.bodies import BoxSet
from earthcut.model.grid import HeightMap
from earthcut.model.stopping import STOPPING_TIME, stopping_margins
from earthcut.model.zones import Intrusion, SiteZones, intrusions

from . import keys
from .errors import TaskError
from .leaf import Leaf, LeafConfig, Port
from .reference_tracking import neutral
from .state import estimated_state, measured_state

#: parts checked against the ground (the bucket and the crawler are expected to touch it)
CHECKED_PARTS = ("house", "cab", "boom_lower", "boom_upper", "boom_cylinders", "stick")


class WithinWorkspace(Leaf):
    """SUCCESS while the cylinders are within their strokes and the arm and house clear the mapped ground."""

    condition = True
    summary = "strokes kept, boom, stick and house above the mapped ground, every part out of the site's zones"
    INPUT_PORTS = {
        "elevation": Port(keys.ELEVATION_MAP, "current elevation estimate"),
        "estimate": Port(keys.MACHINE_ESTIMATE, "filtered machine state"),
        "zones": Port(keys.ZONES, "the mission's exclusion zones, overhead lines and buried services", required=False),
    }

    class Config(LeafConfig):
        stroke_margin: float = Field(0.02, ge=0, description="tolerated travel beyond a stroke end [m]")
        ground_penetration: float = Field(0.25, ge=0, description="tolerated depth of a checked part below the "
                                                                  "mapped ground (map noise, soil on the part) [m]")
        stopping_time: float = Field(STOPPING_TIME, ge=0, le=10,
                                     description="reaction and stopping time the zone margin covers: each part "
                                                 "keeps its fastest speed at the pose (every joint at its largest "
                                                 "rate) times this from every zone [s]")

    def update(self) -> Status:
        machine = self.context.require_machine()
        # strokes on the raw measurement: a filter would smooth a sensor's jump out of its stroke away
        q = np.asarray(measured_state(self).q, dtype=float)
        margin = self.config.stroke_margin
        below = machine.length_min - margin - q[1:]
        above = q[1:] - machine.length_max - margin
        if np.any(below > 0) or np.any(above > 0):
            i = int(np.argmax(np.maximum(below, above)))
            name = ("boom", "stick", "bucket")[i]
            return self._fail(TaskError.OUTSIDE_STROKE,
                              f"{name} cylinder at {q[1 + i]:.3f} m, stroke {machine.length_min[i]:.3f}.."
                              f"{machine.length_max[i]:.3f} m")
        state = estimated_state(self)  # the boxes on the filtered state: the swing encoder's noise is degrees
        q_estimate = np.asarray(state.q, dtype=float)
        boxes = machine.body_boxes(q_estimate, state.base)  # once a tick, for the zones and the ground
        entry = self._zone_entry(q_estimate, state.base, boxes)
        if entry is not None:
            return self._fail(TaskError.ZONE_ENTERED, entry.sentence())
        try:
            estimate: HeightMap | None = self.read("elevation")
        except KeyError:
            estimate = None
        if estimate is not None:
            depth, part = self._deepest(estimate, boxes)
            if depth > self.config.ground_penetration:
                return self._fail(TaskError.BODY_IN_GROUND, f"{part} {depth:.2f} m below the mapped ground")
        self.feedback_message = "within strokes, clear of the ground and of the zones"
        return Status.SUCCESS

    def _zone_entry(self, q: np.ndarray, base, boxes: BoxSet) -> Intrusion | None:
        """The worst zone a body box comes within its stopping distance of, or None (also with no zones)."""
        try:
            zones: SiteZones | None = self.read("zones")
        except KeyError:
            zones = None
        if zones is None or zones.empty:
            return None
        machine = self.context.require_machine()
        time = self.config.stopping_time
        down = stopping_margins(machine, q, base, time, boxes, vertical=True) if zones.services else None
        found = intrusions(zones, boxes, stopping_margins(machine, q, base, time, boxes), down)
        return found[0] if found else None

    def _deepest(self, estimate: HeightMap, boxes: BoxSet) -> tuple[float, str]:
        """Largest depth of a checked part's corners (and bottom-face centre) below the map, and which part."""
        keep = [i for i, n in enumerate(boxes.names) if n in CHECKED_PARTS]
        corners = boxes.corners()[keep]  # (B, 8, 3)
        points = np.concatenate([corners, corners.mean(axis=1, keepdims=True)], axis=1)
        ground = estimate.at(points[..., :2])
        depth = np.where(np.isfinite(ground), ground - points[..., 2], -np.inf).max(axis=1)
        b = int(np.argmax(depth))
        return float(depth[b]), boxes.names[keep[b]]

    def _fail(self, code: TaskError, text: str) -> Status:
        neutral(self)
        self.feedback_message = f"{code.tag()} {text}"
        return Status.FAILURE
