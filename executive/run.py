"""``earthcut run``: a mission from file to report.

Loads and checks the mission, builds its tree, and says plainly what is missing
before anything moves: leaves that are not built yet, plugins or a backend that
cannot be had. Missing parts refuse the run (exit 3, with a report saying why); with
``allow_unbuilt`` the run goes ahead and the report records where it stopped.
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
import pydantic

from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.model.messages import FaultSeverity

from .checkpoint import FILE_NAME as CHECKPOINT_FILE, Checkpoint, CheckpointError
from .checkpoint.resume import restore_run, restore_tree
from .checkpoint.store import file_digest, peek, read
from .checkpoint.writer import Checkpointer, RunIdentity, shared_objects
from .cli import EXIT_FAILED, EXIT_INVALID, EXIT_NOT_RUNNABLE, EXIT_OK, default_out_dir, print_messages
from .checkpoint.tree_state import busy_leaves
from .mission import LoadedMission, Selection, load_mission
from .operator_station import FILE_NAME as OPERATOR_FILE, HOST, SOURCE as OPERATOR_SOURCE, LinkSettings, OperatorStation
from .mission.runtime import seed_blackboard, site_setup
from .inspection_report import InspectionScorer
from .dump_report import DumpRecorder
from .mission_report import TruthRecorder, mission_results
from .progress import Progress
from .registry import LoadFailed, RegistryError, default_registry
from .report import RunReport
from .run_log import FILE_NAME as RUN_LOG_FILE, RunLog
from .runner import RunOutcome, RunSettings, run_tree
from .tree import BuiltTree, build_tree
from .tree.declared import plugin_users
from .tree.render import default_style, text_tree


def _backend_selection(mission: LoadedMission, backend_name: str | None) -> tuple[Selection | None, str | None]:
    """The backend to run on (the mission's, or ``backend_name`` with its default config) or why there is none."""
    if backend_name is None or backend_name == mission.backend.name:
        selection = mission.backend
        if selection.cls is None:
            return None, f"backend {selection.name!r} is installed but failed to load: {selection.load_error}"
        return selection, None
    try:
        cls = default_registry().load("backends", backend_name)
    except RegistryError as exc:
        return None, str(exc)
    try:
        config = cls.Config()
    except (AttributeError, pydantic.ValidationError) as exc:  # no Config model, or one with required fields
        detail = exc.errors()[0]["msg"] if isinstance(exc, pydantic.ValidationError) else "it has no Config model"
        return None, (f"backend {backend_name!r} cannot run on its default config ({detail}); name it with its "
                      f"settings in the mission's backend: section instead")
    return Selection("backends", backend_name, config, cls), None


def build_mission_tree(mission: LoadedMission, context: MissionContext) -> BuiltTree:
    """The mission's tree for a run: an XML file (``tree: {file:}``) built by py_trees' own XML parser with earthcut's
    node registry (:mod:`.tree.xml_pytrees`; ``load_mission`` has checked it, every mistake located), a YAML or the
    default tree by the builder (:func:`.tree.build_tree`). Either is the same tree node by node."""
    if mission.tree_file is not None:
        from .tree.xml_pytrees import build_xml_tree  # noqa: PLC0415

        return build_xml_tree(mission.tree_file, context, validate=False)
    return build_tree(mission.tree, context)


def _plugins_needed(mission: LoadedMission, built: BuiltTree, allow_unbuilt: bool) -> tuple[dict[str, Selection], list[str]]:
    """Plugin selections the runnable leaves call, and what is missing among them."""
    leaves = ((type(leaf), leaf.name) for leaf in built.leaves if type(leaf).built() or not allow_unbuilt)
    chosen, missing = {}, []
    for family, users in sorted(plugin_users(leaves).items()):
        selection = mission.plugins.get(family)
        if selection is None:
            missing.append(f"no {family} plugin is chosen in the mission (needed by {', '.join(users)})")
        elif selection.cls is None:
            missing.append(str(LoadFailed(family, selection.name, selection.load_error or "unknown")))
        else:
            chosen[family] = selection
    return chosen, missing


def _report(mission: LoadedMission, status: str, reason: str, backend: str | None, seed: int,
            built: BuiltTree, missing: list[str]) -> RunReport:
    return RunReport(
        mission=mission.name, mission_file=str(mission.path), status=status, reason=reason, backend=backend,
        seed=seed, tick_rate_hz=mission.spec.executive.tick_rate_hz,
        unbuilt=[{"leaf": u.kind, "name": u.name, "issue": u.issue, "where": u.where} for u in built.unbuilt],
        missing=missing)


def _fill(report: RunReport, outcome: RunOutcome) -> None:
    report.status, report.reason = outcome.status, outcome.reason
    report.ticks = outcome.ticks
    report.duration = {"machine_s": outcome.machine_s, "wall_s": outcome.wall_s}
    report.machine_time_s, report.wall_time_s = outcome.machine_s, outcome.wall_s
    ticks = np.asarray(outcome.tick_wall_ms)
    report.timing = {
        "real_time_factor": outcome.machine_s / outcome.wall_s if outcome.wall_s > 0 else None,
        "tick_ms_median": float(np.median(ticks)) if ticks.size else None,
        "tick_ms_p99": float(np.percentile(ticks, 99)) if ticks.size else None,
        "tick_ms_max": float(ticks.max()) if ticks.size else None,
    }
    report.stopped_at = outcome.stopped_at
    report.stopped_running = outcome.stopped_running
    report.behaviours = outcome.behaviours
    report.history = outcome.history
    report.history_truncated = outcome.history_truncated
    report.faults = [{"code": f.code, "source": f.source, "message": f.message, "time": f.time,
                      "severity": f.severity.name} for f in outcome.faults]
    report.error = outcome.error


def _operator_station(mission: LoadedMission, out: Path, built: BuiltTree) -> OperatorStation | None | bool:
    """The mission's operator station listening (None without one), or False (with why on stderr) if it cannot."""
    settings = mission.spec.executive.operator_station
    if settings is None:
        return None
    try:
        station = OperatorStation(LinkSettings(settings.port, settings.heartbeat, settings.heartbeat_timeout_s,
                                               settings.connect_timeout_s), out,
                                  quiet=lambda: not busy_leaves(built.root))
    except OSError as exc:
        print(f"cannot run: the operator station cannot listen on {HOST}:{settings.port} ({exc})", file=sys.stderr)
        return False
    waiting = (f"; the machine moves once its heartbeat comes (within {settings.connect_timeout_s:g} s)"
               if settings.heartbeat else "")
    print(f"operator station: listening on {HOST}:{station.port} ({out / OPERATOR_FILE}){waiting}", file=sys.stderr)
    return station


def _neutral_after(report: RunReport, outcome: RunOutcome, backend: Any) -> None:
    """Each stopping fault's ``neutral_after_ms``: machine time from it to valves neutral.

    A backend that knows when its valves were confirmed neutral says so per fault of its
    own (``neutral_after_ms()``); for a fault the leaves detected, the runner stopped the
    backend right after the tick it came in, so its time to neutral is the time to that stop.
    """
    known: dict[int, float | None] = {}
    neutral_after_ms = getattr(backend, "neutral_after_ms", None)
    if callable(neutral_after_ms):
        try:
            known = {id(f): ms for f, ms in zip(backend.faults(), neutral_after_ms())}
        except Exception:  # noqa: BLE001 - a backend that cannot say leaves the figure out
            known = {}
    stopped_at = _now(backend)
    estops = [(f, known[id(f)]) for f in outcome.faults if f.source == "estop" and known.get(id(f)) is not None]
    for entry, fault in zip(report.faults, outcome.faults):
        if id(fault) in known:
            entry["neutral_after_ms"] = known[id(fault)]
        elif fault.source == OPERATOR_SOURCE and fault.severity >= FaultSeverity.STOP:
            # the runner e-stopped the backend on it: to the e-stop, then the backend's own time to neutral
            after = next(((e.time - fault.time) * 1e3 + ms for e, ms in estops if e.time >= fault.time - 1e-9), None)
            if after is None and stopped_at is not None:
                after = max(stopped_at - fault.time, 0.0) * 1e3
            entry["neutral_after_ms"] = after
        elif fault.severity >= FaultSeverity.STOP and stopped_at is not None and np.isfinite(fault.time):
            entry["neutral_after_ms"] = max(stopped_at - fault.time, 0.0) * 1e3


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _map_within(mapper: Any, mission: LoadedMission) -> float | None:
    """Share of the ROI within the final tolerance on the map (for the progress display)."""
    if mapper is None:
        return None
    stats = mapper.error_against(mission.spec.target, mission.roi_polygon(), mission.spec.tolerances.final)
    return None if stats.cells == 0 else stats.fraction_within


def _results(report: RunReport, mission: LoadedMission, backend: Any, mapper: Any, context: MissionContext,
             truth: TruthRecorder, out: Path) -> None:
    """The mission's results into the report; a failure here is reported, never lost with the rest."""
    try:
        source = py_trees.blackboard.Blackboard.storage.get(keys.CALIBRATION_SOURCE)
        results = mission_results(mission, backend, mapper.estimate() if mapper is not None else None,
                                  context.log, truth, out, source)
    except Exception as exc:  # noqa: BLE001 - the report of what happened must still be written
        report.error = (report.error or "") + f"\nreport results failed: {traceback.format_exc()}"
        print(f"warning: the mission's results could not be computed ({type(exc).__name__}: {exc})",
              file=sys.stderr)
        return
    for name, value in results.items():
        setattr(report, name, value)


def _open_log(out: Path, name: str, mission: LoadedMission, built: BuiltTree, backend: Any, context: MissionContext,
              metadata: dict[str, Any]) -> RunLog | None:
    """The run log, or None (with a warning) if its file cannot be written: the run goes on without it."""
    try:
        return RunLog(out / name, mission, built.root, backend, context, metadata=metadata)
    except OSError as exc:
        print(f"warning: no run log ({exc}); the run goes on without it", file=sys.stderr)
        return None


def _say(text: str) -> None:
    """Write to stdout; a reader that went away (``earthcut run ... | head -1``) loses the text, nothing else."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)  # so the interpreter's flush at exit does not fail again
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


#: what a folder holding a run has; a new run is not written over these without --force
RUN_FILES = ("report.json", CHECKPOINT_FILE, RUN_LOG_FILE)


def _claim_out(out: Path | None, mission_name: str, force: bool) -> Path | None:
    """The run folder, created now: a new one under ``runs/`` (never one another run took), or ``out``.

    An ``out`` that already holds a run is refused (None, with the reason on stderr) unless ``force``,
    which removes that run's report and checkpoint first, so neither is mistaken for this run's.
    """
    if out is None:
        base = default_out_dir(mission_name)
        for n in range(1, 1000):
            candidate = base if n == 1 else base.with_name(f"{base.name}-{n}")
            try:
                candidate.mkdir(parents=True)
            except FileExistsError:
                continue  # another run started in the same second
            return candidate
        raise RuntimeError(f"no free run folder beside {base}")
    held = [name for name in RUN_FILES if (out / name).exists()]
    if held and not force:
        print(f"earthcut run: {out} already holds a run ({', '.join(held)}); --force replaces it, "
              f"earthcut run --resume {out} continues it, or give another --out", file=sys.stderr)
        return None
    for name in held:
        if name != RUN_LOG_FILE:
            (out / name).unlink()
    out.mkdir(parents=True, exist_ok=True)
    return out


def resume_run(folder: Path, *, mission_path: str | Path | None = None, handle_signals: bool = True,
               progress_display: bool | None = None) -> int:
    """``earthcut run --resume DIR``: continue the run in ``folder`` from its last checkpoint.

    The mission, seed and options are the checkpoint's; the mission file must be unchanged
    (and the same file as ``mission_path`` when one is given).
    """
    report = folder / "report.json"
    if report.is_file():
        try:
            ended = json.loads(report.read_text(encoding="utf-8")).get("status")
        except (OSError, ValueError):
            ended = None
        if ended in ("success", "failure", "not_run"):
            print(f"cannot resume: the run in {folder} ended ({ended}); nothing is left to do", file=sys.stderr)
            return EXIT_INVALID
    try:
        checkpoint = peek(folder)
    except CheckpointError as exc:
        print(f"cannot resume: {exc}", file=sys.stderr)
        return EXIT_INVALID
    path = Path(checkpoint.mission_file)
    if mission_path is not None and Path(mission_path).resolve() != path.resolve():
        print(f"cannot resume: the run in {folder} is of {path}, not {mission_path}", file=sys.stderr)
        return EXIT_INVALID
    if not path.is_file():
        print(f"cannot resume: its mission file {path} is gone", file=sys.stderr)
        return EXIT_INVALID
    if file_digest(path) != checkpoint.mission_digest:
        print(f"cannot resume: {path} changed since the checkpoint was written; run it afresh instead",
              file=sys.stderr)
        return EXIT_INVALID
    options = checkpoint.options
    print(f"resuming {folder} at {checkpoint.machine_time:.1f} s of machine time, after "
          f"{checkpoint.cycles_done} dig cycles", file=sys.stderr)
    return run_mission(path, backend_name=options.get("backend"), out=folder, seed=int(options.get("seed", 0)),
                       allow_unbuilt=bool(options.get("allow_unbuilt")), handle_signals=handle_signals,
                       progress_display=progress_display, emulate=options.get("emulate"),
                       time_scale=float(options.get("time_scale", 1.0)), run_log=bool(options.get("run_log", True)),
                       resume=checkpoint)


def _now(backend: Any) -> float | None:
    try:
        return float(backend.now())
    except Exception:  # noqa: BLE001 - a stopped backend may not tell the time: the log then ends without it
        return None


def _seed(mission: LoadedMission, emulated: bool) -> None:
    seed_blackboard(mission)
    if emulated and mission.spec.calibration.allow_nominal is None:  # the emulated sensors sit where the file says
        settings = py_trees.blackboard.Blackboard.storage[keys.CALIBRATION]
        py_trees.blackboard.Blackboard.set(keys.CALIBRATION, settings.model_copy(update={"allow_nominal": True}))


def run_mission(path: str | Path, *, backend_name: str | None = None, out: Path | None = None, seed: int = 0,
                allow_unbuilt: bool = False, handle_signals: bool = True, progress_display: bool | None = None,
                emulate: str | None = None, time_scale: float = 1.0, run_log: bool = True, force: bool = False,
                resume: Checkpoint | None = None) -> int:
    """Run a mission file; returns the exit status (see :mod:`earthcut.executive.cli`).

    ``run_log``: write ``run.mcap`` beside the report (:mod:`.run_log`; ``earthcut run --no-log`` turns it off).
    ``out``: the run folder (default: a new one under ``runs/``); one that already holds a run is refused
    unless ``force`` (its report and checkpoint are then replaced). ``resume``: the checkpoint of the run in
    ``out`` to continue (:func:`resume_run` reads it).

    ``emulate``: the ``can`` backend against the mission's machine emulated by ``earthcut
    emulate`` — ``"spawn"`` started here as a child process, ``"attach"`` one started by hand
    on its default ports — whose sensors are mounted as the machine file says (nominal
    extrinsics allowed unless the mission says otherwise); ``time_scale`` as the emulator's.
    """
    mission = load_mission(path)
    print_messages(mission.warnings)
    py_trees.blackboard.Blackboard.clear()  # one mission per blackboard (the store is process-wide)
    if resume is None:
        claimed = _claim_out(out, mission.name, force)
        if claimed is None:
            return EXIT_INVALID
        out = claimed
    assert out is not None
    context = mission.context()
    built = build_mission_tree(mission, context)
    backend_selection, backend_problem = _backend_selection(mission, backend_name)
    plugins, missing = _plugins_needed(mission, built, allow_unbuilt)
    if backend_problem:
        missing.insert(0, backend_problem)
    if emulate and backend_selection is not None and backend_selection.name != "can":
        missing.insert(0, f"--emulate/--emulator emulate a machine for the can backend, not for "
                          f"{backend_selection.name!r} (add --backend can)")
    backend_label = backend_selection.name if backend_selection else (backend_name or mission.backend.name)

    if built.unbuilt:
        print(f"{len(built.unbuilt)} leaves of this tree are not built yet:", file=sys.stderr)
        for leaf in built.unbuilt:
            print(f"  {leaf}", file=sys.stderr)
    refuse_unbuilt = bool(built.unbuilt) and not allow_unbuilt
    if refuse_unbuilt or missing:
        for problem in missing:
            print(f"cannot run: {problem}", file=sys.stderr)
        reasons = ([f"{len(built.unbuilt)} leaves are not built yet (--allow-unbuilt runs until one is reached)"]
                   if refuse_unbuilt else []) + missing
        report = _report(mission, "not_run", "; ".join(reasons), backend_label, seed, built, missing)
        written = report.write(out)
        _say(text_tree(built.root, default_style()))
        print(f"nothing was run; {written} says why", file=sys.stderr)
        return EXIT_NOT_RUNNABLE

    assert backend_selection is not None
    if resume is not None and emulate == "spawn":
        print("cannot resume: an emulator started afresh does not hold the machine and ground of the "
              "interrupted run; resume with --emulator against the emulator that ran it", file=sys.stderr)
        return EXIT_INVALID
    identity = (RunIdentity(str(mission.path), file_digest(mission.path),
                            {"backend": backend_name, "seed": seed, "allow_unbuilt": allow_unbuilt,
                             "run_log": run_log, "emulate": emulate, "time_scale": time_scale},
                            resumed=0, started_at=RunReport.now_iso())
                if resume is None else
                RunIdentity(resume.mission_file, resume.mission_digest, resume.options, resume.resumed + 1,
                            resume.started_at))
    emulator = None
    if emulate:
        from .emulate import EmulatorProcess, attached_config

        if emulate == "spawn":
            emulator = EmulatorProcess(mission.path, seed, time_scale=time_scale)
        update = emulator.backend_config() if emulator is not None else attached_config(time_scale)
        backend_selection = Selection("backends", backend_selection.name,
                                      backend_selection.config.model_copy(update=update), backend_selection.cls)
    try:
        return _run_on(mission, built, backend_selection, plugins, context, out, seed, backend_label,
                       handle_signals, progress_display, emulated=emulate is not None, run_log=run_log,
                       identity=identity, resume=resume)
    finally:
        if emulator is not None:
            emulator.stop()


def _run_on(mission: LoadedMission, built: BuiltTree, backend_selection: Selection, plugins: dict[str, Selection],
            context: MissionContext, out: Path, seed: int, backend_label: str, handle_signals: bool,
            progress_display: bool | None, emulated: bool, run_log: bool, identity: RunIdentity,
            resume: Checkpoint | None) -> int:
    """The run itself, once everything it needs is there (continuing ``resume`` where there is one)."""
    instances: dict[str, Any] = {family: s.cls(mission.machine, s.config) for family, s in plugins.items()}
    backend = backend_selection.cls(mission.machine, site_setup(mission), backend_selection.config, seed)
    log_frames_to = getattr(backend, "log_frames_to", None)
    if callable(log_frames_to):  # a bus backend logs every frame beside the report
        log_frames_to(out)
    context.bind(backend, instances)
    if resume is not None:  # read again, its references bound to this run's backend, context and plugins
        try:
            resume = read(out, shared_objects(backend, context, instances))
            restore_run(resume, backend, context, instances)
        except (CheckpointError, ValueError, NotImplementedError) as exc:
            print(f"cannot resume {out}: {exc}", file=sys.stderr)
            return EXIT_INVALID
    station = _operator_station(mission, out, built)
    if station is False:
        return EXIT_INVALID
    settings = RunSettings(mission.spec.executive.tick_rate_hz, mission.spec.executive.max_duration_s)
    report = _report(mission, "error", "", backend_label, seed, built, [])
    report.started_at, report.resumed = identity.started_at, identity.resumed
    truth = (TruthRecorder(backend, inspections=InspectionScorer(backend, context.log),
                           dumps=DumpRecorder(backend, context.log, mission.dump_area()))
             if resume is None else resume.recorders["truth"])
    mapper = instances.get("mapping")
    progress = Progress(context.log, lambda: _map_within(mapper, mission), live=progress_display)
    if resume is not None:
        progress.skip_shown()
    log_name = RUN_LOG_FILE if resume is None else f"run.resume{identity.resumed}.mcap"
    log = _open_log(out, log_name, mission, built, backend, context, {
        "mission": mission.name, "mission_file": str(mission.path), "backend": backend_label, "seed": seed,
        "tick_rate_hz": settings.tick_rate_hz, "started_at": report.started_at,
        "resumed": str(identity.resumed)}) if run_log else None
    checkpointer = Checkpointer(out, built.root, backend, context, instances, {"truth": truth}, identity,
                                background=backend.realtime)

    def before_first_tick() -> None:
        _seed(mission, emulated)
        if resume is not None:
            restore_tree(resume, built.root)

    def after_tick(tick: int, now: float) -> None:
        if station:  # the operator's confirmations (RESUMEs) for AreaClear?'s hold (behaviours/intrusion.py)
            py_trees.blackboard.Blackboard.set(keys.OPERATOR_CONFIRMATIONS, station.link.accepted.get("resume", 0))
        truth(tick, now)
        progress(tick, now)
        if log is not None:
            log(tick, now)

    outcome = None
    try:
        outcome = run_tree(built.root, backend, settings, handle_signals=handle_signals,
                           before_first_tick=before_first_tick, after_tick=after_tick,
                           resume=None if resume is None else resume.runner, checkpoint=checkpointer,
                           tree_faults=lambda: context.log.faults, supervisor=station or None)
    finally:
        if station:
            station.close()
        progress.close()
        if log is not None:
            summary = None if outcome is None else {
                "status": outcome.status, "reason": outcome.reason, "ticks": outcome.ticks,
                "machine_s": f"{outcome.machine_s:.3f}", "wall_s": f"{outcome.wall_s:.3f}",
                "stopped_at": (outcome.stopped_at or {}).get("node", "")}
            log_stats = log.close(summary, now=_now(backend) if outcome is not None else None)
    assert outcome is not None  # run_tree returns whatever ends the run; only an escaping exception skips this
    _fill(report, outcome)
    _neutral_after(report, outcome, backend)
    _results(report, mission, backend, mapper, context, truth, out)
    if log is not None:
        report.files["run_log"] = RUN_LOG_FILE if resume is None else log_name
        report.timing["run_log"] = log_stats.as_dict()
    report.checkpoint = checkpointer.report()
    if station:
        report.operator_station = station.report()
    close = getattr(backend, "close", None)
    if close is not None:
        close()
    written = report.write(out)
    if outcome.status in ("success", "failure"):  # the run ended by itself: nothing left to resume
        (out / CHECKPOINT_FILE).unlink(missing_ok=True)
    status = 128 + outcome.signum if outcome.signum is not None else (
        EXIT_OK if outcome.status == "success" else EXIT_FAILED)
    _summary(mission, report, outcome, out, written)
    return status


def _summary(mission: LoadedMission, report: RunReport, outcome: RunOutcome, out: Path, written: Path) -> None:
    """The run's last lines on stdout (a closed pipe loses them, never the report or the exit status)."""
    lines = []
    where = f" at {outcome.stopped_at['node']}" if outcome.stopped_at else ""
    lines.append(f"{mission.name}: {outcome.status}: {outcome.reason}{where if outcome.status != 'success' else ''} "
                 f"({outcome.ticks} ticks, {outcome.machine_s:.1f} s machine time, {outcome.wall_s:.1f} s wall); "
                 f"report: {written}" + (f" (resumed {report.resumed}x)" if report.resumed else ""))
    if report.final_error and report.final_error.get("mean_abs_m") is not None:
        fe, lim = report.final_error, report.limits or {}
        lines.append(f"final error over the ROI ({fe['source']}): mean {fe['mean_abs_m'] * 100:.1f} cm, "
                     f"p95 {fe['p95_abs_m'] * 100:.1f} cm, {fe['within_tolerance_fraction']:.0%} within "
                     f"{mission.spec.tolerances.final * 100:.0f} cm; peak demand: power "
                     f"{_ratio(lim.get('max_power_ratio'))}, flow {_ratio(lim.get('max_flow_ratio'))} of the "
                     f"limits; pictures: {out / 'elevation.png'}, {out / 'error.png'}")
    hard = report.hard_ground
    if hard:
        reach = hard["final_error_reachable"]
        against = ("" if reach["mean_abs_m"] is None else
                   f"; against what could be reached: mean {reach['mean_abs_m'] * 100:.1f} cm, "
                   f"{reach['within_tolerance_fraction']:.0%} within tolerance")
        lines.append(f"hard ground: the bucket stalled on it {len(hard['spots'])}x; "
                     f"{hard['undiggable_area_m2']:.1f} m^2 of the ROI ({hard['undiggable_roi_fraction']:.0%}) left up "
                     f"to {hard['max_above_target_m'] * 100:.0f} cm above the target{against}")
    ins = report.inspection or {}
    if ins.get("mean_abs_m") is not None and ins.get("compute_s") is not None:
        truth = (f"median {ins['median_abs_m'] * 1000:.1f} mm against the true terrain, "
                 if ins.get("median_abs_m") is not None else "")
        lines.append(f"inspection: {'passed' if ins['passed'] else 'not passed'} ({truth}mean |error| "
                     f"{ins['mean_abs_m'] * 100:.1f} cm against the target over {ins['area_m2']:.1f} m^2, "
                     f"{ins['compute_s']:.1f} s of compute); pictures: {out}/inspection_*.png")
    _say("".join(line + "\n" for line in lines))
