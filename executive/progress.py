"""Live progress of a running mission: a status panel on a terminal, one plain line per cycle otherwise.

Shows base location i of n, the cycle and its phase (or the inspection under way), the planned removal (the
planner's expected volume of the completed cycles: a machine knows no better until it weighs or maps the
bucket), the share of the ROI within tolerance on the map, machine time and the real-time factor; without
a terminal, a line per finished cycle and inspection, and one per arrival at a base location. Called by the runner after every tick;
it only reads (the mission log, the map), never acts.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

from earthcut.behaviours.telemetry import MissionLog

#: the map's share within tolerance is recomputed at most this often [s of machine time]
MAP_CHECK_PERIOD = 5.0
#: the terminal panel is redrawn at most this often [s of wall time]
REDRAW_PERIOD = 0.25


def inspection_text(record: Any) -> str:
    """What an inspection found, in a few words."""
    stats = record.stats or {}
    if record.status == "success" and stats:
        return (f"mean |error| {stats['mean_abs'] * 100:.1f} cm against the target, coverage {stats['coverage']:.0%}, "
                f"{record.pairs} pairs, {record.timings.get('total_s', 0.0):.1f} s of compute")
    return record.reason or record.status


class Progress:
    """The runner's ``after_tick`` hook that reports progress."""

    def __init__(self, log: MissionLog, within_fraction: Callable[[], float | None], stream: TextIO | None = None,
                 live: bool | None = None, wall_clock: Callable[[], float] = time.monotonic):
        self.log = log
        self.within_fraction = within_fraction
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self.wall_clock = wall_clock
        self._wall_start = wall_clock()
        self._machine_start: float | None = None
        self._fraction: float | None = None
        self._next_map_check = 0.0
        self._printed_cycles = 0
        self._printed_inspections = 0
        self._printed_arrivals = 0
        self._last_draw = -1e9
        self._live: Any = None

    def skip_shown(self) -> None:
        """Count what the log already holds as printed (a resumed run printed it before it stopped)."""
        self._printed_cycles = sum(c.status != "running" for c in self.log.cycles)
        self._printed_inspections = sum(r.status != "running" for r in self.log.inspections)
        self._printed_arrivals = len(self.log.arrivals)

    def __call__(self, tick: int, now: float) -> None:
        if self._machine_start is None:
            self._machine_start = now
        if now >= self._next_map_check:
            self._fraction = self.within_fraction()
            self._next_map_check = now + MAP_CHECK_PERIOD
        self._arrivals(now)
        if self.live:
            wall = self.wall_clock()
            if wall - self._last_draw >= REDRAW_PERIOD:
                self._draw(now)
                self._last_draw = wall
        else:
            self._lines(now)

    def line(self, now: float) -> str:
        """One line of the figures."""
        log = self.log
        cycle = log.current_cycle
        phase = cycle.phases[-1].phase if cycle and cycle.phases and cycle.status == "running" else (
            "planning" if cycle and cycle.status == "running" else "-")
        inspection = log.inspections[-1] if log.inspections else None
        if inspection is not None and inspection.status == "running":
            phase = f"inspecting (inspection {inspection.index})"
        removed = sum(c.expected_volume for c in log.cycles if c.status == "success")
        elapsed = now - (self._machine_start or now)
        wall = max(self.wall_clock() - self._wall_start, 1e-9)
        within = "-" if self._fraction is None else f"{self._fraction:.0%}"
        return (f"base {log.base_index + 1}/{log.base_count}  cycle {len(log.cycles)} "
                f"({cycle.planned_kind or cycle.kind if cycle else '-'})  phase {phase}  "
                f"planned removal {removed:.2f} m^3  ROI within tolerance {within}  "
                f"t {elapsed:.0f} s  x{elapsed / wall:.1f} real time")

    def _lines(self, now: float) -> None:
        finished = [c for c in self.log.cycles if c.status != "running"]
        while self._printed_cycles < len(finished):
            c = finished[self._printed_cycles]
            self._printed_cycles += 1
            print(f"cycle {c.index} {c.status}: {c.message[:120]} | {self.line(now)}", file=self.stream, flush=True)
        done = [r for r in self.log.inspections if r.status != "running"]
        while self._printed_inspections < len(done):
            r = done[self._printed_inspections]
            self._printed_inspections += 1
            print(f"inspection {r.index} {r.status}: {inspection_text(r)} | {self.line(now)}", file=self.stream,
                  flush=True)

    def _arrivals(self, now: float) -> None:
        """One line per arrival at a base location: how the pose was fixed (in both modes: it is rare)."""
        while self._printed_arrivals < len(self.log.arrivals):
            a = self.log.arrivals[self._printed_arrivals]
            self._printed_arrivals += 1
            text = (f"arrived at base location {a.base_index + 1} (drive {a.drives}): {a.method.replace('_', ' ')}, "
                    f"pose moved {a.correction_m * 100:.1f} cm / {a.correction_deg:.2f} deg; {a.reason[:120]}")
            if self._live is not None:
                self._live.console.print(text)
            else:
                print(text, file=self.stream, flush=True)

    def _draw(self, now: float) -> None:
        if self._live is None:
            from rich.console import Console
            from rich.live import Live

            self._live = Live(console=Console(file=self.stream), auto_refresh=False, transient=False)
            self._live.start()
        self._live.update(self.line(now), refresh=True)

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None
