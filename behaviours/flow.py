"""Decorators the task tree needs beyond py_trees' own.

* :class:`MachineTimeout` — py_trees' ``Timeout`` counts wall-clock seconds; a simulated
  mission runs faster than real time, so timeouts here count machine time.
* :class:`ConditionGuard` — an eternal guard whose condition is a list of condition
  leaves, checked before every tick of the guarded child; a failing condition stops
  the child (its running leaves are terminated) and fails the guard; a condition that
  answers RUNNING *holds* it: the guard is RUNNING and the child is not ticked but kept
  as it is (its running leaves resume where they were when the condition succeeds again). The conditions
  are kept among the guard's children, ahead of the guarded child, so that displays,
  setup and the run history see them like any other node.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from py_trees.behaviour import Behaviour
from py_trees.common import Status
from py_trees.decorators import Decorator

from .context import MissionContext


class MachineTimeout(Decorator):
    """FAILURE (child stopped) once the child has run ``duration`` seconds of machine time."""

    def __init__(self, name: str, child: Behaviour, duration: float, context: MissionContext):
        super().__init__(name=name, child=child)
        self.duration = duration
        self.context = context
        self.finish_time = 0.0

    def initialise(self) -> None:
        self.finish_time = self.context.now() + self.duration
        self.feedback_message = ""

    def update(self) -> Status:
        now = self.context.now()
        if self.decorated.status == Status.RUNNING and now >= self.finish_time - 1e-9:
            self.feedback_message = f"timed out after {self.duration:g} s of machine time"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.finish_time - now:.1f} s left"
        else:
            self.feedback_message = "child finished in time"
        return self.decorated.status


class ConditionGuard(Decorator):
    """Tick the child only while every condition leaf answers SUCCESS; while one answers RUNNING, hold it (the guard
    RUNNING, the child not ticked and not stopped; the conditions after that one are not ticked either)."""

    def __init__(self, name: str, child: Behaviour, conditions: Sequence[Behaviour]):
        super().__init__(name=name, child=child)
        self.conditions = list(conditions)
        for condition in self.conditions:
            condition.parent = self
        self.children[:0] = self.conditions  # shown first; self.decorated stays the guarded child

    def tick(self) -> Iterator[Behaviour]:
        for condition in self.conditions:
            yield from condition.tick()
            if condition.status == Status.RUNNING:  # a hold (AreaClear?): the child is kept as it is, not ticked
                detail = f" -- {condition.feedback_message}" if condition.feedback_message else ""
                self.feedback_message = f"holding: {condition.name}{detail}"
                self.status = Status.RUNNING
                yield self
                return
            if condition.status != Status.SUCCESS:
                detail = f" -- {condition.feedback_message}" if condition.feedback_message else ""
                self.feedback_message = f"guard failed: {condition.name}{detail}"
                self.stop(Status.FAILURE)
                yield self
                return
        self.feedback_message = "conditions hold"
        yield from super().tick()

    def update(self) -> Status:
        return self.decorated.status

    def stop(self, new_status: Status) -> None:
        super().stop(new_status)
        if new_status == Status.INVALID:
            for condition in self.conditions:
                if condition.status != Status.INVALID:
                    condition.stop(Status.INVALID)
