"""Where the valve spools stand (swing and cylinders), from the commands the MPC itself sent.

The prediction model's velocity state is the flow the opened valves pass (the lagged
valve reference, :mod:`.problem`): that is what the pump must deliver and what the power
and flow rows limit. The *measured* velocity equals it only while a cylinder follows its
valve. A cylinder stalled against hard ground stands still with its spool open, the oil
going over the relief valve: started from the measured velocity, the model believes the
spool nearly shut, keeps commanding it open, and the pump is asked for more power than the
model sees (``face45_sandy``: 1.13 of the limit demanded at 344 bar while the plan showed
0.66); so does a swing accelerating against its inertia at relief. The spool's own state
needs no sensor: it is the first-order lag (time constant ``tau``) of the references sent,
each held for its ``hold`` and neutral after it.

The estimate is kept only between the ticks of one reference (``clear()`` at a reset: the
executive may have commanded the valves otherwise in between; and after a safe stop) and
only across a gap no longer than ``max_gap``; otherwise the caller uses the measured velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class _Sent:
    time: float
    start: np.ndarray  # (4,) spool state when the command was sent
    command: np.ndarray  # (4,) the valve references sent
    hold: float  # how long the backend holds it before going neutral [s]


class SpoolState:
    """The four valves' spool states (as velocities [m/s]) implied by the commands sent."""

    def __init__(self, time_constant: float, max_gap: float = 0.5):
        self.time_constant = float(time_constant)
        self.max_gap = float(max_gap)
        self._sent: _Sent | None = None

    def clear(self) -> None:
        self._sent = None

    def at(self, time: float) -> np.ndarray | None:
        """The spool states at ``time``, or None when there is nothing to go on (no command, a long gap, the past)."""
        sent = self._sent
        if sent is None or not (0.0 <= time - sent.time <= self.max_gap):
            return None
        held = min(time - sent.time, sent.hold)
        state = self._lag(sent.start, sent.command, held)
        return self._lag(state, np.zeros(4), time - sent.time - held)  # neutral once the hold ran out

    def sent(self, time: float, start: np.ndarray, command: np.ndarray, hold: float) -> None:
        """Record the command sent at ``time`` from spool states ``start`` (both (4,): swing, boom, stick, bucket)."""
        command = np.asarray(command, dtype=float)
        start = np.asarray(start, dtype=float)
        if command.shape != (4,) or start.shape != (4,) or not (np.all(np.isfinite(command))
                                                                and np.all(np.isfinite(start))
                                                                and math.isfinite(hold) and hold >= 0.0):
            self._sent = None  # nothing trustworthy to integrate: fall back to the measurement
            return
        self._sent = _Sent(float(time), start.copy(), command.copy(), float(hold))

    def _lag(self, start: np.ndarray, target: np.ndarray, duration: float) -> np.ndarray:
        if self.time_constant <= 0.0 or duration <= 0.0:
            return target.copy() if duration > 0.0 else start.copy()
        decay = math.exp(-duration / self.time_constant)
        return target + (start - target) * decay
