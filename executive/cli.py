"""The ``earthcut`` command line.

Exit status: 0 ok (a run: the mission succeeded); 1 a run that failed, timed out, was
stopped by a fault or raised; 2 a file with mistakes (located messages on stderr, never
a traceback) or a wrong command line; 3 a run refused because something it needs is not
built or not installed; 128+N a run stopped by signal N (Ctrl-C: 130); 70 a bug in
earthcut itself (one line; ``EARTHCUT_DEBUG=1`` shows the traceback). The README lists
them too.

The commands that do not simulate (``validate``, ``show``, ``tree``, ``leaves``, ``schema``,
``replay``) never import PyBullet: the ``sim`` backend imports it on first use (``backends/sim/world.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from earthcut.model.cli_types import finite, whole
from .calibrate_cli import add_calibrate_parser
from .operator_parsers import add_operator_parsers

EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_NOT_RUNNABLE, EXIT_INTERNAL = 0, 1, 2, 3, 70

EPILOG = """exit status: 0 ok (run: the mission succeeded), 1 a run failed, timed out or was stopped by a fault,
2 a file or command line with mistakes, 3 a run refused (unbuilt leaves, missing plugin or backend),
128+N a run stopped by signal N (Ctrl-C: 130), 70 a bug in earthcut (EARTHCUT_DEBUG=1 shows the traceback)"""


def _version() -> str:
    from importlib import metadata  # noqa: PLC0415

    try:
        return metadata.version("earthcut")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown (not installed)"


class _VersionAction(argparse.Action):
    """``--version``: earthcut's version, looked up only when asked for (the other commands skip the lookup)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: Any = argparse.SUPPRESS, help: str | None = None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        print(f"{parser.prog} {_version()}")
        parser.exit()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="earthcut",
        description="Behaviour-tree task executive for an autonomous excavator: validate, show and run missions.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action=_VersionAction, help="print earthcut's version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("validate", help="check mission files (exit 0 when valid, 2 with located messages when not)")
    p.add_argument("missions", nargs="+", metavar="MISSION", help="mission files (YAML)")

    p = sub.add_parser("show", help="draw a mission before it runs (site, ground and target, ROI, base locations with "
                                    "footprint, reach and tail swing, what each can finish, dump area) as a PNG")
    p.add_argument("mission", metavar="MISSION", help="a mission file")
    p.add_argument("--out", metavar="PNG", help="the picture to write (default: <mission name>-site.png here)")

    p = sub.add_parser("leaves", help="the reference of the tree's leaves: ports, parameters, plugin slots, truth "
                                      "tables (docs/leaves.md is its --markdown)")
    p.add_argument("names", nargs="*", metavar="LEAF", help="leaves to describe (default: every registered leaf)")
    form = p.add_mutually_exclusive_group()
    form.add_argument("--json", action="store_true", help="print one JSON object {leaves: [...], failed: [...]}")
    form.add_argument("--markdown", action="store_true", help="print Markdown (docs/leaves.md)")
    form.add_argument("--format", choices=("text", "json", "markdown", "groot"), default=None,
                      help="text (default), json, markdown, or groot: the <TreeNodesModel> of every leaf, composite "
                           "and decorator, for Groot2's palette (docs/trees.md)")

    p = sub.add_parser("schema", help="print the JSON Schema of mission (or machine) files, for editor completion")
    p.add_argument("which", nargs="?", choices=("mission", "machine"), default="mission",
                   help="the schema of mission files (default) or of machine files")

    p = sub.add_parser("tree", help="print a mission's task tree")
    p.add_argument("mission", metavar="MISSION", help="a mission file")
    p.add_argument("--format", choices=("unicode", "ascii", "dot", "yaml", "xml"), default=None,
                   help="unicode (default where the terminal can), ascii, dot (Graphviz), yaml (a tree: section) or "
                        "xml (BehaviorTree.CPP v4, with the node models for Groot2)")

    sub.add_parser("plugins", help="list installed plugins, backends and behaviours, by family")

    p = sub.add_parser("run", help="run a mission against a backend; write report.json and run.mcap")
    p.add_argument("mission", metavar="MISSION", nargs="?", help="a mission file (not needed with --resume)")
    p.add_argument("--backend", metavar="NAME", help="backend to use instead of the mission's backend.kind")
    p.add_argument("--out", metavar="DIR", help="output folder (default: a new runs/<mission>-<time>); one that "
                                                "holds a run already is refused without --force")
    p.add_argument("--force", action="store_true", help="replace the run in --out (its report and checkpoint)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue the run in DIR from its last checkpoint (after Ctrl-C, a kill or a crash), "
                        "with the mission, seed and options it was started with")
    p.add_argument("--seed", type=whole(0), default=0, metavar="N", help="seed for the backend's noise (default 0)")
    p.add_argument("--allow-unbuilt", action="store_true",
                   help="run even though the tree has leaves that are not built yet (they fail when reached)")
    p.add_argument("--no-log", action="store_true",
                   help="do not write the run log (run.mcap: the tree, machine, map and LiDAR over time, for "
                        "Foxglove and earthcut replay)")
    p.add_argument("--emulate", action="store_true",
                   help="with --backend can: start the emulated machine (earthcut emulate) in its own process and "
                        "connect to it over the loopback")
    p.add_argument("--emulator", action="store_true",
                   help="with --backend can: connect to an `earthcut emulate` started by hand on its default ports")
    p.add_argument("--time-scale", type=finite, default=1.0, metavar="K",
                   help="with --emulate or --emulator: machine seconds per wall second (default 1; below 1 the "
                        "emulated machine and the backend run in slow motion; the emulator's must be the same)")

    p = sub.add_parser("emulate", help="the mission's excavator emulated behind CAN (socketcand hub on 127.0.0.1), "
                                       "until Ctrl-C")
    p.add_argument("mission", metavar="MISSION", help="the mission whose machine and site are emulated")
    p.add_argument("--port", type=whole(0), default=29536, help="CAN hub port (default 29536; 0: any free one)")
    p.add_argument("--sensor-port", type=whole(0), default=29537, help="sensor stream port (default 29537; 0: any)")
    p.add_argument("--seed", type=whole(0), default=0, metavar="N", help="seed of the simulator's noise (default 0)")
    p.add_argument("--duration", type=finite, default=None, metavar="S", help="stop after S s of machine time")
    p.add_argument("--time-scale", type=finite, default=1.0, metavar="K",
                   help="machine seconds per wall second (default 1: real time; below 1: slow motion for a computer "
                        "too slow for the executive in real time; the backend's time_scale must match)")

    p = sub.add_parser("replay", help="summarise a run from its run.mcap (the tree's timeline, dig cycles, faults); "
                                      "--at T: the tree at machine time T")
    p.add_argument("run", metavar="RUN", help="a run folder (runs/<mission>-<time>) or its run.mcap")
    p.add_argument("--at", type=finite, metavar="T",
                   help="print every node's status and feedback as they were after the last tick at or before T "
                        "seconds of machine time, and the machine's state then")
    p.add_argument("--depth", type=whole(0), metavar="N",
                   help="levels of the tree to show, the root being 1 (default: 4 in the summary, all with --at)")

    p = sub.add_parser("sweep", help="run many missions with values varied along axes (seeds, soils, plugins, "
                                     "terrain) as Ray tasks; write results.csv, summary.md and plots (docs/sweeps.md)")
    p.add_argument("sweep", metavar="SWEEP", help="a sweep file (YAML)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: runs/sweeps/<sweep name>)")
    p.add_argument("--address", metavar="ADDR", help="the Ray cluster to run on (default: start Ray here)")
    p.add_argument("--workers", type=whole(1), metavar="N", help="at most N runs at a time (default: one per core)")
    p.add_argument("--resume", action="store_true", help="skip the runs whose folder holds a finished report")
    p.add_argument("--into", metavar="DOC", help="also write the summary into this markdown document, as this "
                                                 "sweep's block (replaced each time; docs/results.md's tables)")

    p = sub.add_parser("bench", help="run the benchmarks under bench/ and print their figures")
    p.add_argument("names", nargs="*", metavar="NAME", help="benchmark modules (default: all)")
    p.add_argument("--json", action="store_true", help='print one JSON object {"<component>.<figure>": value}')
    p.add_argument("--quick", action="store_true", help="fewer repeats")

    # its options are the demo's own (earthcut sim-demo --help); main() passes them through
    sub.add_parser("sim-demo", help="a scripted dig-dump cycle on the simulator; saves before/after height maps "
                                    "(its options: earthcut sim-demo --help)", add_help=False)

    p = sub.add_parser("ba", help="bundle-adjust a BAL problem file with the inspection's solver; print costs and time")
    p.add_argument("file", metavar="FILE", help='a "Bundle Adjustment in the Large" text file (.txt or .bz2)')
    p.add_argument("--json", action="store_true",
                   help="print one JSON object {initial_cost, final_cost, iterations, time_s}")

    add_calibrate_parser(sub)
    add_operator_parsers(sub)

    p = sub.add_parser("urdf", help="print the URDF of a machine file")
    p.add_argument("machine", metavar="MACHINE", help="a machine file, or a built-in name such as hx300")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = _parser()
    args, extra = parser.parse_known_args(argv)
    if args.command is None:  # bare `earthcut`: what it can do
        if extra:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        parser.print_help()
        return EXIT_OK
    if args.command == "sim-demo":
        args.demo_args = extra
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    from earthcut.model.yamlfile import ConfigError  # noqa: PLC0415 - keep --help fast

    handler = globals()[f"_cmd_{args.command.replace('-', '_')}"]
    try:
        return int(handler(args))
    except ConfigError as exc:
        print_messages(exc.messages)
        return EXIT_INVALID
    except BrokenPipeError:  # e.g. `earthcut plugins | head`
        return EXIT_OK
    except KeyboardInterrupt:  # Ctrl-C outside a run (a run handles it itself)
        print("earthcut: interrupted", file=sys.stderr)
        return 128 + 2
    except Exception as exc:  # noqa: BLE001 - a bug, not the user's mistake: say so briefly
        if os.environ.get("EARTHCUT_DEBUG"):
            raise
        print(f"earthcut: internal error: {type(exc).__name__}: {exc} (set EARTHCUT_DEBUG=1 for the traceback)",
              file=sys.stderr)
        return EXIT_INTERNAL


def print_messages(messages: Sequence[Any]) -> None:
    """Located errors or warnings, one a line, on stderr."""
    for message in messages:
        print(message, file=sys.stderr)


# ----------------------------------------------------------------------------- calibrate


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from .calibrate import run_calibrate  # noqa: PLC0415 - the renderer and OpenCV only for this command

    return run_calibrate(args)


# ----------------------------------------------------------------------------- stop, pause, resume-run, operator


def _cmd_stop(args: argparse.Namespace) -> int:
    from .operator_cli import cmd_stop  # noqa: PLC0415 - numpy (through the station) after OPENBLAS_NUM_THREADS

    return cmd_stop(args)


def _cmd_pause(args: argparse.Namespace) -> int:
    from .operator_cli import cmd_pause  # noqa: PLC0415

    return cmd_pause(args)


def _cmd_resume_run(args: argparse.Namespace) -> int:
    from .operator_cli import cmd_resume_run  # noqa: PLC0415

    return cmd_resume_run(args)


def _cmd_operator(args: argparse.Namespace) -> int:
    from .operator_cli import cmd_operator  # noqa: PLC0415

    return cmd_operator(args)


# ----------------------------------------------------------------------------- validate


def _cmd_validate(args: argparse.Namespace) -> int:
    from earthcut.model.yamlfile import ConfigError

    from .mission import load_mission
    from .mission.runtime import cut_volume
    from .tree.declared import unbuilt_leaves

    status = EXIT_OK
    for path in args.missions:
        try:
            mission = load_mission(path)
        except ConfigError as exc:
            print_messages(exc.messages)
            status = EXIT_INVALID
            continue
        print_messages(mission.warnings)
        unbuilt = unbuilt_leaves(mission.tree)
        volume = cut_volume(mission)
        bases = len(mission.spec.base_locations)
        tree = "default tree" if mission.tree_is_default else "tree from the file"
        not_built = f", {len(unbuilt)} leaves not built yet" if unbuilt else ""
        finish = ""
        if mission.finishable is not None:
            shares = ", ".join(f"{100 * share:.0f} %" for share in mission.finishable.shares())
            finish = f", finishable from each base location: {shares} of the ROI"
        loads = max(int(round(volume / mission.machine.bucket_capacity)), 1 if volume > 0 else 0)
        print(f"{path}: ok: mission {mission.name!r}, {bases} base location{'s' if bases != 1 else ''}, "
              f"cut {volume:.1f} m^3 (~{loads} bucket load{'s' if loads != 1 else ''}){finish}, "
              f"{tree}{not_built}")
    return status


# ----------------------------------------------------------------------------- show


def _cmd_show(args: argparse.Namespace) -> int:
    from .mission import load_mission

    mission = load_mission(args.mission)  # a mistake: located messages, exit 2 (main)
    print_messages(mission.warnings)
    from .site_view import save_site_view  # noqa: PLC0415 - matplotlib only for this command

    out = Path(args.out) if args.out else Path(f"{mission.name}-site.png")
    save_site_view(mission, out)
    print(f"{args.mission}: wrote {out}")
    return EXIT_OK


# ----------------------------------------------------------------------------- leaves


def _cmd_leaves(args: argparse.Namespace) -> int:
    import difflib

    from .leaf_reference import json_reference, markdown_reference, reference, text_reference
    from .registry import default_registry

    registry = default_registry()
    known = registry.names("behaviours")
    unknown = [n for n in args.names if n not in known]
    if unknown:
        for name in unknown:
            close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else f"; registered: {', '.join(known)}"
            print(f"earthcut leaves: no leaf {name!r}{hint}", file=sys.stderr)
        return EXIT_INVALID
    form = args.format or ("json" if args.json else "markdown" if args.markdown else "text")
    if form == "groot":
        if args.names:
            print("earthcut leaves: --format groot writes every node's model; leave out the names", file=sys.stderr)
            return EXIT_INVALID
        from .tree.nodes_model import nodes_model_xml  # noqa: PLC0415

        sys.stdout.write(nodes_model_xml(registry))
        return EXIT_OK
    ref = reference(registry, args.names or None)
    render = {"json": json_reference, "markdown": markdown_reference, "text": text_reference}[form]
    sys.stdout.write(render(ref))
    return EXIT_OK


# ----------------------------------------------------------------------------- schema


def schema_json(which: str = "mission") -> str:
    """The JSON Schema text committed under docs/schema/ (``earthcut schema`` prints it; see :mod:`.schemas`)."""
    from .schemas import schema_json as text  # noqa: PLC0415

    return text(which)


def _cmd_schema(args: argparse.Namespace) -> int:
    sys.stdout.write(schema_json(args.which))
    return EXIT_OK


# ----------------------------------------------------------------------------- tree


def _cmd_tree(args: argparse.Namespace) -> int:
    from .mission import load_mission
    from .tree import build_tree, tree_yaml
    from .tree.render import default_style, dot_tree, text_tree

    mission = load_mission(args.mission)
    built = build_tree(mission.tree, mission.context())
    fmt = args.format or default_style()
    if fmt == "dot":
        sys.stdout.write(dot_tree(built.root, mission.name))
    elif fmt == "yaml":
        sys.stdout.write(tree_yaml(built.root))
    elif fmt == "xml":
        from .tree.xml_write import tree_xml  # noqa: PLC0415

        sys.stdout.write(tree_xml(built.root))
    else:
        sys.stdout.write(text_tree(built.root, fmt))
    return EXIT_OK


# ----------------------------------------------------------------------------- plugins


def _cmd_plugins(args: argparse.Namespace) -> int:
    from earthcut.behaviours.leaf import Leaf

    from .registry import GROUPS, default_registry

    registry = default_registry()
    for family in GROUPS:
        entries = registry.entries(family)
        print(f"{family} ({GROUPS[family]}):")
        if not entries:
            print("  (none installed)")
        width = max((len(e.name) for e in entries), default=0)
        for entry in entries:
            obj = entry.try_load()
            where = entry.source + (f" [{entry.distribution}]" if entry.distribution else "")
            if obj is None:
                state = f"failed to load: {entry.error}"
            elif isinstance(obj, type) and issubclass(obj, Leaf):
                state = "built" if obj.built() else f"not built yet (issue: {obj.issue})"
                state += f" -- {obj.summary}" if obj.summary else ""
            else:
                state = "ok"
            print(f"  {entry.name:<{width}}  {state}\n  {'':<{width}}  from {where}")
    return EXIT_OK


# ----------------------------------------------------------------------------- run


def _cmd_run(args: argparse.Namespace) -> int:
    from .run import resume_run, run_mission

    if args.resume is not None:
        given = [flag for flag, value in (("--out", args.out), ("--backend", args.backend), ("--force", args.force),
                                          ("--seed", args.seed != 0), ("--emulate", args.emulate),
                                          ("--no-log", args.no_log)) if value]
        if given:
            print(f"earthcut run: --resume continues a run with its own options; drop {', '.join(given)}",
                  file=sys.stderr)
            return EXIT_INVALID
        return resume_run(Path(args.resume), mission_path=args.mission)
    if args.mission is None:
        print("earthcut run: name a mission file (or --resume DIR)", file=sys.stderr)
        return EXIT_INVALID
    out = Path(args.out) if args.out else None
    if not 0 < args.time_scale <= 1:
        print("earthcut run: --time-scale must be in (0, 1]", file=sys.stderr)
        return EXIT_INVALID
    if args.emulate and args.emulator:
        print("earthcut run: --emulate starts an emulator, --emulator connects to one: not both", file=sys.stderr)
        return EXIT_INVALID
    emulate = "spawn" if args.emulate else "attach" if args.emulator else None
    return run_mission(args.mission, backend_name=args.backend, out=out, seed=args.seed,
                       allow_unbuilt=args.allow_unbuilt, emulate=emulate, time_scale=args.time_scale,
                       run_log=not args.no_log, force=args.force)


# ----------------------------------------------------------------------------- sweep


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep.command import sweep_command  # noqa: PLC0415 - Ray only for this command

    return sweep_command(args.sweep, args.out, address=args.address, workers=args.workers, resume=args.resume,
                         into=args.into)


# ----------------------------------------------------------------------------- emulate


def _cmd_emulate(args: argparse.Namespace) -> int:
    from .emulate import emulate

    if args.duration is not None and not args.duration > 0:
        print("earthcut emulate: --duration must be positive", file=sys.stderr)
        return EXIT_INVALID
    if not 0 < args.time_scale <= 1:
        print("earthcut emulate: --time-scale must be in (0, 1]", file=sys.stderr)
        return EXIT_INVALID
    return emulate(args.mission, port=args.port, sensor_port=args.sensor_port, seed=args.seed,
                   duration=args.duration, time_scale=args.time_scale)


def default_out_dir(mission_name: str) -> Path:
    return Path("runs") / f"{mission_name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


# ----------------------------------------------------------------------------- bench


def _cmd_bench(args: argparse.Namespace) -> int:
    from earthcut import bench

    available = bench.available()
    unknown = [n for n in args.names if n not in available]
    if unknown:
        print(f"earthcut bench: no benchmark {', '.join(map(repr, unknown))}; available: {', '.join(available)}",
              file=sys.stderr)
        return EXIT_INVALID
    figures: dict[str, float | int] = {}
    for name in args.names or bench.by_default():
        results = {key: _figure(value) for key, value in bench.run(name, quick=args.quick).items()}
        figures.update(results)
        if not args.json:
            for key, value in results.items():
                print(f"{key}\t{value}" if isinstance(value, int) else f"{key}\t{value:.6g}")
    if args.json:
        print(json.dumps(figures))
    return EXIT_OK


def _figure(value: float) -> float | int:
    """A whole-numbered figure (a count: cycles, iterations, a 0/1 flag) as an integer, the rest as it is."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float) and value.is_integer() and abs(value) < 2**53:
        return int(value)
    return value


# ----------------------------------------------------------------------------- replay


def _cmd_replay(args: argparse.Namespace) -> int:
    from .replay import ReplayError, replay

    if args.depth is not None and args.depth < 1:
        print("earthcut replay: --depth must be at least 1", file=sys.stderr)
        return EXIT_INVALID
    try:
        replay(args.run, sys.stdout, at=args.at, depth=args.depth)
    except ReplayError as exc:
        print(f"earthcut replay: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return EXIT_OK


# ----------------------------------------------------------------------------- ba


def _cmd_ba(args: argparse.Namespace) -> int:
    from earthcut.plugins.inspection.ba import BalFormatError, read_bal, solve_bal

    try:
        problem = read_bal(args.file)
    except BalFormatError as exc:
        print(exc, file=sys.stderr)
        return EXIT_INVALID
    result = solve_bal(problem)
    figures = {"initial_cost": result.initial_cost, "final_cost": result.final_cost,
               "iterations": result.iterations, "time_s": result.time_s}
    if args.json:
        print(json.dumps(figures))
    else:
        print(f"{args.file}: {problem.n_cameras} cameras, {problem.n_points} points, {len(problem)} observations")
        print(f"initial_cost\t{result.initial_cost:.6g}\nfinal_cost\t{result.final_cost:.6g}\n"
              f"iterations\t{result.iterations}\ntime_s\t{result.time_s:.3f}")
    return EXIT_OK


# ----------------------------------------------------------------------------- sim-demo and urdf


def _cmd_sim_demo(args: argparse.Namespace) -> int:
    from earthcut.backends.sim import demo  # noqa: PLC0415 - PyBullet loads only when asked for

    return demo.main(list(args.demo_args), prog="earthcut sim-demo")


def _cmd_urdf(args: argparse.Namespace) -> int:
    from earthcut.model.machine import load_machine
    from earthcut.model.urdf import machine_urdf

    from .mission.loader import builtin_machines, load_machine_file

    path = Path(args.machine)
    if not path.exists() and args.machine in builtin_machines():
        path = builtin_machines()[args.machine]
    # a missing file goes to load_machine, which reports it as a located "file not found"
    machine = load_machine_file(path) if path.is_file() else load_machine(path)
    sys.stdout.write(machine_urdf(machine))
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
