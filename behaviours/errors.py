"""Why a task leaf failed: numeric codes, stable for reports (in the style of Nav2's error codes).

A failing leaf puts the code and a sentence in its ``feedback_message`` and the
mission log, so an operator and a script reading ``report.json`` see the same reason.
Planner outcomes and MPC error codes keep their own numbers; these say which task
step gave up. ``PLUGIN_RAISED`` and ``PLUGIN_GARBAGE`` come from the one place leaves call
plugins through (:func:`earthcut.behaviours.plugin_gate.guarded`).
"""

from __future__ import annotations

import enum
import re


class TaskError(enum.IntEnum):
    NONE = 0
    NO_PLAN = 701  #: a phase started with no usable cycle plan on the blackboard
    PHASE_TIMEOUT = 702  #: a phase did not reach its end within its time limit
    MPC_SAFE_STOP = 703  #: the MPC returned a safe stop (its own code in the message)
    PLANNER_FAILED = 704  #: the planner found no cycle in any plane (its outcome in the message)
    PLANNING_TIMEOUT = 705  #: the planner did not answer within its time limit
    NOTHING_TO_DIG = 706  #: the planner finds nothing left to dig in this base location's share
    NO_MAP = 707  #: no elevation map on the blackboard yet
    EMPTY_SHARE = 708  #: this base location has no part of the ROI
    DUMP_AREA_FULL = 709  #: no place in the dump area takes another load (the planner's DUMP_AREA_FULL)
    OUTSIDE_STROKE = 710  #: a cylinder beyond its stroke
    BODY_IN_GROUND = 711  #: boom, stick or house below the mapped ground
    HARD_GROUND = 712  #: the cut stalled at relief pressure with the edge still: ground the bucket cannot cut
    TARGET_UNREACHABLE = 713  #: the share stays out of tolerance and the planner can do no more from here
    ZONE_ENTERED = 714  #: a part of the machine within its stopping distance of an exclusion zone, an overhead
    #: line's clearance or (the bucket) a buried service's depth
    OBSTACLE_IN_ENVELOPE = 715  #: LiDAR points the map does not explain (a person, a vehicle) in the swing envelope or
    #: travel path: the machine holds until the area is clear and an operator confirms (not a failure)
    NO_CALIBRATION = 720  #: no calibration file and nominal extrinsics not allowed
    BAD_CALIBRATION = 721  #: the calibration file is missing or unreadable
    DRIVE_TIMEOUT = 730  #: the crawler did not arrive in time
    TOO_FEW_PAIRS = 740  #: the inspection sweep captured fewer stereo pairs than it needs
    RECONSTRUCTION_FAILED = 741  #: the inspection plugin raised or reconstructed nothing of the ROI
    RECONSTRUCTION_TIMEOUT = 742  #: the inspection plugin did not answer within its time limit
    NO_SWEEP_SETTINGS = 743  #: the inspection sweep's parameters are set neither on the leaf nor in the mission
    PLUGIN_RAISED = 750  #: a plugin raised an exception (its family, name and message in the text)
    PLUGIN_GARBAGE = 751  #: a plugin answered with garbage: non-finite values, wrong shapes, the wrong type

    def tag(self) -> str:
        return f"[{self.value} {self.name}]"


_TAG = re.compile(r"\[(\d{3}) ([A-Z_]+)\]")


def code_in(text: str) -> TaskError | None:
    """The first task error tagged in ``text`` (as :meth:`TaskError.tag` writes it), or None."""
    for match in _TAG.finditer(text or ""):
        try:
            code = TaskError(int(match.group(1)))
        except ValueError:
            continue
        if code.name == match.group(2):
            return code
    return None
