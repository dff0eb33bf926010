"""The run report: what happened, written as ``report.json`` into the run's output folder.

Status, the reason the run ended, machine and wall durations, ticks, per-behaviour
timing, backend faults, leaves that are not built yet, what was running when the tree
was stopped, the node where it stopped, and the tree's history of status changes.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

#: bumped when a field changes meaning (2: the mission's results — final error, limits, cycles, ...)
REPORT_VERSION = 2


@dataclass
class BehaviourStats:
    """One node's activity over a run."""

    node: str  # path of names from the root, e.g. "Mission/Task/Preflight/BackendHealthy?"
    type: str
    ticks: int = 0
    starts: int = 0  # ticks on which it started (from a non-running status)
    successes: int = 0
    failures: int = 0
    running_s: float = 0.0  # machine time spent RUNNING [s]
    wall_ms: float = 0.0  # wall time spent in its own tick [ms]


@dataclass
class Transition:
    """A node's status change, seen after a tick."""

    tick: int
    time: float  # machine time [s]
    node: str
    old: str
    new: str
    feedback: str


@dataclass
class RunReport:
    mission: str
    mission_file: str
    status: str  # success | failure | stopped | error | not_run
    reason: str
    schema_version: int = REPORT_VERSION
    machine_time_s: float = 0.0
    wall_time_s: float = 0.0
    #: over the ROI against the target: mean/median/p95/max |error|, share within tolerance, and the source
    #: (the simulator's true terrain where there is one, else the map); null when nothing ran
    final_error: dict[str, Any] | None = None
    map_final_error: dict[str, Any] | None = None  # the same figures on the map, whatever the backend
    #: demanded power and flow against the machine's limits (max ratios, share of time saturated)
    limits: dict[str, Any] | None = None
    cycles: dict[str, Any] | None = None  # counts per base location and kind, and every cycle's record
    tracking: dict[str, Any] | None = None  # tip error of the true state against the phase references
    dump: dict[str, Any] | None = None  # where the dumped soil landed (simulation)
    base_locations: list[dict[str, Any]] = field(default_factory=list)
    calibration: str | None = None  # where the sensor extrinsics came from ("nominal" or a file)
    inspection: dict[str, Any] | None = None  # null when the mission has no inspection or none ran
    #: ground the bucket could not cut: spots, the ROI area left above the target, error against the reachable
    hard_ground: dict[str, Any] | None = None
    #: each hold for a person or vehicle in the swing envelope (AreaClear?, code 715): when, where, how near, resumed how
    intrusions: list[dict[str, Any]] = field(default_factory=list)
    files: dict[str, Any] = field(default_factory=dict)  # grids.npz and plots beside the report
    timing: dict[str, Any] = field(default_factory=dict)  # the executive's own tick times, real-time factor
    backend: str | None = None
    seed: int = 0
    started_at: str = field(default_factory=lambda: RunReport.now_iso())
    tick_rate_hz: float = 0.0
    ticks: int = 0
    duration: dict[str, float] = field(default_factory=lambda: {"machine_s": 0.0, "wall_s": 0.0})
    stopped_at: dict[str, Any] | None = None  # the tree's tip when it ended: node, status, feedback
    stopped_running: list[str] = field(default_factory=list)  # behaviours terminated by the stop
    unbuilt: list[dict[str, str]] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)  # plugins or backends that could not be had
    faults: list[dict[str, Any]] = field(default_factory=list)
    behaviours: list[BehaviourStats] = field(default_factory=list)
    history: list[Transition] = field(default_factory=list)
    history_truncated: bool = False
    error: str | None = None  # a traceback, when a behaviour or the backend raised
    resumed: int = 0  # how many times the run was resumed from a checkpoint (earthcut run --resume)
    checkpoint: dict[str, Any] | None = None  # the last checkpoint written: machine time, cycles, size, write time
    #: the operator station (with executive.operator_station): port, messages accepted and ignored, pauses, stop
    operator_station: dict[str, Any] | None = None

    @staticmethod
    def now_iso() -> str:
        """The time now as ``started_at`` gives it (UTC, to the second)."""
        return datetime.now(timezone.utc).isoformat(timespec="seconds")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def write(self, out_dir: str | Path) -> Path:
        """Write ``report.json`` into ``out_dir`` (created); atomic, so a reader never sees half a file."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "report.json"
        tmp = out / ".report.json.tmp"
        tmp.write_text(json.dumps(self.to_dict(), indent=2, default=_plain) + "\n", encoding="utf-8")
        os.replace(tmp, path)
        return path


def _plain(value: Any) -> Any:
    """JSON for numpy scalars and the like."""
    if hasattr(value, "item"):
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)
