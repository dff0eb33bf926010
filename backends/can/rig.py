"""The emulated machine and a CAN backend in one process, on python-can's virtual bus, in lockstep.

For tests and benchmarks: a (started) ``SimBackend`` behind an
:class:`~.emulator.Emulator` on one end of a virtual channel, a
:class:`~.backend.CanBackend` on the other, both on the emulator's clock
(:class:`~.lockstep.Lockstep`). LiDAR scans and stereo pairs go through the emulator's
loopback stream, the simulator's truth through its side channel.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import can

from earthcut.backends.base import SiteSetup
from earthcut.model.machine import Machine

from .backend import CanBackend
from .emulator import Emulator
from .injection import Injection
from .lockstep import Lockstep

_channels = itertools.count()


@dataclass
class LockstepRig:
    sim: Any  # SimBackend
    emulator: Emulator
    clock: Lockstep
    backend: CanBackend
    buses: tuple[can.BusABC, can.BusABC]

    def close(self) -> None:
        self.backend.close()
        close = getattr(self.sim, "close", None)
        if close is not None:
            close()
        for bus in self.buses:
            bus.shutdown()


def lockstep_rig(machine: Machine, site: SiteSetup, sim: Any, config: Mapping[str, Any] | None = None,
                 injections: Iterable[Injection] = ()) -> LockstepRig:
    """Wire an already built (and started) simulator to a CAN backend over a fresh virtual channel."""
    channel = f"earthcut-lockstep-{next(_channels)}"
    machine_bus = can.Bus(interface="virtual", channel=channel)
    exec_bus = can.Bus(interface="virtual", channel=channel)
    emulator = Emulator(sim, machine_bus, injections=injections)
    clock = Lockstep(emulator)
    backend = CanBackend(machine, site, dict(config or {}), bus=exec_bus, clock=clock, sensors=emulator.sensors,
                         truth=emulator.truth)
    return LockstepRig(sim, emulator, clock, backend, (machine_bus, exec_bus))

