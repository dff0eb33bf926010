"""Runs: one as ``earthcut run`` in a subprocess under a wall-clock limit; many through an engine (Ray).

:func:`execute` is one run, whatever engine calls it: the run's folder emptied but for its
``mission.yaml``, ``earthcut run`` started in a new process group (one BLAS thread, output to
``run.log``), killed with its whole group past the wall-clock limit (SIGTERM — the run then
writes its report — and SIGKILL after :data:`KILL_GRACE_S`), and the outcome written to
``sweep.json``: the report's status, or ``timeout``, ``crashed`` (no report: the process died or
exited without one), with the reason. It never raises for the run's sake. On Linux the process
is also told to stop when its parent dies (``PR_SET_PDEATHSIG``), so a killed sweep or a lost Ray
worker leaves no orphaned simulation behind.

:class:`RayEngine` runs each as one Ray task in a fresh worker process (``max_calls=1``);
:class:`InProcessEngine` runs them one after another in this process (tests, no Ray).
:func:`drive` feeds an engine, at most its capacity at a time; a task that Ray itself loses
(a worker or node that died) is recorded as ``lost``.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .expand import MISSION_FILE

RECORD_FILE = "sweep.json"
LOG_FILE = "run.log"
REPORT_FILE = "report.json"
#: seconds between SIGTERM and SIGKILL for a run past its wall-clock limit (time to write its report)
KILL_GRACE_S = 15.0
#: outcomes of the sweep's own: the run did not end by itself (``--resume`` runs these again)
UNFINISHED = ("timeout", "crashed", "lost")
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
RUN_ENV = {**ONE_THREAD, "PYTHONUNBUFFERED": "1"}  # run.log is current when a run is killed

# Sets PR_SET_PDEATHSIG, then becomes the run (exec): the run gets SIGTERM when the process that
# started it dies; argv: [parent pid, command...]
_GUARD = """import ctypes, os, signal, sys
try:
    ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))
except (OSError, AttributeError):
    pass
if os.getppid() != int(sys.argv[1]):
    sys.exit(128 + int(signal.SIGTERM))
os.execv(sys.argv[2], sys.argv[2:])
"""


@dataclass(frozen=True)
class Job:
    """What a run needs to happen anywhere: its folder (holding ``mission.yaml``) and settings."""

    run_id: str
    folder: str
    seed: int = 0
    wall_limit_s: float = 3600.0
    run_log: bool = True
    info: dict[str, Any] = field(default_factory=dict)  # copied into sweep.json (mission, axes)
    command: tuple[str, ...] | None = None  # instead of earthcut run (tests)


def earthcut_command(job: Job) -> list[str]:
    folder = Path(job.folder)
    command = [sys.executable, "-m", "earthcut.executive.cli", "run", str(folder / MISSION_FILE),
               "--out", str(folder), "--seed", str(job.seed)]
    return command + ([] if job.run_log else ["--no-log"])


def read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Atomically (a reader never sees half a file)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def finished(folder: Path) -> bool:
    """Whether a run folder holds a run that ended by itself: a complete ``report.json``, not one
    written because the run was stopped by a signal, nor one the sweep recorded as a timeout."""
    report = read_json(Path(folder) / REPORT_FILE)
    if report is None or not isinstance(report.get("status"), str):
        return False
    if str(report.get("reason", "")).startswith("stopped by SIG"):
        return False
    record = read_json(Path(folder) / RECORD_FILE)
    return not (record is not None and record.get("status") in UNFINISHED)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _empty(folder: Path) -> None:
    """What an earlier attempt left in a run's folder, gone (its mission stays)."""
    for child in folder.iterdir():
        if child.name == MISSION_FILE:
            continue
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child, ignore_errors=True)
        else:
            child.unlink(missing_ok=True)


def _guarded(command: list[str]) -> list[str]:
    if not sys.platform.startswith("linux"):
        return command
    return [sys.executable, "-I", "-S", "-c", _GUARD, str(os.getpid()), *command]


def _kill_group(pgid: int, signum: int) -> None:
    try:
        os.killpg(pgid, signum)
    except (ProcessLookupError, PermissionError):
        pass


def _last_line(log: Path) -> str:
    try:
        with open(log, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(f.tell() - 4000, 0))
            lines = [line.strip() for line in f.read().decode("utf-8", "replace").splitlines() if line.strip()]
    except OSError:
        return ""
    return lines[-1][:300] if lines else ""


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def execute(job: Job) -> dict[str, Any]:
    """Run one job to its end or its wall-clock limit; its record (also written to ``sweep.json``)."""
    folder = Path(job.folder)
    folder.mkdir(parents=True, exist_ok=True)
    _empty(folder)
    started, start = _now(), time.perf_counter()
    command = list(job.command) if job.command else earthcut_command(job)
    timed_out = hard = False
    with open(folder / LOG_FILE, "wb") as log:
        try:
            process = subprocess.Popen(_guarded(command), stdin=subprocess.DEVNULL, stdout=log,
                                       stderr=subprocess.STDOUT, cwd=folder, env={**os.environ, **RUN_ENV},
                                       start_new_session=True)
        except OSError as exc:
            return _record(job, folder, started, start, "crashed", f"could not start the run: {exc}", None)
        try:
            rc = process.wait(timeout=job.wall_limit_s)
        except subprocess.TimeoutExpired:
            timed_out = True
            _kill_group(process.pid, signal.SIGTERM)
            try:
                rc = process.wait(timeout=KILL_GRACE_S)
            except subprocess.TimeoutExpired:
                hard = True
                _kill_group(process.pid, signal.SIGKILL)
                rc = process.wait()
        finally:  # whatever the run started (an emulator, ...) goes with it; and on an exception here, the run
            _kill_group(process.pid, signal.SIGKILL)
            if process.poll() is None:
                process.wait()
    report = read_json(folder / REPORT_FILE)
    if timed_out:
        how = "SIGTERM, then SIGKILL" if hard else "SIGTERM"
        status = "timeout"
        reason = f"still running after the wall-clock limit of {job.wall_limit_s:g} s: killed ({how})"
    elif report is not None and isinstance(report.get("status"), str):
        status, reason = report["status"], str(report.get("reason", ""))
    else:
        why = f"killed by {_signal_name(-rc)}" if rc < 0 else f"exit status {rc}"
        tail = _last_line(folder / LOG_FILE)
        status, reason = "crashed", f"{why} without a report" + (f"; last output: {tail}" if tail else "")
    return _record(job, folder, started, start, status, reason, rc)


def _record(job: Job, folder: Path, started: str, start: float, status: str, reason: str,
            rc: int | None) -> dict[str, Any]:
    record = {"run_id": job.run_id, "status": status, "reason": reason, "exit_status": rc,
              "wall_s": round(time.perf_counter() - start, 3), "wall_limit_s": job.wall_limit_s, "seed": job.seed,
              "host": socket.gethostname(), "started_at": started, "finished_at": _now(), **job.info}
    write_json(folder / RECORD_FILE, record)
    return record


def lost(job: Job, exc: BaseException) -> dict[str, Any]:
    """The record of a run whose task the engine lost (written by the driver)."""
    first = (str(exc).strip().splitlines() or [""])[0][:300]
    record = {"run_id": job.run_id, "status": "lost", "reason": f"the task failed: {type(exc).__name__}: {first}",
              "exit_status": None, "wall_s": None, "wall_limit_s": job.wall_limit_s, "seed": job.seed,
              "host": None, "started_at": None, "finished_at": _now(), **job.info}
    try:
        Path(job.folder).mkdir(parents=True, exist_ok=True)
        write_json(Path(job.folder) / RECORD_FILE, record)
    except OSError:
        pass
    return record


# ----------------------------------------------------------------------------- engines


class InProcessEngine:
    """Runs the jobs one after another in this process (tests; ``execute`` or any function of a job)."""

    capacity = 1

    def __init__(self, function: Callable[[Job], dict[str, Any]] = execute):
        self.function = function
        self.pending: deque[Job] = deque()
        self.submitted: list[Job] = []

    @property
    def in_flight(self) -> int:
        return len(self.pending)

    def running(self) -> int:
        return len(self.pending)

    def submit(self, job: Job) -> None:
        self.pending.append(job)
        self.submitted.append(job)

    def poll(self, timeout: float) -> list[tuple[Job, dict[str, Any]]]:
        if not self.pending:
            return []
        job = self.pending.popleft()
        try:
            return [(job, self.function(job))]
        except Exception as exc:  # noqa: BLE001 - like a task Ray loses
            return [(job, lost(job, exc))]

    def cancel(self) -> None:
        self.pending.clear()

    def close(self) -> None:
        pass


class RayEngine:
    """Each job one Ray task in a fresh worker process; a local Ray (``workers`` CPUs, default all)
    or the cluster at ``address``, with at most ``workers`` runs at a time when given."""

    def __init__(self, address: str | None = None, workers: int | None = None):
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        import ray  # noqa: PLC0415 - the optional extra; command.py says how to install it

        self.ray = ray
        quiet: dict[str, Any] = {"logging_level": logging.ERROR, "log_to_driver": False, "configure_logging": True}
        if address:
            ray.init(address=address, **quiet)
            self.capacity: int | None = workers
        else:
            cpus = workers or os.cpu_count() or 1
            ray.init(address="local", num_cpus=cpus, include_dashboard=False, object_store_memory=100 * 1024**2,
                     **quiet)
            self.capacity = cpus
        self.task = ray.remote(num_cpus=1, max_calls=1, max_retries=2)(execute)
        self.refs: dict[Any, Job] = {}
        self._cpus, self._cpus_at = self.capacity, 0.0

    @property
    def in_flight(self) -> int:
        return len(self.refs)

    def running(self) -> int:
        """Runs in flight, at most as many as the cluster has CPUs."""
        if self.capacity is None and time.monotonic() - self._cpus_at > 10.0:
            self._cpus = int(self.ray.cluster_resources().get("CPU", 1))
            self._cpus_at = time.monotonic()
        return min(len(self.refs), self._cpus or len(self.refs))

    def submit(self, job: Job) -> None:
        self.refs[self.task.remote(job)] = job

    def poll(self, timeout: float) -> list[tuple[Job, dict[str, Any]]]:
        if not self.refs:
            return []
        ready, _ = self.ray.wait(list(self.refs), num_returns=1, timeout=timeout)
        if ready:
            ready, _ = self.ray.wait(list(self.refs), num_returns=len(self.refs), timeout=0)
        done = []
        for ref in ready:
            job = self.refs.pop(ref)
            try:
                done.append((job, self.ray.get(ref)))
            except Exception as exc:  # noqa: BLE001 - a worker or node that died, a task cancelled
                done.append((job, lost(job, exc)))
        return done

    def cancel(self) -> None:
        """Stop every task in flight (their runs get SIGTERM as their workers die)."""
        for ref in list(self.refs):
            try:
                self.ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - already done, or the cluster is gone
                pass
        self.refs.clear()

    def close(self) -> None:
        self.ray.shutdown()


def drive(jobs: Iterable[Job], engine: Any, on_done: Callable[[Job, dict[str, Any]], None],
          on_wait: Callable[[int], None] | None = None, poll_s: float = 0.5) -> None:
    """Every job through ``engine``, at most its capacity in flight; ``on_done`` for each record as it comes,
    ``on_wait(running)`` between polls."""
    queue = deque(jobs)
    while queue or engine.in_flight:
        while queue and (engine.capacity is None or engine.in_flight < engine.capacity):
            engine.submit(queue.popleft())
        if on_wait is not None:
            on_wait(engine.running())
        for job, record in engine.poll(poll_s):
            on_done(job, record)
    if on_wait is not None:
        on_wait(0)


__all__ = ["KILL_GRACE_S", "LOG_FILE", "RECORD_FILE", "REPORT_FILE", "UNFINISHED", "InProcessEngine", "Job",
           "RayEngine", "drive", "earthcut_command", "execute", "finished", "lost", "read_json"]
