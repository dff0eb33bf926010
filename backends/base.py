"""The backend protocol: how the executive and its behaviours talk to a machine.

A backend is the machine — simulated (``sim``) or real over CAN (``can``). The
executive ticks its behaviour tree at a fixed rate of *machine time*: each tick it
calls :meth:`Backend.advance` (a simulator steps physics as fast as it can; a real
machine waits for the wall clock), reads :meth:`Backend.state` and the sensors,
and sends :class:`~earthcut.model.messages.ActuatorCommand` references that the
backend's low-level controller tracks at its own rate (the simulator's ``control_rate``,
100 Hz by default) until they expire.

Safety contract, for every backend:

* :meth:`stop` puts all valves to neutral; it is idempotent and never raises.
* A command older than its ``hold`` time is replaced by neutral.
* A sensor or bus fault that makes continuing unsafe stops the machine and is
  reported through :meth:`faults` (the report says why).

Backends are registered under the ``earthcut.backends`` entry-point group; each
has a pydantic ``Config`` model that the mission's ``backend:`` section (minus
``kind``) is validated against.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict

from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.model.machine import Machine
from earthcut.model.messages import ActuatorCommand, Fault, LidarScan, MachineState, StereoPair


class BackendConfig(BaseModel):
    """Base of every backend's config model (unknown keys are errors)."""

    model_config = ConfigDict(extra="forbid", validate_default=True)


@dataclass(frozen=True)
class SiteSetup:
    """What a backend needs to know of the site: the ground it starts with and where it stands."""

    grid: GridSpec  # the area the backend models
    initial_heights: NDArray[np.float64]  # (ny, nx) ground at the start [m]
    start: BasePose  # crawler pose at the start
    dump_site: tuple[float, float, float]  # (x, y, z) where the bucket is emptied [m]


@dataclass(frozen=True)
class GroundTruth:
    """What really is, for evaluation only (simulators); plugins must never read it."""

    time: float
    grid: GridSpec
    heights: NDArray[np.float64]
    state: MachineState
    bucket_soil: float  # m^3 of soil in the bucket
    #: people and vehicles on the site (sim ``obstacles:``): dicts of name, kind, centre, rotation, half_extents
    obstacles: tuple = ()


class Backend(abc.ABC):
    """One machine, real or simulated."""

    #: entry-point name, e.g. "sim"
    name: ClassVar[str] = ""
    #: the backend's config model
    Config: ClassVar[type[BackendConfig]] = BackendConfig
    #: machine time is the wall clock (a real machine): work that takes wall time must not block a tick.
    #: False for a simulator, whose clock only moves in :meth:`advance` (results must not depend on CPU speed)
    realtime: ClassVar[bool] = False

    @classmethod
    def validated_config(cls, config: BackendConfig | Mapping[str, Any] | None) -> BackendConfig:
        """``config`` as this backend's own model: None gives its defaults, a mapping is validated."""
        if config is None:
            return cls.Config()
        if isinstance(config, cls.Config):
            return config
        return cls.Config.model_validate(dict(config))

    def __init__(self, machine: Machine, site: SiteSetup, config: BackendConfig, seed: int = 0):
        self.machine = machine
        self.site = site
        self.config = config
        self.seed = seed

    # -- lifecycle
    @abc.abstractmethod
    def start(self) -> None:
        """Bring the machine up (sensors streaming, valves armed but neutral)."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Valves to neutral and sensors off. Idempotent; never raises."""

    # -- time
    @abc.abstractmethod
    def now(self) -> float:
        """Machine time [s]."""

    @abc.abstractmethod
    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds of machine time pass (a simulator steps; a real machine waits)."""

    # -- sensing
    @abc.abstractmethod
    def state(self) -> MachineState:
        """Latest configuration, rates and pressures as measured."""

    @abc.abstractmethod
    def lidar_scans(self) -> list[LidarScan]:
        """LiDAR revolutions completed since the last call (both sensors).

        ``pose`` is composed from the machine file's nominal mount and the measured ``q`` and ``base``; the
        consumers re-pose each scan from its ``q``, ``base`` and the calibration's extrinsics
        (:mod:`earthcut.model.calibration.extrinsics`, ``CalibrationLoaded?``), so a backend needs no calibration."""

    @abc.abstractmethod
    def capture_stereo(self) -> StereoPair | None:
        """A stereo pair taken now (None if the camera cannot deliver one now); its ``pose_prior`` is the nominal
        mount's at the measured ``q``, re-composed by the consumers from the calibration as a scan's pose is."""

    # -- acting
    @abc.abstractmethod
    def command(self, command: ActuatorCommand) -> None:
        """Velocity references for the low-level controller."""

    @abc.abstractmethod
    def drive_base(self, target: BasePose) -> None:
        """Start driving the crawler to ``target``; ``state().moving_base`` is true until it arrives."""

    @abc.abstractmethod
    def estop(self, reason: str) -> None:
        """Emergency stop: neutral now and latched until the backend is restarted."""

    @abc.abstractmethod
    def faults(self) -> list[Fault]:
        """Faults raised since start, oldest first."""

    # -- checkpoint and resume
    def snapshot(self) -> bytes | None:
        """The backend's state for a checkpoint, restored by :meth:`restore` to resume a mission.

        ``None`` (the default): nothing to save — a real machine is its own state, and a
        resumed mission finds it where it stopped. A simulator saves its whole world.
        """
        return None

    def restore(self, data: bytes | None) -> None:
        """Continue from :meth:`snapshot`'s bytes (called after construction, before :meth:`start`)."""
        if data is not None:
            raise NotImplementedError(f"backend {self.name!r} cannot restore a saved state")

    # -- evaluation
    def ground_truth(self) -> GroundTruth | None:
        """True terrain and state (simulators only)."""
        return None

    def true_state(self) -> MachineState | None:
        """The true machine state without the terrain copy (simulators only; for evaluation, every tick)."""
        return None
