"""What every plugin has in common, whatever its family.

A plugin is a class registered under its family's entry-point group
(``earthcut.mapping``, ``earthcut.planning``, ``earthcut.mpc``,
``earthcut.inspection``). It declares a pydantic ``Config`` model — the mission's
section for the plugin is validated against it, so a typo in a plugin setting is
reported at its line like any other mission error — and is constructed with the
machine model and a validated config. Each family adds its own few methods in
``plugins/<family>/base.py``.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict

from earthcut.model.machine import Machine


class PluginConfig(BaseModel):
    """Base of every plugin's config model: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class Plugin:
    """Base class of plugins: a name, a family, a config model and the machine it works for."""

    #: entry-point name, e.g. "kalman_grid"
    name: ClassVar[str] = ""
    #: "mapping", "planning", "mpc" or "inspection"
    family: ClassVar[str] = ""
    #: the plugin's config model
    Config: ClassVar[type[PluginConfig]] = PluginConfig

    def __init__(self, machine: Machine, config: PluginConfig | None = None):
        self.machine = machine
        self.config = config if config is not None else self.Config()

    # -- checkpoint and resume
    #: the attributes that carry what the plugin learnt during a mission (a map's cells), saved in a
    #: checkpoint and put back on resume; everything else is rebuilt from the machine and config
    resume_fields: ClassVar[tuple[str, ...]] = ()

    def state_dict(self) -> dict[str, Any]:
        """What must survive a resume (:attr:`resume_fields`); empty for a plugin that learns nothing."""
        return {name: getattr(self, name) for name in self.resume_fields}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Put back a :meth:`state_dict` saved by the same plugin."""
        unknown = sorted(set(state) - set(self.resume_fields))
        if unknown:
            raise ValueError(f"plugin {self.name!r} does not save {', '.join(unknown)}")
        for name, value in state.items():
            setattr(self, name, value)
