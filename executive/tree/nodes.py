"""The composites and decorators of the YAML tree format: their py_trees classes.

Each type pairs its attributes (the pydantic models of :mod:`.node_attrs`, which parsing a
tree needs alone) with how to build its py_trees behaviour and how to read the attributes
back from a built behaviour (for serialisation and the round-trip test). Leaves are not
here: they are registered behaviours (:mod:`earthcut.executive.registry`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import OneShotPolicy, ParallelPolicy

from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.flow import ConditionGuard, MachineTimeout

from .node_attrs import (FLOW_NODES, CompositeAttrs, DecoratorAttrs, EternalGuardAttrs, ForEachAttrs,
                         OneShotAttrs, ParallelAttrs, RepeatAttrs, RetryAttrs, TimeoutAttrs, _Attrs, is_composite)

decorators = py_trees.decorators
composites = py_trees.composites


Children = list[Behaviour]


@dataclass(frozen=True)
class NodeType:
    """A composite or decorator of the YAML tree format."""

    name: str
    attrs: type[_Attrs]
    cls: type[Behaviour]
    build: Callable[[str, dict[str, Any], Children, Children, MissionContext], Behaviour]
    read: Callable[[Behaviour], dict[str, Any]]  # attributes of a built node, as written in a file
    summary: str

    @property
    def is_composite(self) -> bool:
        return is_composite(self.attrs)


def _parallel(name: str, a: dict[str, Any], children: Children, _: Children, __: MissionContext) -> Behaviour:
    if a["policy"] == "success_on_all":
        policy: ParallelPolicy.Base = ParallelPolicy.SuccessOnAll(synchronise=a["synchronise"])
    elif a["policy"] == "success_on_one":
        policy = ParallelPolicy.SuccessOnOne()
    else:
        by_name = {c.name: c for c in children}
        policy = ParallelPolicy.SuccessOnSelected([by_name[n] for n in a["selected"]], synchronise=a["synchronise"])
    return composites.Parallel(name=name, policy=policy, children=children)


def _retry(name: str, a: dict[str, Any], children: Children, _: Children, context: MissionContext) -> Behaviour:
    count = a["num_failures"]
    if isinstance(count, str):  # a mission limit by name: resolved now, the name kept for writing the tree back
        if count not in context.limits:
            raise KeyError(f"{name}: num_failures names the mission limit {count!r}, but the tree is built "
                           f"without the mission's limits")
        node = decorators.Retry(name=name, child=children[0], num_failures=int(context.limits[count]))
        node.earthcut_num_failures = count
        return node
    return decorators.Retry(name=name, child=children[0], num_failures=count)


def _read_retry(node: Behaviour) -> dict[str, Any]:
    return {"num_failures": getattr(node, "earthcut_num_failures", node.num_failures)}


def _read_parallel(node: Behaviour) -> dict[str, Any]:
    policy = node.policy
    if isinstance(policy, ParallelPolicy.SuccessOnSelected):
        return {"policy": "success_on_selected", "synchronise": policy.synchronise,
                "selected": [c.name for c in policy.children]}
    if isinstance(policy, ParallelPolicy.SuccessOnOne):
        return {"policy": "success_on_one"}
    return {"policy": "success_on_all", "synchronise": policy.synchronise}


def _plain(cls: type[Behaviour], summary: str) -> NodeType:
    return NodeType(cls.__name__, DecoratorAttrs, cls, lambda n, a, c, _, __: cls(name=n, child=c[0]),
                    lambda node: {}, summary)


NODE_TYPES: dict[str, NodeType] = {t.name: t for t in [
    NodeType("Sequence", CompositeAttrs, composites.Sequence,
             lambda n, a, c, _, __: composites.Sequence(name=n, memory=a["memory"], children=c),
             lambda node: {"memory": node.memory}, "children in order until one does not succeed"),
    NodeType("Selector", CompositeAttrs, composites.Selector,
             lambda n, a, c, _, __: composites.Selector(name=n, memory=a["memory"], children=c),
             lambda node: {"memory": node.memory}, "children in order until one does not fail"),
    NodeType("Parallel", ParallelAttrs, composites.Parallel, _parallel, _read_parallel,
             "all children every tick; the policy decides success"),
    NodeType("Retry", RetryAttrs, decorators.Retry, _retry, _read_retry,
             "re-run a failing child up to num_failures times"),
    NodeType("Repeat", RepeatAttrs, decorators.Repeat,
             lambda n, a, c, _, __: decorators.Repeat(name=n, child=c[0], num_success=a["num_success"]),
             lambda node: {"num_success": node.num_success}, "re-run a succeeding child num_success times"),
    NodeType("Timeout", TimeoutAttrs, MachineTimeout,
             lambda n, a, c, _, ctx: MachineTimeout(name=n, child=c[0], duration=a["duration"], context=ctx),
             lambda node: {"duration": node.duration}, "fail a child that runs longer (machine time)"),
    NodeType("ForEach", ForEachAttrs, decorators.ForEach,
             lambda n, a, c, _, __: decorators.ForEach(name=n, child=c[0], source_key=a["source"],
                                                       target_key=a["target"]),
             lambda node: {"source": node.source_key, "target": node.target_key},
             "run the child once per item of a blackboard list"),
    NodeType("OneShot", OneShotAttrs, decorators.OneShot,
             lambda n, a, c, _, __: decorators.OneShot(
                 name=n, child=c[0], policy=OneShotPolicy.ON_COMPLETION if a["policy"] == "on_completion"
                 else OneShotPolicy.ON_SUCCESSFUL_COMPLETION),
             lambda node: {"policy": "on_completion" if node.policy == OneShotPolicy.ON_COMPLETION
                           else "on_successful_completion"}, "run the child to completion once, then hold"),
    NodeType("EternalGuard", EternalGuardAttrs, ConditionGuard,
             lambda n, a, c, conditions, __: ConditionGuard(name=n, child=c[0], conditions=conditions),
             lambda node: {}, "check the conditions before every tick; stop the child when one fails"),
    _plain(decorators.Inverter, "success <-> failure"),
    _plain(decorators.FailureIsSuccess, "failure counts as success"),
    _plain(decorators.FailureIsRunning, "failure counts as running"),
    _plain(decorators.SuccessIsFailure, "success counts as failure"),
    _plain(decorators.SuccessIsRunning, "success counts as running"),
    _plain(decorators.RunningIsFailure, "running counts as failure"),
    _plain(decorators.RunningIsSuccess, "running counts as success"),
    _plain(decorators.PassThrough, "the child's status unchanged"),
]}

assert list(NODE_TYPES) == list(FLOW_NODES), "node_attrs.FLOW_NODES and NODE_TYPES name the same types in order"
assert all(t.attrs is FLOW_NODES[name] for name, t in NODE_TYPES.items())

_BY_CLASS: dict[type[Behaviour], NodeType] = {t.cls: t for t in NODE_TYPES.values()}


def node_type_of(behaviour: Behaviour) -> NodeType | None:
    """The node type a built behaviour is an instance of (exact class), if any."""
    return _BY_CLASS.get(type(behaviour))
