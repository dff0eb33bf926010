"""``earthcut replay RUN``: what a run did, read back from its ``run.mcap``.

Without ``--at``: the run (mission, backend, how it ended), the timeline of the tree's
status changes in its top levels (``--depth``; a node's return to INVALID, which is a
reset rather than an outcome, is left out; within a tick children come before their
parent, as report.json's history has them), every dig cycle and inspection, and the
faults. With ``--at T``: the whole tree as it stood after the last tick at or before
machine time ``T`` — each node's status and feedback message — and the machine's state
then. A log cut short by a kill replays up to its last whole chunk, and says so.

A resumed run writes its log in parts (``run.mcap``, then ``run.resume1.mcap``, ...: an MCAP
file cannot be appended to once a kill has cut it). Given the folder, the parts are read
as one log: each part up to where the next one starts (the checkpoint the resume began
from) — what the interrupted run did after its last checkpoint was done again by the
resumed one, so the timeline has each tick once.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from .run_log import FILE_NAME, LoggedMessage, read_messages

#: the topics a summary reads (the map and the points are left undecoded)
SUMMARY_TOPICS = ("/tree", "/cycles", "/inspections", "/faults")
STATUS_MARKS = {"SUCCESS": "+", "FAILURE": "x", "RUNNING": "*", "INVALID": "-"}


class ReplayError(Exception):
    """The run folder or its log cannot be read."""


_RESUMED_PART = re.compile(r"run\.resume(\d+)\.mcap")


def log_path(run: str | Path) -> Path:
    """``run.mcap`` of a run folder (or the file itself)."""
    path = Path(run)
    if path.is_dir():
        path = path / FILE_NAME
    if not path.is_file():
        where = f"{run}: no {FILE_NAME} here" if Path(run).is_dir() else f"{run}: no such run folder or file"
        raise ReplayError(f"{where} (a run writes one unless started with --no-log)")
    _check_magic(path)
    return path


def _check_magic(path: Path) -> None:
    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise ReplayError(f"{path}: not an MCAP file")


def log_parts(run: str | Path) -> list[Path]:
    """A run's log parts in order: ``run.mcap`` and each resume's ``run.resumeN.mcap`` (a file: itself alone)."""
    first = log_path(run)
    if not Path(run).is_dir():
        return [first]
    resumed = sorted((int(m.group(1)), p) for p in first.parent.iterdir()
                     if p.is_file() and (m := _RESUMED_PART.fullmatch(p.name)))
    for _, part in resumed:
        _check_magic(part)
    return [first, *(part for _, part in resumed)]


def _first_tick(path: Path) -> float:
    """Machine time of a log part's first tick (infinite when it has none)."""
    return next((m.time for m in read_messages(path, ("/tree",))), math.inf)


def joined_messages(parts: list[Path], topics: Iterable[str],
                    metadata: dict[str, dict[str, str]] | None = None) -> Iterator[LoggedMessage]:
    """The messages of a log's parts as one log: each part's up to the next part's first tick.

    ``metadata``: the parts' records, a later part's over an earlier one's (the outcome and
    whether the file is complete are the last part's).
    """
    topics = tuple(topics)
    starts = [_first_tick(part) for part in parts[1:]] + [math.inf]
    for part, until in zip(parts, starts):
        found: dict[str, dict[str, str]] = {}
        for message in read_messages(part, topics, found):
            if message.time < until - 1e-9:
                yield message
        if metadata is not None:
            metadata.update(found)


@dataclass
class Transition:
    time: float
    tick: int
    node: str
    old: str
    new: str
    feedback: str


@dataclass
class Summary:
    """What a summary prints, as data (tests read it)."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    ticks: int = 0
    first: float | None = None
    last: float | None = None
    transitions: list[Transition] = field(default_factory=list)
    cycles: list[dict[str, Any]] = field(default_factory=list)
    inspections: list[dict[str, Any]] = field(default_factory=list)
    faults: list[dict[str, Any]] = field(default_factory=list)
    parts: list[str] = field(default_factory=list)  #: the log files read, in order (more than one: resumed)


def depth_of(path: str) -> int:
    return path.count("/") + 1


def tick_order(paths: list[str]) -> list[int]:
    """The order in which a tick settles the nodes (children before their parent, siblings in turn: the
    tree's post-order) as indices into ``paths``, which lists them parents first (the log's order)."""
    ends = list(range(len(paths)))  # the last index of each node's subtree
    stack: list[int] = []
    for i, path in enumerate(paths):
        while stack and not path.startswith(paths[stack[-1]] + "/"):
            stack.pop()
        for ancestor in stack:
            ends[ancestor] = i
        stack.append(i)
    return sorted(range(len(paths)), key=lambda i: (ends[i], -depth_of(paths[i])))


def summarise(run: str | Path, depth: int = 4) -> Summary:
    """Read a run log (all its parts) once and gather the summary's parts."""
    parts = log_parts(run)
    summary = Summary(parts=[part.name for part in parts])
    metadata: dict[str, dict[str, str]] = {}
    last_status: dict[str, str] = {}
    order: list[int] | None = None
    for message in joined_messages(parts, SUMMARY_TOPICS, metadata):
        data = message.data
        if message.topic == "/tree":
            summary.ticks += 1
            summary.first = message.time if summary.first is None else summary.first
            summary.last = message.time
            nodes = data["nodes"]
            if order is None or len(order) != len(nodes):
                order = tick_order([n["path"] for n in nodes])
            for node in (nodes[i] for i in order):  # within a tick, in the order the tick settled them
                path, status = node["path"], node["status"]
                old = last_status.get(path, "INVALID")
                if status != old:
                    last_status[path] = status
                    if status != "INVALID" and depth_of(path) <= depth:
                        summary.transitions.append(Transition(message.time, int(data.get("tick", 0)), path, old,
                                                              status, node.get("feedback", "")))
        elif message.topic == "/cycles":
            summary.cycles.append(data)
        elif message.topic == "/inspections":
            summary.inspections.append(data)
        elif message.topic == "/faults":
            summary.faults.append(data)
    summary.complete = metadata.pop("_file", {}).get("complete") == "true"
    summary.metadata = metadata
    return summary


def _seconds(value: Any) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return "-"
    return f"{v:.1f}" if math.isfinite(v) else "-"


def print_summary(summary: Summary, out: TextIO, path: Path, depth: int) -> None:
    run = summary.metadata.get("run", {})
    outcome = summary.metadata.get("outcome")
    head = (f"{path}: mission {run.get('mission', '?')!r} on {run.get('backend', '?')}, seed {run.get('seed', '?')}, "
            f"started {run.get('started_at', '?')}")
    print(head, file=out)
    if len(summary.parts) > 1:
        print(f"resumed {len(summary.parts) - 1}x: the log is in {len(summary.parts)} parts "
              f"({', '.join(summary.parts)}), read as one", file=out)
    span = (f"{summary.ticks} ticks logged, machine time {_seconds(summary.first)}-{_seconds(summary.last)} s"
            if summary.ticks else "no tick logged")
    if outcome:
        stopped = f" at {outcome['stopped_at']}" if outcome.get("stopped_at") and outcome.get("status") != "success" else ""
        print(f"ended: {outcome.get('status')}: {outcome.get('reason')}{stopped} ({span}, "
              f"{_seconds(outcome.get('wall_s'))} s wall)", file=out)
    else:
        state = "complete" if summary.complete else "cut short (the run was killed or crashed)"
        print(f"ended: unknown, the log is {state}; read up to its last whole chunk ({span})", file=out)

    print(f"\ntimeline (status changes of the tree's top {depth} levels; --depth N for more):", file=out)
    if not summary.transitions:
        print("  (none)", file=out)
    width = max((len(t.node) for t in summary.transitions), default=0)
    for t in summary.transitions:
        feedback = f"  {t.feedback[:100]}" if t.feedback and t.new != "RUNNING" else ""
        print(f"  {t.time:8.1f} s  {t.node:<{width}}  {t.old:>7} -> {t.new:<7}{feedback}", file=out)

    completed = sum(c.get("status") == "success" for c in summary.cycles)
    print(f"\ndig cycles: {len(summary.cycles)} ended, {completed} completed", file=out)
    for c in summary.cycles:
        kind = c.get("planned_kind") or c.get("kind") or "?"
        phases = ", ".join(f"{p['phase']} {p['status']}" for p in c.get("phases", []) if p.get("status") != "success")
        volume = c.get("expected_volume") or 0.0
        print(f"  {c.get('index', '?'):>3}  base {int(c.get('base_index', 0)) + 1}  {kind:<14}  "
              f"{_seconds(c.get('start'))}-{_seconds(c.get('end'))} s  {c.get('status', '?'):<8}  "
              f"{volume:.2f} m^3 planned{'  (' + phases + ')' if phases else ''}"
              f"{'  ' + c['message'][:80] if c.get('status') != 'success' and c.get('message') else ''}", file=out)
    if summary.inspections:
        print(f"\ninspections: {len(summary.inspections)}", file=out)
        for r in summary.inspections:
            stats = r.get("stats") or {}
            found = (f"mean |error| {stats['mean_abs'] * 100:.1f} cm, coverage {stats.get('coverage', 0):.0%}"
                     if isinstance(stats.get("mean_abs"), (int, float)) else (r.get("reason") or ""))
            verdict = {True: "passed", False: "not passed"}.get(r.get("passed"), "")
            print(f"  {r.get('index', '?'):>3}  base {int(r.get('base_index', 0)) + 1}  "
                  f"{_seconds(r.get('start'))}-{_seconds(r.get('end'))} s  {r.get('status', '?'):<8} {verdict}  {found}",
                  file=out)
    print(f"\nfaults: {len(summary.faults) or 'none'}", file=out)
    for f in summary.faults:
        print(f"  {_seconds(f.get('time')):>8} s  {f.get('severity')}  {f.get('code')} from {f.get('source')}: "
              f"{f.get('message')}", file=out)


# ----------------------------------------------------------------------------- --at


@dataclass
class Snapshot:
    tree: LoggedMessage | None
    state: LoggedMessage | None


def snapshot(run: str | Path, at: float) -> Snapshot:
    """The last /tree and /machine/state messages at or before machine time ``at`` (over all the log's parts)."""
    tree = state = None
    for message in joined_messages(log_parts(run), ("/tree", "/machine/state")):
        if message.time > at + 1e-9:
            if message.topic == "/tree":
                break  # /tree is in time order: nothing later can be at or before ``at``
            continue
        if message.topic == "/tree":
            tree = message
        else:
            state = message
    return Snapshot(tree, state)


def print_snapshot(snap: Snapshot, at: float, out: TextIO, depth: int | None) -> None:
    if snap.tree is None:
        print(f"no tick at or before {at:g} s in this log", file=out)
        return
    data = snap.tree.data
    print(f"tree after tick {data.get('tick')} at {snap.tree.time:.1f} s machine time "
          f"(root {data.get('status')}; {STATUS_MARKS['SUCCESS']} success, {STATUS_MARKS['FAILURE']} failure, "
          f"{STATUS_MARKS['RUNNING']} running, {STATUS_MARKS['INVALID']} not ticked):", file=out)
    rows = [(n, depth_of(n["path"])) for n in data["nodes"] if depth is None or depth_of(n["path"]) <= depth]
    width = max((2 * (d - 1) + len(n["name"]) for n, d in rows), default=0)
    for node, d in rows:
        label = "  " * (d - 1) + node["name"]
        feedback = node.get("feedback") or ""
        print(f"  {STATUS_MARKS.get(node['status'], '?')} {label:<{width}}  {node['status']:<7}  {feedback[:120]}",
              file=out)
    if snap.state is not None:
        state = snap.state.data.get("estimate") or snap.state.data["measured"]
        base = state["base"]
        q = ", ".join(f"{v:.3f}" if isinstance(v, (int, float)) else "-" for v in state["q"])
        print(f"machine at {snap.state.time:.1f} s: q = [{q}] (swing rad, boom/stick/bucket cylinders m), base "
              f"x {base['x']:.2f} y {base['y']:.2f} yaw {math.degrees(base['yaw']):.1f} deg"
              f"{', driving' if state.get('moving_base') else ''}", file=out)


def replay(run: str | Path, out: TextIO, at: float | None = None, depth: int | None = None) -> None:
    """Print a run log's summary, or (``at``) the tree at a machine time."""
    path = log_path(run)
    if at is None:
        levels = depth or 4
        print_summary(summarise(run, levels), out, path, levels)
    else:
        print_snapshot(snapshot(run, at), at, out, depth)
