"""Raw sensor and actuator faults a run rehearses (the sim config's ``faults:``), applied where the data is made.

Each fault changes only what a sensor delivers or what an actuator does, at the point the
simulator produces it; nothing here reports anything. Detection is the backend's monitor's
(:class:`earthcut.backends.sim.backend.MeasurementMonitor`), from the measurements alone.

================  =====================================================================================
kind              what changes, from ``at_s`` on (machine time since the run started)
================  =====================================================================================
lidar_dropout     the LiDAR delivers no revolution (for ``duration_s``, or for good)
encoder_freeze    the arm's angle sensors — swing encoder and the link IMUs the joint angles come from —
                  repeat their last sample: ``q`` and ``q_rate`` hold bit for bit, their stamps go on
                  advancing (a sensor gateway that keeps sending a hung sensor's value)
pressure_dead     both pressure sensors of the actuator read nothing: 0 bar, flagged invalid (a 4-20 mA
                  loop below its live zero is a wire break the input card reports); stamps advance
valve_stuck       the actuator's pilot valve (EPPR) sticks at the pressure it had: its spool keeps that
                  opening whatever is commanded, a neutral command included; the e-stop's pilot-supply
                  cut-off drains every pilot line and the centring springs close the spool
crawler_stuck     the tracks do not move: a drive under way, or started later, makes no progress (true
                  pose and track odometry stay put) and never arrives
================  =====================================================================================

:class:`InjectedFaults` is plain data (numbers and numpy arrays), one attribute of the
backend (``SimBackend.injected``), so a checkpoint pickles it with the rest.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from earthcut.model.messages import MachineState

from .config import CrawlerStuck, EncoderFreeze, LidarDropout, PressureDead, ValveStuck
from .valves import ACTUATORS

FloatArray = NDArray[np.float64]

_EPS = 1e-9


@dataclass
class InjectedFaults:
    """The faults of one run and what they hold once begun (see the module docstring)."""

    #: (sensor, start, end) per LiDAR dropout [s]; end is inf for good
    lidar_dropouts: list[tuple[str, float, float]] = field(default_factory=list)
    encoder_freeze_at: float = math.inf
    #: (4,) when each actuator's pressure sensors die [s] (inf: never)
    pressure_dead_at: FloatArray = field(default_factory=lambda: np.full(4, math.inf))
    #: (4,) when each actuator's pilot valve sticks [s] (inf: never)
    valve_stuck_at: FloatArray = field(default_factory=lambda: np.full(4, math.inf))
    crawler_stuck_at: float = math.inf
    # -- what the faults hold, once begun
    frozen_q: FloatArray | None = None
    frozen_rate: FloatArray | None = None
    #: (4, 2) the pilot pressures the stuck valves hold [bar] (NaN rows: not stuck yet)
    stuck_pilot: FloatArray = field(default_factory=lambda: np.full((4, 2), np.nan))

    @classmethod
    def from_config(cls, faults: Iterable[object]) -> "InjectedFaults":
        """The faults of a ``SimConfig.faults`` list (several of a kind: the earliest start counts)."""
        out = cls()
        for fault in faults:
            if isinstance(fault, LidarDropout):
                end = math.inf if fault.duration_s is None else fault.at_s + fault.duration_s
                out.lidar_dropouts.append((fault.sensor, float(fault.at_s), end))
            elif isinstance(fault, EncoderFreeze):
                out.encoder_freeze_at = min(out.encoder_freeze_at, float(fault.at_s))
            elif isinstance(fault, PressureDead):
                i = ACTUATORS.index(fault.actuator)
                out.pressure_dead_at[i] = min(out.pressure_dead_at[i], float(fault.at_s))
            elif isinstance(fault, ValveStuck):
                i = ACTUATORS.index(fault.actuator)
                out.valve_stuck_at[i] = min(out.valve_stuck_at[i], float(fault.at_s))
            elif isinstance(fault, CrawlerStuck):
                out.crawler_stuck_at = min(out.crawler_stuck_at, float(fault.at_s))
            else:
                raise TypeError(f"not a fault of the sim config: {fault!r}")
        return out

    @property
    def measurement_faults(self) -> bool:
        """Whether any fault changes the machine state's measurement (else :meth:`measure` is the identity)."""
        return math.isfinite(self.encoder_freeze_at) or bool(np.isfinite(self.pressure_dead_at).any())

    # ------------------------------------------------------------------ sensors

    def measure(self, state: MachineState) -> MachineState:
        """``state`` as the faulted sensors deliver it (values and validity; the stamps are the sensors')."""
        if not self.measurement_faults:
            return state
        t = state.time + _EPS
        changes: dict[str, object] = {}
        if t >= self.encoder_freeze_at:
            if self.frozen_q is None:  # the first sample from the fault on is the one that repeats
                self.frozen_q, self.frozen_rate = state.q.copy(), state.q_rate.copy()
            assert self.frozen_rate is not None
            changes["q"], changes["q_rate"] = self.frozen_q.copy(), self.frozen_rate.copy()
        dead = t >= self.pressure_dead_at
        if dead.any():
            pressures = state.pressures.copy()
            pressures[dead] = 0.0
            valid = state.pressure_validity().copy()
            valid[dead] = False
            changes["pressures"], changes["pressures_valid"] = pressures, valid
        return dataclasses.replace(state, **changes) if changes else state

    def delivers_scan(self, sensor: str, time: float) -> bool:
        """Whether ``sensor``'s revolution ending at ``time`` is delivered."""
        return not any(name == sensor and start <= time + _EPS < end for name, start, end in self.lidar_dropouts)

    # ------------------------------------------------------------------ actuators

    def pilot(self, pilot: FloatArray, time: float) -> FloatArray:
        """The pilot pressures ``(4, 2)`` [bar] the spools get when ``pilot`` is asked for at ``time``."""
        stuck = time + _EPS >= self.valve_stuck_at
        if not stuck.any():
            return pilot
        starting = stuck & np.isnan(self.stuck_pilot[:, 0])
        self.stuck_pilot[starting] = pilot[starting]  # the pilot valve sticks where it is
        out = np.array(pilot, dtype=float)
        out[stuck] = self.stuck_pilot[stuck]
        return out

    def tracks_blocked(self, time: float) -> bool:
        """Whether the crawler's tracks are stuck at ``time``."""
        return time + _EPS >= self.crawler_stuck_at
