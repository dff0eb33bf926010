"""What the leaves record while a mission runs, for the report, the progress display and the bench.

Leaves append to one :class:`MissionLog` held by the tree's context; the executive
reads it after the run (``report.json``'s ``cycles``, the limit ratios, the timeline)
and while it runs (live progress). Nothing here is read back by the task itself, so
recording never changes what the machine does.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass
class PhaseRecord:
    """One tracked phase of a dig cycle."""

    phase: str  # approach | cut | lift | convey | dump
    start: float  # machine time [s]
    end: float = float("nan")
    status: str = "running"  # running | success | failure | stopped
    reason: str = ""
    code: int = 0  # PhaseError value (0 when it succeeded)
    planned_s: float = 0.0  # the reference's duration [s]
    ticks: int = 0
    max_mpc_ms: float = 0.0


@dataclass
class CycleRecord:
    """One dig cycle: its plan and its phases."""

    index: int  # 1-based count over the whole mission
    base_index: int
    kind: str  # normal_digging | tip_grading (what was asked)
    start: float
    planned_kind: str = ""  # what the planner actually planned
    swing: float = float("nan")  # excavation plane [rad]
    outcome: str = ""  # planner outcome name
    message: str = ""
    expected_volume: float = 0.0  # m^3
    plan_ms: float = 0.0  # planner wall time [ms]
    #: where the load is planned to land in the dump area: x, y, release_z, pile_height, volume (None: no area)
    landing: dict[str, float] | None = None
    end: float = float("nan")
    status: str = "running"
    phases: list[PhaseRecord] = field(default_factory=list)


@dataclass
class InspectionRecord:
    """One inspection sweep at a base location: what was captured, what it found, how long it took."""

    index: int  # 1-based count over the whole mission
    base_index: int
    start: float  # machine time [s]
    end: float = float("nan")
    status: str = "running"  # running | success | failure | stopped | skipped (nothing to inspect)
    reason: str = ""
    code: int = 0
    pairs: int = 0  # stereo pairs captured
    stats: dict[str, Any] = field(default_factory=dict)  # reconstruction vs target over the share
    timings: dict[str, float] = field(default_factory=dict)  # wall seconds per stage of the reconstruction
    info: dict[str, float] = field(default_factory=dict)  # the plugin's counts (tracks, points, costs)
    passed: bool | None = None  # InspectionPassed's verdict
    #: the reconstruction itself, for the report's grids and plots (not serialised)
    reconstruction: Any = field(default=None, repr=False)
    roi: Any = field(default=None, repr=False)  # the polygon inspected


@dataclass
class TickSample:
    """What one tick's command asked of the machine (for the limit ratios)."""

    time: float
    phase: str
    command: FloatArray  # (4,) commanded velocities
    pressures: FloatArray  # (4, 2) measured pressures the command is held against
    reference: FloatArray  # (4,) reference configuration at this tick


class MissionLog:
    """Cycles, phases and per-tick command samples of one run."""

    def __init__(self) -> None:
        self.cycles: list[CycleRecord] = []
        self.inspections: list[InspectionRecord] = []
        self.samples: list[TickSample] = []
        self.base_index = 0
        self.base_count = 1
        self.events: list[dict[str, Any]] = []  # base arrivals and other spans for the timeline
        self.arrivals: list[Any] = []  # base_moves.ArrivalRecord, one per arrival after a move
        self.unfinished: dict[int, str] = {}  # base index -> why its work failed (base_outcome.py)
        #: faults the leaves detected (a plugin that raised or answered garbage): the runner stops on these
        self.faults: list[Any] = []
        #: where cuts stalled on ground the bucket cannot cut (model.hard_ground.HardSpot), oldest first
        self.hard_spots: list[Any] = []
        #: each stretch of relief a cut held (behaviours.hard_ground.ReliefEpisode): a second at the same place
        #: and height in a later cycle is hard ground
        self.relief_episodes: list[Any] = []
        #: each stop for a person or vehicle in the envelope (behaviours.intrusion.AreaClear?): dicts, oldest first
        self.intrusions: list[dict[str, Any]] = []

    # -- writers
    def begin_cycle(self, kind: str, start: float) -> CycleRecord:
        record = CycleRecord(index=len(self.cycles) + 1, base_index=self.base_index, kind=kind, start=start)
        self.cycles.append(record)
        return record

    def begin_inspection(self, start: float) -> InspectionRecord:
        record = InspectionRecord(index=len(self.inspections) + 1, base_index=self.base_index, start=start)
        self.inspections.append(record)
        return record

    @property
    def current_cycle(self) -> CycleRecord | None:
        return self.cycles[-1] if self.cycles else None

    def begin_phase(self, phase: str, start: float, planned_s: float) -> PhaseRecord:
        record = PhaseRecord(phase=phase, start=start, planned_s=planned_s)
        cycle = self.current_cycle
        if cycle is not None:
            cycle.phases.append(record)
        return record

    def sample(self, time: float, phase: str, command: FloatArray, pressures: FloatArray,
               reference: FloatArray) -> None:
        self.samples.append(TickSample(time, phase, np.array(command, dtype=float),
                                       np.array(pressures, dtype=float), np.array(reference, dtype=float)))

    def span(self, lane: str, label: str, start: float, end: float, ok: bool) -> None:
        self.events.append({"lane": lane, "label": label, "start": start, "end": end, "ok": ok})

    # -- readers
    def cycle_dicts(self) -> list[dict[str, Any]]:
        return [asdict(c) for c in self.cycles]

    def inspection_dicts(self) -> list[dict[str, Any]]:
        """The inspections as plain data (without the reconstruction arrays)."""
        return [{f.name: getattr(r, f.name) for f in fields(r) if f.name not in ("reconstruction", "roi")}
                for r in self.inspections]

    def sample_arrays(self) -> dict[str, FloatArray]:
        """Per-tick arrays: ``time`` (T,), ``command`` (T, 4), ``pressures`` (T, 4, 2), ``reference`` (T, 4)."""
        if not self.samples:
            return {"time": np.zeros(0), "command": np.zeros((0, 4)), "pressures": np.zeros((0, 4, 2)),
                    "reference": np.zeros((0, 4)), "phase": np.zeros(0, dtype=object)}
        return {"time": np.array([s.time for s in self.samples]),
                "command": np.stack([s.command for s in self.samples]),
                "pressures": np.stack([s.pressures for s in self.samples]),
                "reference": np.stack([s.reference for s in self.samples]),
                "phase": np.array([s.phase for s in self.samples], dtype=object)}

    def timeline(self) -> list[dict[str, Any]]:
        """Spans for the timeline plot: every phase of every cycle, and the other recorded spans."""
        spans = list(self.events)
        for cycle in self.cycles:
            lane = f"base {cycle.base_index + 1}"
            for p in cycle.phases:
                label = "tip_grading" if (p.phase == "cut" and cycle.planned_kind == "tip_grading") else p.phase
                end = p.end if np.isfinite(p.end) else p.start
                spans.append({"lane": lane, "label": label, "start": p.start, "end": end,
                              "ok": p.status == "success"})
        return spans
