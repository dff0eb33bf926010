"""A tree captured at a quiet tick and restored into a fresh build goes on exactly as the original.

The tree is written inline: a ForEach over items, each retried until a check passes, a
Repeat and a final step. Its leaves keep what they have done on the blackboard only (as
earthcut's leaves keep theirs in the mission log and on the blackboard), so the tree's own
state — composites' current children, Retry failures, the ForEach position, Repeat counts —
is all a resume has to restore. For every quiet tick of the run, the test restores a fresh
tree there and checks that every later tick's node statuses equal the uninterrupted run's.
"""

from __future__ import annotations

import copy

import py_trees
import pytest
from py_trees import composites, decorators
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from earthcut.executive.checkpoint.tree_state import TreeMismatch, busy_leaves, capture, restore
from earthcut.executive.runner import node_paths

STORE = py_trees.blackboard.Blackboard.storage


class Work(Behaviour):
    """Runs for ``ticks`` ticks, then succeeds and appends what it did to ``/done``."""

    def __init__(self, name: str, ticks: int):
        super().__init__(name)
        self.ticks = ticks
        self.count = 0

    def initialise(self) -> None:
        self.count = 0

    def update(self) -> Status:
        self.count += 1
        if self.count < self.ticks:
            return Status.RUNNING
        STORE["/done"].append((self.name, STORE.get("/item")))
        return Status.SUCCESS


class Check(Behaviour):
    """Fails the first ``failures`` times it is asked about the current item, then succeeds."""

    def __init__(self, name: str, failures: int):
        super().__init__(name)
        self.failures = failures

    def update(self) -> Status:
        asked = STORE["/asked"]
        item = STORE["/item"]
        asked[item] = asked.get(item, 0) + 1
        return Status.SUCCESS if asked[item] > self.failures else Status.FAILURE


class Background(Behaviour):
    """Always running (like the state estimator), counting its own ticks; initialised afresh after a resume, it
    takes back the count it saved (``resume_state`` / ``load_resume_state``, as EstimateState and UpdateLandscape)."""

    restarts_on_resume = True

    def initialise(self) -> None:
        self.count = self.__dict__.pop("_resumed", {"count": 0})["count"]

    def update(self) -> Status:
        self.count += 1
        STORE["/background"] = self.count
        return Status.RUNNING

    def resume_state(self) -> dict:
        return {"count": self.count}

    def load_resume_state(self, state: dict) -> None:
        self._resumed = state


def build() -> Behaviour:
    per_item = composites.Sequence("PerItem", memory=True, children=[Work("Dig", 3), Check("Good?", 2)])
    items = decorators.ForEach("EachItem", decorators.Retry("Retry", per_item, num_failures=5), "/items", "/item")
    polish = decorators.Repeat("Polish", Work("Pass", 2), num_success=3)
    task = composites.Sequence("Task", memory=True, children=[items, polish, Work("Report", 1)])
    background = Background("Estimate")
    return composites.Parallel("Mission", policy=py_trees.common.ParallelPolicy.SuccessOnSelected([task]),
                               children=[background, task])


def fresh_blackboard() -> None:
    py_trees.blackboard.Blackboard.clear()
    STORE.update({"/items": ["a", "b", "c"], "/done": [], "/asked": {}})


def tick(root: Behaviour) -> list[tuple[str, str, str]]:
    """One tick: the leaves it ticked with their results, then every composite's and decorator's status and
    feedback (a Retry's says how many failures it has counted)."""
    ticked = [node for node in root.tick() if not node.children and node.name != "Estimate"]
    leaves = [(node.name, node.status.value, "ticked") for node in dict.fromkeys(ticked)]
    return leaves + [(node.name, node.status.value, node.feedback_message) for node in root.iterate()
                     if node.children]


def run(root: Behaviour, ticks: int) -> list[list[tuple[str, str, str]]]:
    trace = []
    for _ in range(ticks):
        trace.append(tick(root))
        if root.status != Status.RUNNING:
            break
    return trace


def test_the_tree_runs_to_its_end_through_every_node() -> None:
    fresh_blackboard()
    root = build()
    trace = run(root, 200)
    assert root.status == Status.SUCCESS
    assert STORE["/done"].count(("Dig", "a")) == 3  # failed twice, retried, passed the third time
    assert [d for d in STORE["/done"] if d[0] == "Pass"] == [("Pass", "c")] * 3
    assert len(trace) > 30


def test_restored_at_any_quiet_tick_the_rest_of_the_run_is_the_same() -> None:
    fresh_blackboard()
    reference_root = build()
    reference = run(reference_root, 200)
    reference_done = list(STORE["/done"])

    fresh_blackboard()
    root = build()
    paths = node_paths(root)
    quiet_ticks = 0
    for index in range(len(reference)):
        tick(root)
        if root.status != Status.RUNNING or busy_leaves(root):
            continue
        quiet_ticks += 1
        saved_tree = capture(root, paths)
        saved_store = copy.deepcopy(dict(STORE))  # what a checkpoint pickles
        live_store = dict(STORE)

        py_trees.blackboard.Blackboard.clear()
        STORE.update(copy.deepcopy(saved_store))
        resumed = build()
        restore(resumed, node_paths(resumed), saved_tree)
        rest = run(resumed, 200)
        assert rest == reference[index + 1:], f"restored after tick {index + 1}, the run went another way"
        assert STORE["/done"] == reference_done
        assert STORE["/background"] == len(reference)  # the whole-mission leaf counted on where it was
        assert resumed.status == Status.SUCCESS

        py_trees.blackboard.Blackboard.clear()  # back to the original, which goes on to the next quiet tick
        STORE.update(live_store)
    assert quiet_ticks >= 8  # item changes, retries and repeats each give one


def test_a_leaf_that_runs_all_mission_long_restarts_with_its_state_and_others_running_mean_busy() -> None:
    fresh_blackboard()
    root = build()
    root.tick_once()  # Dig running: not a point to checkpoint at
    assert [n.name for n in busy_leaves(root)] == ["Dig"]
    for _ in range(2):
        root.tick_once()  # Dig succeeded, Good? failed, Retry waits for the next tick
    assert busy_leaves(root) == []
    saved = capture(root, node_paths(root))
    assert saved["Mission/Estimate"].status == "RUNNING"
    assert saved["Mission/Task/EachItem/Retry"].failures == 1
    assert saved["Mission/Task/EachItem"].item == 0
    resumed = build()
    restore(resumed, node_paths(resumed), saved)
    estimate = next(n for n in resumed.iterate() if n.name == "Estimate")
    assert estimate.status == Status.INVALID  # initialised afresh on the next tick ...
    assert all(node.status == Status.INVALID for node in resumed.iterate() if not node.children)
    resumed.tick_once()
    assert estimate.count == 4  # ... with the three ticks it had counted before the checkpoint, and this one


def test_a_checkpoint_of_another_tree_is_refused() -> None:
    fresh_blackboard()
    root = build()
    root.tick_once()
    saved = capture(root, node_paths(root))
    other = composites.Sequence("Mission", memory=True, children=[Work("Dig", 1)])
    with pytest.raises(TreeMismatch, match="not the one"):
        restore(other, node_paths(other), saved)
