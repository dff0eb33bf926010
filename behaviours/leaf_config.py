"""The base of every leaf's parameters, apart from the leaves: a ``Config`` can be imported without py_trees.

Checking a tree validates the parameters it gives a leaf against the leaf's ``Config``
(:mod:`earthcut.executive.tree.parse`) without importing the behaviour itself where the
``Config`` lives in a module of its own (:mod:`.plan_cycle_config`).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class LeafConfig(BaseModel):
    """Base of every leaf's parameters: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


__all__ = ["LeafConfig"]
