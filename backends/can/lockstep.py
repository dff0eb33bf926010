"""Backend and emulator in one process, in lockstep on the emulator's (simulated) clock.

Each step of machine time: the emulator steps (receives the executive's frames, steps
the simulator, publishes its sensors), then every attached I/O cycle runs at the new
time (receives those frames, checks deadlines, sends commands). Waiting on this clock
is what makes machine time pass, so a backend using it behaves as over a real bus but
deterministically and without a wall-clock thread.
"""

from __future__ import annotations

from collections.abc import Callable

from .emulator import Emulator


class Lockstep:
    drives_io = True

    def __init__(self, emulator: Emulator):
        self.emulator = emulator
        self._cycles: list[Callable[[float], None]] = []
        self.busy: Callable[[float], bool] | None = None  # tests: pretend the control thread is elsewhere

    def now(self) -> float:
        return self.emulator.now()

    def attach(self, cycle: Callable[[float], None]) -> None:
        if cycle not in self._cycles:
            self._cycles.append(cycle)

    def detach(self, cycle: Callable[[float], None]) -> None:
        if cycle in self._cycles:
            self._cycles.remove(cycle)

    def wall(self, dt: float) -> float:
        return 0.0  # lockstep time passes only by stepping

    def step(self) -> None:
        self.emulator.step()
        now = self.now()
        for cycle in list(self._cycles):
            cycle(now)

    def wait_until(self, t: float) -> None:
        while self.now() < t - 1e-9:
            self.step()
