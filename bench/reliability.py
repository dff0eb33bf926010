"""What reliability costs a run: checkpoints, the sim's snapshot, the measurement monitor, the stall watch.

Figures (median and p99 over repeats, each beside a reference timed in the same run):

* ``reliability.checkpoint_write_median_ms`` / ``_p99_ms`` — :func:`~earthcut.executive.checkpoint.store.write`
  (pickle with named references, write to a temporary file, fsync, rename) of the quick mission's
  real first checkpoint (the mission run to 40 s of machine time); ``reliability.checkpoint_mb`` its
  size; ``reliability.checkpoint_pickle_median_ms`` the bare ``pickle.dumps`` of the same object
  (what the atomic write adds is the difference); ``reliability.checkpoint_read_median_ms`` reading
  it back (``peek``);
* ``reliability.sim_snapshot_median_ms`` / ``_p99_ms`` and ``reliability.sim_snapshot_mb`` — the
  simulator's whole world as bytes, after a few seconds of digging motion;
  ``reliability.sim_step_median_ms`` one 10 ms control step of the same backend (the snapshot
  costs this many steps: ``reliability.snapshot_in_steps``);
* ``reliability.monitor_check_median_us`` / ``_p99_us`` — the backend's measurement monitor on
  one control step, and ``reliability.monitor_share`` its share of the control step's time;
* ``reliability.stall_watch_median_us`` / ``_p99_us`` — the ``Cut`` phase's stall watch on one
  tick (a 10 Hz tick is 100,000 us).

``--quick``: fewer repeats; the checkpoint still comes from a 40 s run of the quick mission.
"""

from __future__ import annotations

import contextlib
import io
import math
import pickle
import tempfile
import time
from pathlib import Path

import numpy as np

import earthcut.missions
from earthcut.backends.sim import scenarios as sim_scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.behaviours.hard_ground import StallWatch
from earthcut.executive.checkpoint import store
from earthcut.executive.run import run_mission
from earthcut.model import load_machine
from earthcut.model.messages import ActuatorCommand

from . import timed

MISSIONS_DIR = Path(earthcut.missions.__file__).parent
CHECKPOINT_AT_S = 40.0  # machine time: after the quick mission's first dig cycle (31.5 s), before its second ends


def _percentiles(samples: list[float], scale: float = 1.0) -> tuple[float, float]:
    values = np.asarray(samples) * scale
    return float(np.median(values)), float(np.percentile(values, 99))


def checkpoint_figures(repeats: int) -> dict[str, float]:
    """Write, pickle and read the quick mission's own first checkpoint, ``repeats`` times each."""
    with tempfile.TemporaryDirectory() as tmp:
        mission = Path(tmp) / "quick.yaml"
        mission.write_text((MISSIONS_DIR / "quick.yaml").read_text()
                           .replace("max_duration_s: 900", f"max_duration_s: {CHECKPOINT_AT_S:g}"))
        run = Path(tmp) / "run"
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            run_mission(mission, out=run, handle_signals=False, progress_display=False, run_log=False)
        checkpoint = store.peek(run)  # the references load as None: the data is all there
        folder = Path(tmp) / "write"
        folder.mkdir()
        sizes: list[int] = []
        write_median, write_p99, _ = timed(lambda: sizes.append(store.write(folder, checkpoint, {})), repeats)
        pickle_median, _, _ = timed(lambda: pickle.dumps(checkpoint, protocol=pickle.HIGHEST_PROTOCOL), repeats)
        read_median, _, _ = timed(lambda: store.peek(folder), repeats)
    return {
        "reliability.checkpoint_write_median_ms": write_median,
        "reliability.checkpoint_write_p99_ms": write_p99,
        "reliability.checkpoint_pickle_median_ms": pickle_median,
        "reliability.checkpoint_read_median_ms": read_median,
        "reliability.checkpoint_mb": sizes[-1] / 1e6,
        "reliability.checkpoint_machine_time_s": float(checkpoint.machine_time),
    }


def _digging_backend(machine) -> SimBackend:
    """A sim backend after a few seconds of the arm moving down into the bank (sensors on, monitor on)."""
    backend = SimBackend(machine, sim_scenarios.bank_site(), {"camera": {"enabled": False}}, seed=3)
    backend.start()
    for _ in range(30):
        backend.command(ActuatorCommand(backend.now(), np.array([0.0, -0.05, 0.08, 0.05]), hold=0.2))
        backend.advance(0.1)
    return backend


def sim_figures(repeats: int) -> dict[str, float]:
    """Snapshot, control step and monitor of one backend, timed in the same run."""
    machine = load_machine()
    backend = _digging_backend(machine)
    try:
        snapshots: list[bytes] = []
        snap_median, snap_p99, _ = timed(lambda: snapshots.append(backend.snapshot()), repeats)
        monitor = backend.monitor
        checks: list[float] = []
        if monitor is not None:
            check = monitor.check

            def timed_check(*args, **kwargs):
                start = time.perf_counter()
                try:
                    return check(*args, **kwargs)
                finally:
                    checks.append(time.perf_counter() - start)

            monitor.check = timed_check  # type: ignore[method-assign]
        steps: list[float] = []
        for k in range(repeats * 10):
            if k % 10 == 0:
                backend.command(ActuatorCommand(backend.now(), np.array([0.0, 0.02, -0.04, -0.03]), hold=0.2))
            start = time.perf_counter()
            backend.advance(0.01)
            steps.append(time.perf_counter() - start)
    finally:
        backend.close()
    step_median, _ = _percentiles(steps, 1e3)
    figures = {
        "reliability.sim_snapshot_median_ms": snap_median,
        "reliability.sim_snapshot_p99_ms": snap_p99,
        "reliability.sim_snapshot_mb": len(snapshots[-1]) / 1e6,
        "reliability.sim_step_median_ms": step_median,
        "reliability.snapshot_in_steps": snap_median / step_median if step_median > 0 else math.nan,
    }
    if checks:
        check_median, check_p99 = _percentiles(checks, 1e6)
        figures["reliability.monitor_check_median_us"] = check_median
        figures["reliability.monitor_check_p99_us"] = check_p99
        figures["reliability.monitor_share"] = float(np.sum(checks) / np.sum(steps))
    return figures


def stall_watch_figures(ticks: int) -> dict[str, float]:
    """The stall watch on a cut that reaches relief half-way and stalls there (its every tick timed)."""
    machine = load_machine()
    relief = machine.hydraulics.relief_pressure
    watch = StallWatch(relief)
    samples: list[float] = []
    stalls = 0
    for k in range(ticks):
        t = 0.1 * k
        pressures = np.full((4, 2), 50e5)
        if k >= ticks // 2:
            pressures[3, 0] = relief  # the bucket cylinder at relief, the edge still
        tip = np.array([7.0 - (0.02 * k if k < ticks // 2 else 0.01 * ticks), 0.0, 0.3])
        start = time.perf_counter()
        stalls += watch.update(t, pressures, tip, above=0.0) is not None
        samples.append(time.perf_counter() - start)
    median, p99 = _percentiles(samples, 1e6)
    return {"reliability.stall_watch_median_us": median, "reliability.stall_watch_p99_us": p99,
            "reliability.stall_watch_stalled_ticks": float(stalls)}


def run(quick: bool = False) -> dict[str, float]:
    repeats = 5 if quick else 20
    figures = checkpoint_figures(repeats)
    figures.update(sim_figures(repeats))
    figures.update(stall_watch_figures(200 if quick else 2000))
    return figures
