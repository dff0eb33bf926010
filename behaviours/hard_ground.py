"""Telling ground the bucket cannot cut from ground it is cutting: a stall at relief pressure.

While cutting, a cylinder at its relief pressure is normal for a moment (a hard patch, the
bucket filling). Bedrock or a boulder shows as that pressure *held* while the cutting edge
either no longer moves (the pump's whole force goes into the rock) or slides on above the
path it should cut along (a grading pass riding on the rock). :class:`StallWatch` looks at
the measured pressures of boom, stick and bucket (the swing does not push into the ground),
the tip's position and its height above the reference, each tick, and says when relief
with the edge still or riding high has held for ``hold_s``. A cylinder pushing at its
relief valve does not read relief on every sample (the valve cracks and reseats; the
simulator's pressures alternate between steps): relief counts as held while it was
reached at least once in every ``peak_window_s``. It reads only what the machine
measures — never a simulator's bedrock.

A cut can also meet the rock on its planned path: a grading pass taking its layer just
into the rock's top follows its path at relief, scraping, and the ground stays where it
was. One such pass looks like hard soil; the second at the same place and height is
lack of progress. :meth:`StallWatch.held` gives each stretch of relief held ``hold_s``
(:class:`ReliefEpisode`), and :func:`repeated` finds an earlier one of another cycle
within ``near_m`` in plan and ``height_m`` in height: hard ground there too.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: the actuators whose pressure pushes the bucket into the ground (indices into MachineState.pressures)
DIGGING_ACTUATORS = slice(1, 4)  # boom, stick, bucket


@dataclass(frozen=True)
class Stall:
    """A stall found: where the edge stopped, at what pressure, for how long."""

    tip: NDArray[np.float64]  # (3,) site position of the cutting edge's middle [m]
    actuator: int  # index of the actuator at relief (1 boom, 2 stick, 3 bucket)
    pressure: float  # [Pa]
    held_s: float
    moved_m: float  # how far the edge moved while it held
    above_m: float | None  # how far the edge was above its reference when it was found [m]


@dataclass(frozen=True)
class ReliefEpisode:
    """Relief held ``hold_s`` while cutting: where the edge was when it had held that long."""

    x: float
    y: float
    z: float
    time: float


def repeated(episode: ReliefEpisode, earlier: list[ReliefEpisode], before: float, near_m: float = 0.3,
             height_m: float = 0.05) -> ReliefEpisode | None:
    """An episode before machine time ``before`` (an earlier cycle's) at the same place and height, if any."""
    for other in earlier:
        if other.time < before and math.hypot(other.x - episode.x, other.y - episode.y) <= near_m \
                and abs(other.z - episode.z) <= height_m:
            return other
    return None


class StallWatch:
    """Relief pressure held with the edge standing still, tick by tick (an injected time: machine time)."""

    NAMES = ("swing", "boom", "stick", "bucket")

    def __init__(self, relief_pressure: float, fraction: float = 0.95, hold_s: float = 1.0,
                 progress_m: float = 0.05, lift_m: float = 0.08, peak_window_s: float = 0.35):
        self.threshold = fraction * relief_pressure
        self.hold_s = hold_s
        self.progress_m = progress_m
        self.lift_m = lift_m
        self.peak_window_s = peak_window_s
        self._recent: deque[tuple[float, NDArray[np.float64]]] = deque()  # (time, per-actuator peak)
        self._relief_since: float | None = None  # relief held since, moving or not
        self._episode_given = False
        self._tip_now, self._time_now = np.full(3, np.nan), 0.0
        self._since: float | None = None
        self._tip0: NDArray[np.float64] | None = None

    def update(self, time: float, pressures: NDArray[np.float64], tip: NDArray[np.float64],
               valid: NDArray[np.bool_] | None = None, above: float | None = None) -> Stall | None:
        """This tick's reading; a :class:`Stall` once relief has held for ``hold_s``, the edge on every tick
        of it either within ``progress_m`` of where it was when it began or at least ``lift_m`` above its
        reference (``above``: the tip's height over the reference's now). A pressure sensor that does not
        vouch for itself is left out."""
        digging = np.asarray(pressures, dtype=float)[DIGGING_ACTUATORS]
        if valid is not None:
            digging = np.where(np.asarray(valid, dtype=bool)[DIGGING_ACTUATORS], digging, 0.0)
        digging = np.where(np.isfinite(digging), digging, 0.0)
        self._recent.append((time, digging.max(axis=1)))  # the loaded side of each cylinder
        while self._recent and self._recent[0][0] < time - self.peak_window_s + 1e-9:
            self._recent.popleft()
        peak = np.max([p for _, p in self._recent], axis=0)  # held over the window: relief reached in it
        tip = np.asarray(tip, dtype=float)
        if peak.max() < self.threshold or not np.all(np.isfinite(tip)):
            self._since = self._tip0 = self._relief_since = None
            self._episode_given = False
            return None
        if self._relief_since is None:
            self._relief_since = time
        self._tip_now, self._time_now = tip, time
        if self._since is None or self._tip0 is None:
            self._since, self._tip0 = time, tip
            return None
        moved = float(np.linalg.norm(tip - self._tip0))
        riding = above is not None and np.isfinite(above) and above >= self.lift_m
        if moved > self.progress_m and not riding:  # cutting on, if slowly: the window starts again from here
            self._since, self._tip0 = time, tip
            return None
        if time - self._since < self.hold_s - 1e-9:
            return None
        actuator = int(np.argmax(peak)) + DIGGING_ACTUATORS.start
        return Stall(tip=tip, actuator=actuator, pressure=float(peak.max()), held_s=time - self._since,
                     moved_m=moved, above_m=None if above is None else float(above))

    def held(self) -> ReliefEpisode | None:
        """The stretch of relief under way, once (the first tick it has held ``hold_s``, moving or not)."""
        if self._relief_since is None or self._episode_given:
            return None
        if self._time_now - self._relief_since < self.hold_s - 1e-9:
            return None
        self._episode_given = True
        x, y, z = (float(v) for v in self._tip_now)
        return ReliefEpisode(x, y, z, self._time_now)

    def describe(self, stall: Stall) -> str:
        x, y, z = stall.tip
        how = (f"the edge riding {stall.above_m * 100:.0f} cm above its path" if stall.above_m is not None
               and stall.above_m >= self.lift_m else f"the edge {stall.moved_m * 100:.0f} mm from where it stopped")
        return (f"the bucket held {stall.pressure / 1e5:.0f} bar ({self.NAMES[stall.actuator]}) for "
                f"{stall.held_s:.1f} s, {how}, at ({x:.2f}, {y:.2f}, {z:.2f}) m")
