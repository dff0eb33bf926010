"""``EstimateState``: the joint-state estimator between the backend's measurement and the task's leaves.

Runs first every tick (beside the map update, ahead of the task) so that every leaf
of that tick — the phases' MPC above all — sees one filtered state: the swing
encoder's white noise fed straight to an MPC makes its commanded swing rate jump
tens of degrees a second. The filter (:class:`earthcut.model.joint_filter.JointFilter`)
predicts with the velocities last commanded and corrects with the measurement.
Never finishes by itself (RUNNING).
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from earthcut.model.joint_filter import JointFilter

from . import keys
from .leaf import Leaf, Port
from .state import measured_state


class EstimateState(Leaf):
    """Filters the measured joint states every tick; writes the estimate for the other leaves."""

    summary = "measured joint states -> filtered estimate, every tick"
    #: runs all mission long; after a resume it goes on with the filter it had (``resume_state``)
    restarts_on_resume = True
    INPUT_PORTS = {"command": Port(keys.MACHINE_COMMAND, "velocities last commanded (4,); none yet (or a tree with "
                                                         "no phase leaf): the filter predicts without them",
                                   required=False)}
    OUTPUT_PORTS = {"estimate": Port(keys.MACHINE_ESTIMATE, "filtered machine state")}

    def initialise(self) -> None:
        resumed = self.__dict__.pop("_resumed", None)
        self._filter = resumed["filter"] if resumed is not None else JointFilter(self.context.require_machine())
        self.feedback_message = "going on from the checkpoint" if resumed is not None else "starting"

    def resume_state(self) -> dict:
        """What a checkpoint keeps of this leaf: the filter, with its estimate and covariance."""
        return {"filter": self._filter}

    def load_resume_state(self, state: dict) -> None:
        """Go on with a checkpoint's filter from the next :meth:`initialise`."""
        self._resumed = state

    def update(self) -> Status:
        state = measured_state(self)
        try:
            command = np.asarray(self.read("command"), dtype=float)
        except KeyError:
            command = None
        estimate = self._filter.update(state, command)
        self.write("estimate", estimate)
        self.feedback_message = (f"swing {np.degrees(estimate.q[0]):.1f} deg, "
                                 f"cylinders {np.array2string(estimate.q[1:], precision=3)} m")
        return Status.RUNNING
