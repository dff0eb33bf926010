"""The attributes of the YAML tree format's composites and decorators, without their py_trees classes.

A node is written ``{Type: {attributes}}``. Each type has a pydantic model of its
attributes, so a typo gets a did-you-mean at its line. Parsing and checking a tree
(``earthcut validate``) needs only these; building it needs the py_trees classes
(:mod:`.nodes`, which pairs each type here with its class).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Attrs(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(None, description="shown in displays and reports; default: the node type")


class CompositeAttrs(_Attrs):
    memory: bool = Field(True, description="resume at the running child (true) or restart from the first each tick")
    children: list[Any] = Field(min_length=1)


class ParallelAttrs(_Attrs):
    policy: Literal["success_on_all", "success_on_one", "success_on_selected"] = "success_on_all"
    synchronise: bool = Field(True, description="do not re-tick children that already succeeded")
    selected: list[str] = Field([], description="child names, for success_on_selected")  # copied per instance
    children: list[Any] = Field(min_length=1)

    @model_validator(mode="after")
    def _selection(self) -> "ParallelAttrs":
        if self.policy == "success_on_selected" and not self.selected:
            raise ValueError("policy success_on_selected needs 'selected': the names of the children that must succeed")
        if self.policy != "success_on_selected" and self.selected:
            raise ValueError(f"'selected' applies to policy success_on_selected only (policy is {self.policy})")
        return self


class DecoratorAttrs(_Attrs):
    child: Any


#: mission ``executive`` limits a decorator's count may name instead of a number (it then follows the mission)
MISSION_LIMITS = ("max_dig_cycles", "max_inspections")


class RetryAttrs(DecoratorAttrs):
    num_failures: Annotated[int, Field(ge=1)] | Literal[MISSION_LIMITS] = Field(
        description="failures allowed before the decorator fails: a number, or the name of the mission's "
                    "executive limit to take it from")


class RepeatAttrs(DecoratorAttrs):
    num_success: int = Field(ge=-1, description="successes needed (-1: repeat until failure)")

    @model_validator(mode="after")
    def _not_zero(self) -> "RepeatAttrs":
        if self.num_success == 0:
            raise ValueError("num_success must be at least 1 (or -1 to repeat until failure)")
        return self


class TimeoutAttrs(DecoratorAttrs):
    duration: float = Field(gt=0, description="machine time the child may run [s]")


class ForEachAttrs(DecoratorAttrs):
    source: str = Field(description="blackboard key of the list to iterate")
    target: str = Field(description="blackboard key each item is written to before the child runs")


class OneShotAttrs(DecoratorAttrs):
    policy: Literal["on_completion", "on_successful_completion"] = "on_completion"


class EternalGuardAttrs(DecoratorAttrs):
    conditions: list[Any] = Field(min_length=1, description="condition leaves, all checked before every tick")


#: every composite and decorator type by name, in the order messages list them (:data:`.nodes.NODE_TYPES` has
#: the same names in the same order)
FLOW_NODES: dict[str, type[_Attrs]] = {
    "Sequence": CompositeAttrs, "Selector": CompositeAttrs, "Parallel": ParallelAttrs, "Retry": RetryAttrs,
    "Repeat": RepeatAttrs, "Timeout": TimeoutAttrs, "ForEach": ForEachAttrs, "OneShot": OneShotAttrs,
    "EternalGuard": EternalGuardAttrs,
    **{name: DecoratorAttrs for name in ("Inverter", "FailureIsSuccess", "FailureIsRunning", "SuccessIsFailure",
                                         "SuccessIsRunning", "RunningIsFailure", "RunningIsSuccess", "PassThrough")},
}

#: the reference to a named subtree: ``{Subtree: NAME}``
SUBTREE = "Subtree"


def is_composite(attrs: type[BaseModel]) -> bool:
    """Whether nodes with these attributes have ``children`` (composites) rather than one ``child``."""
    return issubclass(attrs, (CompositeAttrs, ParallelAttrs))
