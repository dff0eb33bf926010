"""Checkpoints of a running mission and resuming from them (``earthcut run --resume DIR``).

:mod:`.writer` decides when and saves, :mod:`.store` is the file, :mod:`.tree_state`
the tree's own state, :mod:`.resume` puts it all back into a run built afresh.
"""

from .store import FILE_NAME, Checkpoint, CheckpointError

__all__ = ["FILE_NAME", "Checkpoint", "CheckpointError"]
