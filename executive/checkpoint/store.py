"""The checkpoint file: one pickle in the run folder, replaced atomically.

``checkpoint.pkl`` holds everything a resume needs (:class:`Checkpoint`). It is
written to a temporary file in the same folder, flushed to disk and then renamed over
the previous one, so a kill at any moment leaves either the old checkpoint or the new
one, never half of one. The objects a resumed run builds again from the mission — the
backend, the machine model, the plugins, the tree's context — are not copied into the
pickle: references to them are saved by name and bound to the new run's objects on
load, so a saved recorder that pointed at the old backend points at the new one.

A checkpoint is code-trusted data (a pickle): resume only run folders you made.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from earthcut.model import named_pickle

from ..runner import RunnerState
from .tree_state import NodeState

FILE_NAME = "checkpoint.pkl"
#: format of the file; a checkpoint of another format is refused with a reason
VERSION = 1


class CheckpointError(Exception):
    """A run folder that cannot be resumed, and why (for the user: no traceback)."""


@dataclass
class Checkpoint:
    """A run at a quiet tick after a finished cycle, inspection or move (see :mod:`.writer`)."""

    mission_file: str
    mission_digest: str  #: sha256 of the mission file's bytes: a changed mission is not resumed
    options: dict[str, Any]  #: how the run was started: backend, seed, run log
    resumed: int  #: resumes before this checkpoint was written
    started_at: str  #: when the run first started (UTC, ISO)
    machine_time: float
    cycles_done: int
    runner: RunnerState
    tree: dict[str, NodeState]
    blackboard: dict[str, Any]
    context: dict[str, Any]  #: the MissionContext's fields that change while the tree runs
    plugins: dict[str, dict[str, Any]]  #: each plugin's state_dict, by family
    backend_state: bytes | None
    recorders: dict[str, Any]  #: the executive's truth and dump recorders
    version: int = VERSION
    extra: dict[str, Any] = field(default_factory=dict)


def file_digest(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write(folder: Path, checkpoint: Checkpoint, shared: dict[str, Any]) -> int:
    """Write ``checkpoint`` atomically into ``folder``; returns its size in bytes.

    ``shared``: the run's own objects by name, saved as references (see the module docstring).
    """
    data = named_pickle.dumps(checkpoint, shared)
    path = folder / FILE_NAME
    tmp = folder / f".{FILE_NAME}.tmp"
    with open(tmp, "wb") as file:
        file.write(data)
        file.flush()
        os.fsync(file.fileno())
    os.replace(tmp, path)
    return len(data)


def peek(folder: Path) -> Checkpoint:
    """The checkpoint in ``folder`` read without binding references (their names load as ``None``):
    enough to see which mission and options it was taken with."""
    return read(folder, _AnyName())


def read(folder: Path, shared: dict[str, Any]) -> Checkpoint:
    """The checkpoint in ``folder``, its references bound to ``shared``; :class:`CheckpointError` if there is
    none or it cannot be read."""
    path = folder / FILE_NAME
    if not path.is_file():
        raise CheckpointError(f"{folder} holds no {FILE_NAME}: the run ended before its first checkpoint "
                              f"(written after each finished dig cycle) or {folder} is not a run folder")
    try:
        checkpoint = named_pickle.loads(path.read_bytes(), shared)
    except named_pickle.UnknownName as exc:
        raise CheckpointError(f"the checkpoint refers to {exc.args[0]!r}, which this run does not have") from exc
    except Exception as exc:  # noqa: BLE001 - whatever is wrong with the file, the user gets why, not a traceback
        raise CheckpointError(f"{path} cannot be read ({type(exc).__name__}: {exc})") from exc
    if not isinstance(checkpoint, Checkpoint) or checkpoint.version != VERSION:
        found = getattr(checkpoint, "version", type(checkpoint).__name__)
        raise CheckpointError(f"{path} is checkpoint format {found}; this earthcut resumes format {VERSION}")
    return checkpoint


class _AnyName(dict):
    """Binds every saved reference to ``None`` (for :func:`peek`)."""

    def __contains__(self, key: object) -> bool:
        return True

    def __getitem__(self, key: str) -> None:
        return None
