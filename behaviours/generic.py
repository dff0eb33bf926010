"""Generic leaves that need nothing unbuilt: waits on machine time and blackboard checks.

They let a mission's ``tree:`` section (and the tests) compose working trees today.
"""

from __future__ import annotations

import operator
from typing import Any, Literal

from py_trees.common import Access, Status
from pydantic import Field

from .leaf import Leaf, LeafConfig

_COMPARISONS = {"==": operator.eq, "!=": operator.ne, "<": operator.lt, "<=": operator.le,
                ">": operator.gt, ">=": operator.ge}


class Wait(Leaf):
    """RUNNING until ``duration`` seconds of machine time have passed, then SUCCESS.

    ==========================================  ===========================================
    tick                                        answer
    ==========================================  ===========================================
    first (``initialise``)                      the start time noted on the machine clock
    less than ``duration`` since the start      RUNNING
    ``duration`` or more since the start        SUCCESS (a re-entry waits again)
    ==========================================  ===========================================
    """

    summary = "wait on the machine's clock"

    class Config(LeafConfig):
        duration: float = Field(ge=0, description="machine time to wait [s]")

    def initialise(self) -> None:
        self.start = self.context.now()
        self.feedback_message = f"waiting {self.config.duration:g} s"

    def update(self) -> Status:
        elapsed = self.context.now() - self.start
        if elapsed + 1e-9 >= self.config.duration:
            self.feedback_message = f"waited {elapsed:.2f} s"
            return Status.SUCCESS
        self.feedback_message = f"waited {elapsed:.2f} of {self.config.duration:g} s"
        return Status.RUNNING


class CheckBlackboard(Leaf):
    """SUCCESS when the value at ``key`` compares true with ``value``, else FAILURE.

    Every tick:

    ==========================================  ===========================================
    the blackboard at ``key``                   answer
    ==========================================  ===========================================
    nothing written there                       FAILURE
    a value that cannot be compared (``<`` of   FAILURE, with the error
    a string and a number)
    ``actual op value`` is false                FAILURE
    ``actual op value`` is true                 SUCCESS
    ==========================================  ===========================================
    """

    condition = True
    summary = "compare a blackboard value"

    class Config(LeafConfig):
        key: str = Field(description="absolute blackboard key, e.g. /mission/done")
        op: Literal["==", "!=", "<", "<=", ">", ">="] = "=="
        value: Any = True

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        # a key the tree names as a parameter, not a port: registered on the leaf's ports client beside its ports
        self.blackboard_client.register_key(key=self.config.key, access=Access.READ)

    def update(self) -> Status:
        try:
            actual = self.blackboard_client.get(self.config.key)
        except KeyError:
            self.feedback_message = f"nothing at {self.config.key}"
            return Status.FAILURE
        try:
            ok = bool(_COMPARISONS[self.config.op](actual, self.config.value))
        except TypeError as exc:
            self.feedback_message = f"cannot compare {actual!r} {self.config.op} {self.config.value!r}: {exc}"
            return Status.FAILURE
        self.feedback_message = f"{self.config.key} = {actual!r} ({'' if ok else 'not '}{self.config.op} {self.config.value!r})"
        return Status.SUCCESS if ok else Status.FAILURE


class SetBlackboard(Leaf):
    """Write ``value`` at ``key`` and succeed (SUCCESS on every tick, writing again)."""

    summary = "write a blackboard value"

    class Config(LeafConfig):
        key: str = Field(description="absolute blackboard key")
        value: Any = True

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        # a key the tree names as a parameter, not a port (as CheckBlackboard's)
        self.blackboard_client.register_key(key=self.config.key, access=Access.WRITE)

    def update(self) -> Status:
        self.blackboard_client.set(self.config.key, self.config.value, overwrite=True)
        self.feedback_message = f"{self.config.key} = {self.config.value!r}"
        return Status.SUCCESS


class Succeed(Leaf):
    """SUCCESS at once, every tick (a placeholder an author can put in a tree on purpose)."""

    summary = "succeed at once"

    def update(self) -> Status:
        self.feedback_message = "succeeded"
        return Status.SUCCESS


class Fail(Leaf):
    """FAILURE at once, every tick, with ``message`` as its feedback."""

    summary = "fail at once"

    class Config(LeafConfig):
        message: str = "failed on purpose"

    def update(self) -> Status:
        self.feedback_message = self.config.message
        return Status.FAILURE
