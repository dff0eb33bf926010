"""Where a running tree is, as plain data, and a freshly built tree put back there.

A resumed mission rebuilds its tree from the mission file and then restores, node by
node (matched by path from the root), what py_trees keeps in the nodes themselves:
each node's status and feedback, a composite's current child, a ``Retry``'s failures, a
``Repeat``'s successes, a ``ForEach``'s position in its list, a timeout's deadline and a
``OneShot``'s latched result. With those back, the next tick goes where the saved tree's
next tick would have gone: a ``RUNNING`` composite with memory resumes at its current
child, a ``RUNNING`` decorator is not re-initialised.

What a task leaf keeps inside itself is not restored: leaves come back ``INVALID``, as
never ticked (their ``terminate`` may rely on an ``initialise`` this process never ran),
and a checkpoint is only taken at a *quiet* tick (:func:`busy_leaves` is empty), when no
task leaf is running — so none is cut off midway. Leaves that run for the whole mission
(``restarts_on_resume``: the state estimator, the map update) are running at every tick;
they initialise afresh on the first tick after a resume and then take back what they
held (``resume_state()`` saved, ``load_resume_state()`` hands it back: the joint filter's
estimate, the scans not yet fused and the map's update schedule), so the resumed run goes
on as the uninterrupted one would have. A composite looks at a child's status
only right after ticking it, so the leaves' lost end statuses change no decision (a
``Parallel`` with ``synchronise`` would re-run its finished leaves: earthcut's trees do
not synchronise).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from py_trees import composites, decorators
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from earthcut.behaviours.flow import MachineTimeout


class TreeMismatch(ValueError):
    """The saved tree and the rebuilt one differ (the mission's tree changed since the checkpoint)."""


@dataclass(frozen=True)
class NodeState:
    """What one node keeps between ticks; fields a node type does not have stay ``None``."""

    status: str
    feedback: str
    child: int | None = None  #: a composite's current child, by index
    failures: int | None = None  #: Retry
    successes: int | None = None  #: Repeat
    item: int | None = None  #: ForEach: index of the current item in its source list (-1: exhausted)
    finish_time: float | None = None  #: MachineTimeout: machine time of the deadline
    final_status: str | None = None  #: OneShot: the latched result
    leaf_state: Any = None  #: a whole-mission leaf's own state (its ``resume_state()``)


def restarts_on_resume(node: Behaviour) -> bool:
    """A leaf that runs all mission long and starts afresh after a resume (class attribute of that name)."""
    return bool(getattr(type(node), "restarts_on_resume", False))


def busy_leaves(root: Behaviour) -> list[Behaviour]:
    """Task leaves running now: while there are any, the tree is mid-action and no checkpoint is taken."""
    return [node for node in root.iterate() if not node.children and node.status == Status.RUNNING
            and not restarts_on_resume(node)]


def _index_of(item: Any, items: Sequence[Any]) -> int:
    for i, candidate in enumerate(items):  # by identity first: equal base locations may be listed twice
        if candidate is item:
            return i
    for i, candidate in enumerate(items):
        if candidate == item:
            return i
    raise TreeMismatch(f"the current item {item!r} is not in the ForEach's list")


def _capture(node: Behaviour) -> NodeState:
    extra: dict[str, Any] = {}
    if isinstance(node, composites.Composite) and node.current_child is not None:
        extra["child"] = node.children.index(node.current_child)
    if isinstance(node, decorators.Retry):
        extra["failures"] = node.failures
    elif isinstance(node, decorators.Repeat):
        extra["successes"] = node.success
    elif isinstance(node, decorators.ForEach) and node.status == Status.RUNNING:
        current = node._current_item  # py_trees keeps the position only in its iterator
        extra["item"] = -1 if current is None else _index_of(current, list(node.blackboard.get(node.source_key)))
    elif isinstance(node, MachineTimeout):
        extra["finish_time"] = node.finish_time
    elif isinstance(node, decorators.OneShot) and node.final_status is not None:
        extra["final_status"] = node.final_status.value
    if not node.children and restarts_on_resume(node) and node.status == Status.RUNNING \
            and callable(getattr(node, "resume_state", None)):
        extra["leaf_state"] = node.resume_state()
    return NodeState(status=node.status.value, feedback=node.feedback_message, **extra)


def capture(root: Behaviour, paths: dict[object, str]) -> dict[str, NodeState]:
    """Every node's state by path (``paths``: node id -> path, as the runner names nodes)."""
    return {paths[node.id]: _capture(node) for node in root.iterate()}


def _restore(node: Behaviour, state: NodeState) -> None:
    status = Status(state.status)
    if not node.children:
        status = Status.INVALID  # a leaf's end (or restart) lives in its instance, which is new: it starts afresh
    node.status = status
    node.feedback_message = state.feedback
    if state.leaf_state is not None and callable(getattr(node, "load_resume_state", None)):
        node.load_resume_state(state.leaf_state)  # taken back on its first initialise
    if isinstance(node, composites.Composite):
        node.current_child = None if state.child is None else node.children[state.child]
    if isinstance(node, decorators.Retry) and state.failures is not None:
        node.failures = state.failures
    elif isinstance(node, decorators.Repeat) and state.successes is not None:
        node.success = state.successes
    elif isinstance(node, decorators.ForEach) and state.item is not None:
        items = list(node.blackboard.get(node.source_key) or [])
        if state.item >= len(items):
            raise TreeMismatch(f"{node.name}: item {state.item + 1} of a list of {len(items)}")
        node._iterator = iter(items[state.item + 1:] if state.item >= 0 else [])
        node._current_item = items[state.item] if state.item >= 0 else None
        if node._current_item is not None:
            node.blackboard.set(node.target_key, node._current_item)
    elif isinstance(node, MachineTimeout) and state.finish_time is not None:
        node.finish_time = state.finish_time
    elif isinstance(node, decorators.OneShot) and state.final_status is not None:
        node.final_status = Status(state.final_status)


def restore(root: Behaviour, paths: dict[object, str], states: dict[str, NodeState]) -> None:
    """Put a freshly built tree where :func:`capture` found the saved one; the blackboard must be restored first
    (a ``ForEach`` reads its list from it)."""
    nodes = {paths[node.id]: node for node in root.iterate()}
    if set(nodes) != set(states):
        missing, extra = sorted(set(states) - set(nodes)), sorted(set(nodes) - set(states))
        detail = "; ".join(filter(None, [f"saved but not built: {', '.join(missing[:3])}" if missing else "",
                                          f"built but not saved: {', '.join(extra[:3])}" if extra else ""]))
        raise TreeMismatch(f"the tree is not the one the checkpoint was taken of ({detail})")
    for path, node in nodes.items():
        _restore(node, states[path])
