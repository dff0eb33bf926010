"""``run.mcap``: the run log, written tick by tick, for Foxglove and ``earthcut replay``.

The runner calls :class:`RunLog` after every tick (beside the truth recorder and the
progress display); it only reads — the tree's statuses, the backend's measured state
and faults, the blackboard (map, scans, commands, plan; under their default keys of
:mod:`earthcut.behaviours.keys`) and the mission log — and never acts, so a run with
the log does what a run without it does. The topics are in :mod:`.run_log_topics` and
docs/run-log.md.

Size and speed. The tree, the machine state, the command, the hydraulics and the
tracking have a message every tick (they compress well); the map goes in at most every
``map_period_s`` of machine time, the LiDAR points every ``points_period_s``
(at most ``max_points`` of them); the hydraulics, the tracking and the tip trail are computed
for the ticks of the last ``batch_period_s`` at once (one kinematics call, not ten). Chunks are
zstd-compressed. If the file still grows faster than ``max_mb_per_minute`` of machine
time, the map and point periods double. What the log costs is timed (report.json's
``timing.run_log``: messages, bytes, wall_s).

A log cut short (a kill, a crash) is readable up to its last whole chunk: chunks are
written and flushed to the file as they fill, and :func:`read_messages` reads a file
without its summary section in order, stopping where it ends.
"""

from __future__ import annotations

import json
import struct
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import py_trees
from py_trees.behaviour import Behaviour

from earthcut.backends.base import Backend
from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.messages import MachineState
from earthcut.model.terrain import heights, rasterize

from . import evaluation
from . import run_log_topics as topics
from .mission import LoadedMission
from .runner import node_paths, type_name

#: the file's name in a run folder
FILE_NAME = "run.mcap"
#: the MCAP profile field: none of the registered ones (ros1, ros2) applies to JSON channels
PROFILE = ""
#: compact JSON, NaN refused (every float is made finite or None before)
_ENCODE = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


@dataclass(frozen=True)
class LogSettings:
    """What the log keeps and how often (machine time)."""

    map_period_s: float = 5.0
    points_period_s: float = 1.0
    max_points: int = 4000
    batch_period_s: float = 1.0  # /hydraulics and /tracking/error are computed this often, for the ticks since
    plan_samples_per_phase: int = 40
    chunk_bytes: int = 512 * 1024  # uncompressed chunk size: a kill loses at most this much, a few seconds
    max_mb_per_minute: float = 20.0


@dataclass
class LogStats:
    messages: int = 0
    bytes: int = 0
    wall_s: float = 0.0
    error: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _preorder(root: Behaviour) -> list[Behaviour]:
    nodes, stack = [], [root]
    while stack:
        node = stack.pop()
        nodes.append(node)
        stack.extend(reversed(node.children))
    return nodes


@dataclass(frozen=True)
class _Row:
    """One tick's values for the topics computed a second at a time."""

    time: float
    pressures: Any
    rates: Any
    velocities: np.ndarray | None
    q: Any
    base: BasePose
    reference: Any
    phase: str | None


def _mcap_writer(stream: BinaryIO, chunk_bytes: int) -> Any:
    from mcap.writer import CompressionType, Writer  # noqa: PLC0415 - only a run needs it

    return Writer(stream, chunk_size=chunk_bytes, compression=CompressionType.ZSTD)


class RunLog:
    """Writes one run's ``run.mcap``; call it after every tick, then :meth:`close`."""

    def __init__(self, path: str | Path, mission: LoadedMission, root: Behaviour, backend: Backend,
                 context: MissionContext, settings: LogSettings | None = None,
                 metadata: dict[str, str] | None = None):
        self.path = Path(path)
        self.mission = mission
        self.backend = backend
        self.context = context
        self.settings = settings or LogSettings()
        self.stats = LogStats()
        self.machine = mission.machine
        self.nodes = _preorder(root)  # parents before children, as the tree is printed
        paths = node_paths(root)
        self._node_info = [(paths[n.id], n.name, type_name(n)) for n in self.nodes]
        self.root = root
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = _mcap_writer(self._file, self.settings.chunk_bytes)
        self._writer.start(profile=PROFILE, library="earthcut")
        self._channels: dict[str, int] = {}
        for topic in topics.TOPICS:
            schema_id = self._writer.register_schema(topic.schema.get("title", topic.name), "jsonschema",
                                                     json.dumps(topic.schema).encode())
            self._channels[topic.name] = self._writer.register_channel(
                topic.name, "json", schema_id, {"description": topic.description})
        self._writer.add_metadata("run", {k: str(v) for k, v in (metadata or {}).items()})
        self._map_period = self.settings.map_period_s
        self._points_period = self.settings.points_period_s
        self._next_map = self._next_points = self._next_batch = self._next_budget = -np.inf
        self._rows: list[_Row] = []
        self._start: float | None = None
        self._last_map: Any = None
        self._target_on: dict[GridSpec, np.ndarray] = {}
        self._plan: Any = None
        self._trail: list[list[float]] = []
        self._cycles = self._inspections = self._faults = 0
        self._site_key: tuple[int, int] | None = None
        self._node_parts: list[tuple[str, str, str] | None] = [None] * len(self.nodes)
        self._closed = False

    # ------------------------------------------------------------------ writing

    def _write(self, topic: str, t: float, message: dict[str, Any]) -> None:
        self._add(topic, t, _ENCODE(message).encode())

    def _add(self, topic: str, t: float, data: bytes) -> None:
        ns = topics.nanoseconds(t)
        self._writer.add_message(self._channels[topic], log_time=ns, data=data, publish_time=ns)
        self.stats.messages += 1

    def __call__(self, tick: int, now: float) -> None:
        """After a tick: write what this tick brought. A failure stops the log, never the run."""
        if self._closed or self.stats.error is not None:
            return
        start = time.perf_counter()
        try:
            self._tick(tick, now)
            assert self._file is not None
            self._file.flush()  # a chunk the writer finished reaches the file now, not at exit
        except Exception as exc:  # noqa: BLE001 - the run goes on without its log, and the report says so
            self.stats.error = f"{type(exc).__name__}: {exc}"
            print(f"warning: the run log stopped at {now:.1f} s ({self.stats.error}); the run goes on",
                  file=sys.stderr)
        self.stats.wall_s += time.perf_counter() - start

    def _tick(self, tick: int, now: float) -> None:
        if self._start is None:
            self._start = now
        storage = py_trees.blackboard.Blackboard.storage
        self._tree(tick, now)
        measured = self.context.base_correction.state(self.backend.state())
        estimate = storage.get(keys.MACHINE_ESTIMATE)  # the joint filter's, when it ran this tick
        fresh = isinstance(estimate, MachineState) and abs(estimate.time - now) < 1e-6
        estimate = estimate if fresh else None
        believed = estimate or measured
        self._state(now, measured, estimate)
        sample = self._sample_now(now)
        command = storage.get(keys.MACHINE_COMMAND)
        velocities = None if command is None else np.asarray(command, dtype=float).ravel()
        if velocities is not None and velocities.shape == (4,):
            self._write("/machine/command", now, {"timestamp": topics.stamp(now), "velocities": topics.floats(velocities),
                                                  "phase": sample.phase if sample is not None else None})
        else:
            velocities = None
        self._rows.append(_Row(now, np.array(measured.pressures, dtype=float), np.array(measured.q_rate, dtype=float),
                               velocities, np.array(believed.q, dtype=float), believed.base,
                               None if sample is None else sample.reference, None if sample is None else sample.phase))
        if now >= self._next_batch:
            self._next_batch = now + self.settings.batch_period_s
            self._flush_rows(now)
        self._cycle_plan(now, storage.get(keys.CYCLE_PLAN), believed.base)
        if now >= self._next_map:
            self._map(now, storage.get(keys.ELEVATION_MAP))
        if now >= self._next_points:
            self._points(now, storage.get(keys.LIDAR_SCANS))
        self._site(now, believed.base)
        self._records(now)
        if now >= self._next_budget:
            self._keep_to_budget(now)

    def _tree(self, tick: int, now: float) -> None:
        # a node's JSON is re-encoded only when its status or feedback changed: most do not, tick to tick
        parts = self._node_parts
        for i, node in enumerate(self.nodes):
            status, feedback = node.status.value, node.feedback_message
            part = parts[i]
            if part is None or part[0] != status or part[1] != feedback:
                path, name, kind = self._node_info[i]
                parts[i] = (status, feedback, _ENCODE({"path": path, "name": name, "type": kind, "status": status,
                                                       "feedback": feedback}))
        head = _ENCODE({"timestamp": topics.stamp(now), "tick": tick, "status": self.root.status.value})
        data = f'{head[:-1]},"nodes":[{",".join(p[2] for p in parts)}]}}'.encode()
        self._add("/tree", now, data)

    @staticmethod
    def _state_dict(state: MachineState) -> dict[str, Any]:
        return {"q": topics.floats(state.q), "q_rate": topics.floats(state.q_rate),
                "base": topics.base_dict(state.base), "moving_base": bool(state.moving_base)}

    def _state(self, now: float, measured: MachineState, estimate: MachineState | None) -> None:
        message: dict[str, Any] = {"timestamp": topics.stamp(now), "measured": self._state_dict(measured)}
        if estimate is not None:
            message["estimate"] = self._state_dict(estimate)
        true = self.backend.true_state()
        if true is not None:
            message["true"] = self._state_dict(true)
        self._write("/machine/state", now, message)

    def _flush_rows(self, now: float) -> None:
        """/hydraulics and /tracking/error of the ticks since the last flush, computed in one go (the
        kinematics and the hydraulic model cost about the same for ten rows as for one)."""
        rows, self._rows = self._rows, []
        if rows:
            self._hydraulics(rows)
            self._tracking(rows)
        if self._trail:
            self._write("/tracking/tip", now, topics.scene([topics.entity(
                now, "tip", lines=[topics.line(np.array(self._trail), topics.color(1.0, 0.85, 0.1), thickness=0.04)])]))

    def _hydraulics(self, rows: list[_Row]) -> None:
        hyd = self.machine.hydraulics
        pressures = np.stack([np.asarray(r.pressures, dtype=float) for r in rows])
        rates = np.stack([np.asarray(r.rates, dtype=float) for r in rows])
        flow = hyd.pump_flow(rates) / hyd.pump_flow_max
        power = hyd.power(rates, pressures) / hyd.power_max
        pressure_ratio = pressures.reshape(len(rows), -1).max(axis=1) / hyd.relief_pressure
        commanded = [i for i, r in enumerate(rows) if r.velocities is not None]
        demanded: dict[int, tuple[float, float, float]] = {}
        if commanded:
            u = np.stack([rows[i].velocities for i in commanded])  # type: ignore[misc]
            d_flow, d_power, d_speed = evaluation.demand_ratios(hyd, u, pressures[commanded])
            demanded = {i: (d_flow[k], d_power[k], d_speed[k]) for k, i in enumerate(commanded)}
        fixed = {"relief_pressure_bar": topics.number(hyd.relief_pressure / 1e5, 2),
                 "pump_flow_max_l_min": topics.number(hyd.pump_flow_max * 60e3, 1),
                 "power_max_kw": topics.number(hyd.power_max / 1e3, 1)}
        for i, row in enumerate(rows):
            d = demanded.get(i)
            self._write("/hydraulics", row.time, {
                "timestamp": topics.stamp(row.time),
                "pressures_bar": [topics.floats(line, 2) for line in pressures[i] / 1e5],
                "pressure_ratio_max": topics.number(pressure_ratio[i]),
                "measured_flow_ratio": topics.number(flow[i]), "measured_power_ratio": topics.number(power[i]),
                "demanded_flow_ratio": None if d is None else topics.number(d[0]),
                "demanded_power_ratio": None if d is None else topics.number(d[1]),
                "demanded_velocity_ratio": None if d is None else topics.number(d[2]), **fixed})

    def _sample_now(self, now: float) -> Any:
        samples = self.context.log.samples
        if samples and abs(samples[-1].time - now) < 1e-6:
            return samples[-1]
        return None

    def _tracking(self, rows: list[_Row]) -> None:
        tracked = [r for r in rows if r.reference is not None]
        kinematics = self.machine.kinematics
        start = 0
        while start < len(tracked):  # runs of rows on one crawler pose: one kinematics call each
            end = start + 1
            while end < len(tracked) and tracked[end].base == tracked[start].base:
                end += 1
            run = tracked[start:end]
            q = np.stack([np.asarray(r.q, dtype=float) for r in run] + [np.asarray(r.reference, dtype=float)
                                                                          for r in run])
            tips = kinematics.tip_position(q, run[0].base)
            for k, row in enumerate(run):
                tip, reference = tips[k], tips[len(run) + k]
                self._write("/tracking/error", row.time, {
                    "timestamp": topics.stamp(row.time), "phase": row.phase, "tip": topics.floats(tip, 4),
                    "reference": topics.floats(reference, 4),
                    "error_m": topics.number(np.linalg.norm(tip - reference), 5)})
                if np.all(np.isfinite(tip)):
                    self._trail.append([float(v) for v in tip])
            start = end
        del self._trail[:-600]  # the last minute at 10 Hz: a cycle takes less

    def _cycle_plan(self, now: float, plan: Any, base: BasePose) -> None:
        if plan is None or plan is self._plan:
            return
        self._flush_rows(now)  # the last cycle's trail, whole
        self._plan = plan
        self._trail = []
        phases = getattr(plan, "phases", ()) or ()
        names = ("approach", "cut", "lift", "convey", "dump")
        lines = []
        for name, trajectory in zip(names, phases):
            times = np.linspace(float(trajectory.t[0]), float(trajectory.t[-1]), self.settings.plan_samples_per_phase)
            tips = self.machine.kinematics.tip_position(trajectory.sample(times), base)
            lines.append(topics.line(tips, topics.PHASE_COLOURS[name], thickness=0.06))
        kind = getattr(getattr(plan, "kind", None), "value", None)
        metadata = {"outcome": str(getattr(getattr(plan, "outcome", None), "name", "")),
                    "kind": str(kind or ""), "message": str(getattr(plan, "message", ""))[:200],
                    "expected_volume_m3": f"{float(getattr(plan, 'expected_volume', 0.0)):.3f}"}
        self._write("/plan/tip_path", now, topics.scene([topics.entity(now, "plan", lines=lines, metadata=metadata)]))

    def _target(self, grid: GridSpec) -> np.ndarray:
        target = self._target_on.get(grid)
        if target is None:
            target = self._target_on[grid] = rasterize(self.mission.spec.target, grid)
        return target

    def _map(self, now: float, estimate: Any) -> None:
        if not isinstance(estimate, HeightMap) or estimate is self._last_map:
            return
        self._last_map = estimate
        self._next_map = now + self._map_period
        self._write("/map/elevation", now, topics.grid_message(now, estimate.grid, estimate.heights, "elevation"))
        error = estimate.heights - self._target(estimate.grid)
        self._write("/map/error", now, topics.grid_message(now, estimate.grid, error, "error"))

    def _points(self, now: float, scans: Any) -> None:
        if not scans:
            return  # none arrived this tick: try the next one
        self._next_points = now + self._points_period
        share = max(self.settings.max_points // len(scans), 1)
        parts = []
        for scan in scans:
            points = np.asarray(scan.points, dtype=float)
            if len(points) > share:
                points = points[:: int(np.ceil(len(points) / share))]
            if len(points):
                parts.append(scan.pose.apply(points))
        if parts:
            self._write("/lidar/points", now, topics.points_message(now, np.concatenate(parts)))

    def _site(self, now: float, base: BasePose) -> None:
        log = self.context.log
        key = (log.base_index, len(log.arrivals))
        if key == self._site_key:
            return
        self._site_key = key
        spec, machine = self.mission.spec, self.machine.spec
        ground = spec.site.ground
        roi = self.mission.roi_polygon()
        roi_z = heights(ground, roi[:, 0], roi[:, 1])
        area = self.mission.dump_area()
        dump_z = heights(ground, area.outline[:, 0], area.outline[:, 1])
        grey, orange, white = topics.color(0.6, 0.6, 0.6, 0.5), topics.color(1.0, 0.55, 0.0, 0.7), topics.color(1, 1, 1)
        entities = [
            topics.entity(now, "roi", lines=[topics.line(np.column_stack([roi, roi_z]), topics.color(0.1, 0.9, 0.9),
                                                         loop=True, thickness=0.08)]),
            topics.entity(now, "dump_site", lines=[topics.line(np.column_stack([area.outline, dump_z]),
                                                               topics.color(0.7, 0.3, 0.8), loop=True, thickness=0.08)]),
        ]
        u = machine.undercarriage
        for i, pose in enumerate(self.mission.base_poses()):
            current = i == log.base_index
            cube = {"pose": topics.pose(pose.x, pose.y, pose.z + u.height / 2, pose.yaw),
                    "size": {"x": u.length, "y": u.width, "z": u.height}, "color": orange if current else grey}
            label = topics.text(f"base {i + 1}" + (" (working)" if current else ""), pose.x, pose.y,
                                pose.z + u.height + 0.5, white)
            entities.append(topics.entity(now, f"base_{i + 1}", cubes=[cube], texts=[label]))
        machine_cube = {"pose": topics.pose(base.x, base.y, base.z + u.height / 2, base.yaw),
                        "size": {"x": u.length, "y": u.width, "z": u.height}, "color": topics.color(0.95, 0.8, 0.1, 0.9)}
        entities.append(topics.entity(now, "machine", cubes=[machine_cube]))
        self._write("/site", now, topics.scene(entities))

    def _records(self, now: float) -> None:
        log = self.context.log
        while self._cycles < len(log.cycles) and log.cycles[self._cycles].status != "running":
            record = asdict(log.cycles[self._cycles])
            self._cycles += 1
            self._write("/cycles", now, topics.plain({"timestamp": topics.stamp(now), **record}))
        while self._inspections < len(log.inspections) and log.inspections[self._inspections].status != "running":
            r = log.inspections[self._inspections]
            self._inspections += 1
            record = {f.name: getattr(r, f.name) for f in fields(r) if f.name not in ("reconstruction", "roi")}
            self._write("/inspections", now, topics.plain({"timestamp": topics.stamp(now), **record}))
        self._write_faults(now)

    def _write_faults(self, now: float) -> None:
        faults = self.backend.faults()
        for fault in faults[self._faults:]:
            self._write("/faults", now, topics.plain({
                "timestamp": topics.stamp(now), "code": fault.code, "source": fault.source, "message": fault.message,
                "time": fault.time, "severity": fault.severity.name}))
        self._faults = len(faults)

    def _keep_to_budget(self, now: float) -> None:
        """Every 30 s of machine time: if the file grows faster than the budget, halve the map and point rates."""
        self._next_budget = now + 30.0
        assert self._start is not None and self._file is not None
        minutes = (now - self._start) / 60.0
        if minutes < 0.5:
            return
        rate = self._file.tell() / 1e6 / minutes
        if rate > self.settings.max_mb_per_minute:
            self._map_period *= 2.0
            self._points_period *= 2.0

    # ------------------------------------------------------------------ closing

    def close(self, outcome: dict[str, Any] | None = None, now: float | None = None) -> LogStats:
        """Write the faults raised at the stop and the run's outcome, then the summary; idempotent."""
        if self._closed:
            return self.stats
        self._closed = True
        start = time.perf_counter()
        try:
            if self.stats.error is None:
                if now is not None:
                    self._flush_rows(now)
                    self._write_faults(now)
                    self._records(now)
                if outcome is not None:
                    self._writer.add_metadata("outcome", {k: str(v) for k, v in outcome.items()})
            self._writer.finish()
        except Exception as exc:  # noqa: BLE001 - a log that cannot be finished is still readable up to its last chunk
            self.stats.error = self.stats.error or f"{type(exc).__name__}: {exc}"
        finally:
            assert self._file is not None
            self._file.close()
            self.stats.bytes = self.path.stat().st_size
            self.stats.wall_s += time.perf_counter() - start
        return self.stats


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class LoggedMessage:
    topic: str
    time: float  # machine time [s]
    data: dict[str, Any]


@dataclass
class LogContents:
    """What :func:`read_log` found: messages by topic, the file's metadata, and whether it was complete."""

    messages: dict[str, list[LoggedMessage]]
    metadata: dict[str, dict[str, str]]
    complete: bool  # False: the file ends early (a kill); everything up to its last whole chunk is here
    topics: list[str]


def _decompression_errors() -> tuple[type[BaseException], ...]:
    """What a zstd chunk cut in the middle raises when it is decompressed."""
    try:
        import zstandard  # noqa: PLC0415
    except ImportError:
        return ()
    return (zstandard.ZstdError,)


def read_messages(path: str | Path, topics_wanted: Iterable[str] | None = None,
                  metadata: dict[str, dict[str, str]] | None = None) -> Iterator[LoggedMessage]:
    """The messages of a run log in file order (JSON decoded), also from a file cut short.

    Reads the file from the start (never its summary, which a cut file has not), so a
    truncated log yields every message of its whole chunks and then stops. Metadata
    records go into ``metadata`` when given; ``metadata["_file"]["complete"]`` says
    whether the footer was reached.
    """
    from mcap.exceptions import McapError  # noqa: PLC0415
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader

    wanted = None if topics_wanted is None else set(topics_wanted)
    cut = (McapError, EOFError, ValueError, OSError, KeyError, struct.error, *_decompression_errors())
    channels: dict[int, str] = {}
    complete = False
    with open(path, "rb") as stream:
        reader = StreamReader(stream, skip_magic=False)
        try:
            for record in reader.records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels.get(record.channel_id)
                    if topic is not None and (wanted is None or topic in wanted):
                        yield LoggedMessage(topic, record.log_time / 1e9, json.loads(record.data))
                elif isinstance(record, Metadata) and metadata is not None:
                    metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    complete = True
        except cut:
            complete = False  # the file ends inside a record: everything before it has been read
        finally:
            if metadata is not None:
                metadata["_file"] = {"complete": str(complete).lower()}


def read_log(path: str | Path, topics_wanted: Iterable[str] | None = None) -> LogContents:
    """Every message of a run log (or of the topics named), by topic."""
    metadata: dict[str, dict[str, str]] = {}
    by_topic: dict[str, list[LoggedMessage]] = {}
    for message in read_messages(path, topics_wanted, metadata):
        by_topic.setdefault(message.topic, []).append(message)
    file_info = metadata.pop("_file", {})
    return LogContents(by_topic, metadata, file_info.get("complete") == "true", sorted(by_topic))
