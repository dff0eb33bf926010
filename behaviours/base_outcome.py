"""What became of each base location: finished, or left unfinished with the reason — and the mission goes on.

A base location whose work fails (the planner can do no more there, its inspections keep
failing, the crawler cannot reach it) must not end the mission before the others are
worked: their shares are independent, and a report that covers them all says more than
one that stops at the first. The default tree therefore puts, beside each base
location's work, a leaf that records the failure and lets the round go on, and checks at
the end that every base location finished.

* ``BaseLocationFinished`` — SUCCESS; clears any earlier failure of this base location
  (the revisit round finished it).
* ``BaseLocationUnfinished`` — SUCCESS after recording why this base location's work
  failed: the feedback of the deepest failed node of the siblings before it (the
  ``PlanCycle`` or phase that said why), e.g. "[704 PLANNER_FAILED] ...", also as a warning
  in the report's ``faults`` with that code (``[713 TARGET_UNREACHABLE]`` where the share
  stays out of tolerance and the planner can do no more; 0 where the step gave no code).
* ``FinishedEarlier?`` — SUCCESS unless this base location was left unfinished: the revisit round
  passes over a share the map shows within tolerance only if its work (inspection included) was
  done; one whose work failed is worked again (its neighbours' digging may have changed it).
* ``AllBaseLocationsFinished?`` — SUCCESS when none is left unfinished, else FAILURE
  listing them, so the mission fails with every reason in its report.

Safety stops never pass through here: the guard (e-stop, stale sensors, workspace) sits
above the base-location rounds and fails the mission at once.
"""

from __future__ import annotations

from py_trees.behaviour import Behaviour
from py_trees.common import Status

from earthcut.model.messages import Fault, FaultSeverity

from . import keys
from .errors import code_in
from .leaf import Leaf, Port
from .state import base_number

#: the ports of the leaves here: which base location the round is at (not the log's last move: the
#: revisit round passes over a finished base location without moving to it)
_WHERE = {"base": Port(keys.BASE_LOCATION, "the base location being worked"),
          "base_locations": Port(keys.BASE_LOCATIONS, "all base locations, in visiting order")}


def base_index(leaf: Leaf) -> int:
    """Index of the base location on the blackboard (the log's current one if it is not there)."""
    try:
        base, bases = leaf.read("base"), list(leaf.read("base_locations"))
    except KeyError:
        return leaf.context.log.base_index
    return base_number(base, bases, leaf.context.log.base_index)


def failure_tip(node: Behaviour) -> Behaviour | None:
    """The deepest node under ``node`` (itself included) that failed and has no failed child: where it failed."""
    if node.status != Status.FAILURE:
        return None
    for child in reversed(list(getattr(node, "children", ()))):
        tip = failure_tip(child)
        if tip is not None:
            return tip
    return node


class BaseLocationFinished(Leaf):
    """Clear any earlier failure record of the base location being worked (SUCCESS)."""

    summary = "note the base location as finished"
    INPUT_PORTS = _WHERE

    def update(self) -> Status:
        index = base_index(self)
        self.context.log.unfinished.pop(index, None)
        self.feedback_message = f"base location {index + 1} finished"
        return Status.SUCCESS


class BaseLocationUnfinished(Leaf):
    """Record why the base location's work failed and let the mission go on (SUCCESS)."""

    summary = "record why a base location was left unfinished; go on"
    INPUT_PORTS = _WHERE

    def update(self) -> Status:
        index = base_index(self)
        reason = "its work failed"
        siblings = list(self.parent.children) if self.parent is not None else []
        for sibling in reversed(siblings[: siblings.index(self)] if self in siblings else []):
            tip = failure_tip(sibling)
            if tip is not None:
                reason = f"{tip.name}: {tip.feedback_message or 'failed'}"
                break
        self.context.log.unfinished[index] = reason
        self._record(index, reason)
        self.feedback_message = f"base location {index + 1} left unfinished ({reason}); going on"
        return Status.SUCCESS

    def _record(self, index: int, reason: str) -> None:
        """The reason as a fault in the report (a warning: the mission goes on), its code the failed step's."""
        code = code_in(reason)
        self.context.log.faults.append(Fault(int(code) if code is not None else 0, f"base location {index + 1}",
                                             f"left unfinished: {reason}", self.fault_time(), FaultSeverity.WARNING))


class FinishedEarlier(Leaf):
    """SUCCESS unless the base location on the blackboard was left unfinished (a condition)."""

    condition = True
    summary = "was this base location finished?"
    INPUT_PORTS = _WHERE

    def update(self) -> Status:
        index = base_index(self)
        why = self.context.log.unfinished.get(index)
        if why is None:
            self.feedback_message = f"base location {index + 1} was finished"
            return Status.SUCCESS
        self.feedback_message = f"base location {index + 1} was left unfinished: {why}"
        return Status.FAILURE


class AllBaseLocationsFinished(Leaf):
    """SUCCESS when every base location finished, else FAILURE saying which did not, and why."""

    condition = True
    summary = "every base location finished?"

    def update(self) -> Status:
        unfinished = self.context.log.unfinished
        if not unfinished:
            self.feedback_message = "every base location finished"
            return Status.SUCCESS
        self.feedback_message = "; ".join(f"base location {i + 1} unfinished: {why}"
                                          for i, why in sorted(unfinished.items()))
        return Status.FAILURE
