"""``earthcut sweep SWEEP.yaml``: check the sweep, write and validate its runs' missions, run them, write results.

The output folder holds ``runs/RUN_ID/`` (``mission.yaml``, ``report.json``, ``grids.npz``,
the pictures, ``run.mcap``, ``run.log``, ``sweep.json``), ``results.csv`` (rewritten as runs end),
``summary.md`` and the plots. Without ``--resume`` a folder that already holds a run's outcome is
refused, so a sweep never overwrites finished work by accident.
"""

from __future__ import annotations

import importlib.util
import signal
import sys
from collections import Counter
from pathlib import Path
from typing import Any

from ..cli import EXIT_FAILED, EXIT_INVALID, EXIT_NOT_RUNNABLE, EXIT_OK
from .expand import MISSION_FILE, check_base_missions, plan, runs, write_missions
from .results import CSV_FILE, NOT_RUN, SUMMARY_FILE, row_of, write_csv, write_results
from .runner import RECORD_FILE, REPORT_FILE, Job, drive, finished
from .schema import load_sweep

RUNS_DIR = "runs"
EXIT_INTERRUPTED = 128 + 2  # Ctrl-C, like a run's
INSTALL_RAY = ("earthcut sweep runs its missions on Ray, which is not installed here: install earthcut's sweep "
               "extra, pip install 'earthcut[sweep]' (in a source tree: pip install -e '.[sweep]'), or Ray "
               "itself: pip install 'ray>=2.9'")


def default_out(name: str) -> Path:
    """Where a sweep's results go without ``--out``: the same folder each time, so ``--resume`` finds it."""
    return Path("runs") / "sweeps" / name


def _used(runs_dir: Path) -> list[Path]:
    if not runs_dir.is_dir():
        return []
    return [d for d in sorted(runs_dir.iterdir())
            if d.is_dir() and ((d / REPORT_FILE).exists() or (d / RECORD_FILE).exists())]


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _stop_on_sigterm() -> Any:
    """SIGTERM (a batch scheduler's, ``kill``) stops the sweep as Ctrl-C does: runs in flight cancelled,
    results written; the previous handler, to restore (None off the main thread)."""
    try:
        return signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:  # not the main thread
        return None


def sweep_command(path: str | Path, out: str | Path | None = None, *, address: str | None = None,
                  workers: int | None = None, resume: bool = False, live: bool | None = None,
                  engine: Any = None, into: str | Path | None = None) -> int:
    """The command; returns its exit status. ``engine``: instead of Ray (tests: ``InProcessEngine``); ``into``: a
    markdown document that gets the summary as this sweep's block (:mod:`.doc_section`)."""
    if workers is not None and workers < 1:
        print("earthcut sweep: --workers must be at least 1", file=sys.stderr)
        return EXIT_INVALID
    if into is not None and not Path(into).is_file():
        print(f"earthcut sweep: --into {into}: no such document (it must exist; the sweep's block is added at its "
              f"end, or replaces the block there)", file=sys.stderr)
        return EXIT_INVALID
    if engine is None and importlib.util.find_spec("ray") is None:
        print(INSTALL_RAY, file=sys.stderr)
        return EXIT_NOT_RUNNABLE
    sweep = load_sweep(path)  # mistakes: ConfigError, located messages and exit 2 (cli.main)
    out = Path(out) if out is not None else default_out(sweep.name)
    runs_dir = out / RUNS_DIR
    used = _used(runs_dir)
    if used and not resume:
        print(f"earthcut sweep: {out} already holds the outcome of {len(used)} run{'s' if len(used) != 1 else ''} "
              f"(e.g. {used[0]}); --resume finishes that sweep, or give another --out", file=sys.stderr)
        return EXIT_INVALID
    check_base_missions(sweep)
    planned = plan(sweep, runs(sweep))
    done = set()
    if resume:
        for entry in planned:
            folder = runs_dir / entry.run.run_id
            mission = folder / MISSION_FILE
            if finished(folder) and mission.is_file() and mission.read_text(encoding="utf-8") == entry.text:
                done.add(entry.run.run_id)
    write_missions(sweep, planned, runs_dir)

    rows = {entry.run.run_id: row_of(entry.run, runs_dir / entry.run.run_id, out, read=entry.run.run_id in done)
            for entry in planned}
    by_id = {entry.run.run_id: entry.run for entry in planned}
    jobs = [Job(entry.run.run_id, str((runs_dir / entry.run.run_id).resolve()), entry.run.seed,
                entry.run.wall_limit_s, sweep.spec.run_log,
                {"mission": entry.run.label, "axes": dict(entry.run.values)})
            for entry in planned if entry.run.run_id not in done]
    status = _run(sweep, out, jobs, rows, by_id, len(done), address, workers, live, engine)
    if into is not None and status in (EXIT_OK, EXIT_FAILED):  # every run recorded: the block is the whole sweep's
        _write_into(Path(into), sweep, Path(path), out)
    return status


def _write_into(document: Path, sweep: Any, path: Path, out: Path) -> None:
    from .doc_section import block_markdown, write_into  # noqa: PLC0415

    try:
        file = path.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        file = str(path)
    command = f"earthcut sweep {file} --into {document.as_posix()}"
    write_into(document, sweep.name, file, block_markdown((out / SUMMARY_FILE).read_text(encoding="utf-8"), command))
    print(f"sweep {sweep.name}: its summary is in {document}")


def _run(sweep: Any, out: Path, jobs: list[Job], rows: dict[str, Any], by_id: dict[str, Any], skipped: int,
         address: str | None, workers: int | None, live: bool | None, engine: Any) -> int:
    from .display import SweepProgress  # noqa: PLC0415

    csv_path = out / CSV_FILE
    write_csv(sweep, list(rows.values()), csv_path)
    if jobs and engine is None:
        from .runner import RayEngine  # noqa: PLC0415

        try:
            engine = RayEngine(address, workers)
        except Exception as exc:  # noqa: BLE001 - no cluster at the address, Ray failing to start
            print(f"earthcut sweep: Ray did not start{f' (at {address})' if address else ''}: "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr)
            return EXIT_NOT_RUNNABLE
    progress = SweepProgress(sweep.name, len(rows), skipped, live)
    state = {"done": skipped, "failed": sum(r.status not in ("success", NOT_RUN) for r in rows.values())}

    def on_done(job: Job, record: dict[str, Any]) -> None:
        run = by_id[job.run_id]
        rows[job.run_id] = row = row_of(run, Path(job.folder), out)
        state["done"] += 1
        if row.status != "success":
            state["failed"] += 1
            progress.note(f"{job.run_id}: {row.status}: {row.reason}")
        write_csv(sweep, list(rows.values()), csv_path)

    interrupted = False
    previous = _stop_on_sigterm()
    try:
        if jobs:
            drive(jobs, engine, on_done,
                  lambda running: progress.update(state["done"], state["failed"], running))
    except KeyboardInterrupt:
        interrupted = True
        engine.cancel()
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        progress.close()
        if jobs and engine is not None:
            engine.close()
    final = list(rows.values())
    write_results(sweep, final, out)
    counts = ", ".join(f"{n} {status}" for status, n in Counter(r.status for r in final).most_common())
    again = f" ({skipped} already done)" if skipped else ""
    print(f"sweep {sweep.name}: {len(final)} runs{again}: {counts}; results: {csv_path}, {out / SUMMARY_FILE}")
    if interrupted:
        print("earthcut sweep: interrupted; earthcut sweep --resume runs what is left", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK if all(r.status == "success" for r in final) else EXIT_FAILED


__all__ = ["INSTALL_RAY", "RUNS_DIR", "default_out", "sweep_command"]
