"""Clocks for the CAN backend's timing: every deadline and rate is measured on one injected clock.

:class:`MonotonicClock` is a real machine's (wall) time; :class:`~.lockstep.Lockstep`
is the emulator's simulated time, which also drives the backend's I/O cycle, so a test
runs backend and machine step by step, deterministic and as fast as the CPU allows.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    #: whether the clock itself runs the I/O cycle (lockstep); otherwise the backend starts an I/O thread
    drives_io: bool

    def now(self) -> float: ...
    def wait_until(self, t: float) -> None: ...
    def wall(self, dt: float) -> float: ...
    def attach(self, cycle: Callable[[float], None]) -> None: ...
    def detach(self, cycle: Callable[[float], None]) -> None: ...


class MonotonicClock:
    """Seconds of ``time.monotonic`` since construction, times ``scale``; waiting sleeps.

    ``scale`` < 1 runs an emulated machine in slow motion (machine seconds per wall
    second, the emulator paced alike): every deadline and rate holds in machine time, and
    an executive too slow for real time on a small computer gets the wall time it needs.
    A real machine runs at 1.
    """

    drives_io = False

    def __init__(self, scale: float = 1.0) -> None:
        if not scale > 0:
            raise ValueError(f"clock scale must be positive, not {scale}")
        self.scale = scale
        self._t0 = time.monotonic()

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.scale

    def wall(self, dt: float) -> float:
        """Wall seconds of ``dt`` machine seconds."""
        return dt / self.scale

    def wait_until(self, t: float) -> None:
        while True:
            left = t - self.now()
            if left <= 0.0:
                return
            time.sleep(min(self.wall(left), 0.05))

    def attach(self, cycle: Callable[[float], None]) -> None:
        raise TypeError("a wall clock does not drive I/O: the backend runs its own thread")

    def detach(self, cycle: Callable[[float], None]) -> None:
        pass
