"""Per-input deadlines: each frame the executive relies on must arrive within a few of its periods."""

from __future__ import annotations

import math


class DeadlineMonitor:
    """Last valid arrival per input; an input is late once ``factor`` periods have passed without one."""

    def __init__(self, periods: dict[str, float], factor: float = 3.0):
        self.deadlines = {name: factor * period for name, period in periods.items()}
        self._last = {name: -math.inf for name in periods}

    def start(self, now: float) -> None:
        """Deadlines count from ``now`` for inputs not seen yet."""
        self._last = {name: max(t, now) if math.isfinite(t) else now for name, t in self._last.items()}

    def seen(self, name: str, now: float) -> None:
        if name in self._last:
            self._last[name] = now

    def last(self, name: str) -> float:
        return self._last[name]

    def late(self, now: float) -> list[tuple[str, float]]:
        """(input, age) of every input past its deadline."""
        return [(name, now - t) for name, t in self._last.items() if now - t > self.deadlines[name] + 1e-9]
