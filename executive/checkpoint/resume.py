"""Putting a checkpoint back into a run built afresh from the same mission.

Two steps, because the runner starts the backend and seeds the blackboard in between:
:func:`restore_run` before the backend starts (its snapshot, the tree context, the
plugins' learnt state) and :func:`restore_tree` just before the first tick (the
blackboard over the seeded one, then every node's state).
"""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from earthcut.backends.base import Backend
from earthcut.behaviours.context import MissionContext

from ..runner import node_paths
from .store import Checkpoint, CheckpointError
from .tree_state import restore


def restore_run(checkpoint: Checkpoint, backend: Backend, context: MissionContext, plugins: dict[str, Any]) -> None:
    """The backend, the context and the plugins as they were at the checkpoint."""
    if set(checkpoint.plugins) != set(plugins):
        raise CheckpointError(f"the checkpoint has plugins {sorted(checkpoint.plugins)}, this run "
                              f"{sorted(plugins)}: the mission's plugins changed")
    backend.restore(checkpoint.backend_state)
    for name, value in checkpoint.context.items():
        setattr(context, name, value)
    for family, state in checkpoint.plugins.items():
        plugins[family].load_state_dict(state)


def restore_tree(checkpoint: Checkpoint, root: Behaviour) -> None:
    """The blackboard and the tree where they were (after the blackboard was seeded from the mission)."""
    py_trees.blackboard.Blackboard.storage.update(checkpoint.blackboard)
    restore(root, node_paths(root), checkpoint.tree)
