"""``earthcut stop|pause|resume-run|operator RUN``: the operator station from a terminal (docs/site-safety.md);
their parsers are in :mod:`.operator_parsers`.

Each finds the run's port and token in ``RUN/operator.json`` (written when the run starts, with
``executive.operator_station`` in its mission) and speaks the protocol of
:mod:`.operator_station` to it. Exit status: 0 the run acknowledged, 1 no answer (the run is
not listening: ended, or not started yet), 2 no operator station in that folder.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from .operator_station import FILE_NAME, Kind, OperatorSender, RunAddress, State, read_run_file

EXIT_OK, EXIT_NO_ANSWER, EXIT_INVALID = 0, 1, 2


def _address(folder: str, wait_s: float = 0.0) -> RunAddress | None:
    path = Path(folder) / FILE_NAME
    deadline = time.monotonic() + wait_s
    while not path.is_file() and time.monotonic() < deadline:
        time.sleep(0.1)
    try:
        address = read_run_file(path)
    except FileNotFoundError:
        print(f"earthcut: {folder} has no {FILE_NAME}: no run there listens for an operator station (its mission "
              f"needs executive.operator_station; without one, stop a run with Ctrl-C or SIGTERM)", file=sys.stderr)
        return None
    except (OSError, ValueError, KeyError) as exc:
        print(f"earthcut: {path} cannot be read ({exc})", file=sys.stderr)
        return None
    if address.ended:
        print(f"earthcut: the run in {folder} has ended (see its report.json)", file=sys.stderr)
        return None
    return address


def _send(folder: str, kind: Kind) -> tuple[int, State | None]:
    address = _address(folder)
    if address is None:
        return EXIT_INVALID, None
    sender = OperatorSender(address)
    try:
        state = sender.request(kind)
    finally:
        sender.close()
    if state is None:
        print(f"earthcut: no answer from the run in {folder} (127.0.0.1:{address.port}): it is not running",
              file=sys.stderr)
        return EXIT_NO_ANSWER, None
    return EXIT_OK, state


def cmd_stop(args: argparse.Namespace) -> int:
    status, state = _send(args.run, Kind.STOP)
    if state is not None:
        print(f"{args.run}: STOP acknowledged; the machine stops now (the run ends stopped, fault 800)")
    return status


def cmd_pause(args: argparse.Namespace) -> int:
    status, state = _send(args.run, Kind.PAUSE)
    if state is None:
        return status
    if args.wait:
        address = _address(args.run)
        sender = OperatorSender(address) if address is not None else None
        try:
            while sender is not None and state == State.PAUSING:
                time.sleep(0.5)
                state = sender.request(Kind.PAUSE)  # asking again changes nothing: the answer says how it stands
        finally:
            if sender is not None:
                sender.close()
    what = {State.PAUSED: "the machine holds still, valves neutral",
            State.PAUSING: "the action under way is being finished; the machine then holds",
            State.WAITING: "the run waits for its first heartbeat; it holds once it has started",
            State.STOPPED: "the run has stopped"}.get(state, "the run is ending")
    print(f"{args.run}: PAUSE acknowledged: {what} (earthcut resume-run {args.run} continues it)")
    return status


def cmd_resume_run(args: argparse.Namespace) -> int:
    status, state = _send(args.run, Kind.RESUME)
    if state is not None:
        print(f"{args.run}: RESUME acknowledged ({state.name.lower()})")
    return status


def cmd_operator(args: argparse.Namespace) -> int:
    if not 0.5 <= args.rate <= 100:
        print("earthcut operator: --rate must be from 0.5 to 100 Hz", file=sys.stderr)
        return EXIT_INVALID
    address = _address(args.run, wait_s=args.wait_s)
    if address is None:
        return EXIT_INVALID
    if 1.0 / args.rate >= address.heartbeat_timeout_s:
        print(f"earthcut operator: {args.rate:g} Hz is too slow for the run's {address.heartbeat_timeout_s:g} s "
              f"heartbeat timeout", file=sys.stderr)
        return EXIT_INVALID
    sender = OperatorSender(address)
    period, shown, start = 1.0 / args.rate, None, time.monotonic()
    print(f"operator station for {args.run} (127.0.0.1:{address.port}): heartbeat at {args.rate:g} Hz; "
          f"Ctrl-C sends STOP", file=sys.stderr)
    try:
        next_at = time.monotonic()
        while args.duration is None or time.monotonic() - start < args.duration:
            sequence = sender.send(Kind.HEARTBEAT)
            state = sender.answer(sequence, max(next_at + period - time.monotonic(), 0.0))
            if state is not None and state != shown:
                print(f"{time.monotonic() - start:8.1f} s  run: {state.name.lower()}", file=sys.stderr)
                shown = state
            if state == State.STOPPED:
                return EXIT_OK
            next_at += period
            time.sleep(max(next_at - time.monotonic(), 0.0))
    except KeyboardInterrupt:
        state = sender.request(Kind.STOP, tries=5, wait=0.1)
        print(f"STOP sent: {'acknowledged' if state is not None else 'no answer (the run is not listening)'}",
              file=sys.stderr)
        return EXIT_OK if state is not None else EXIT_NO_ANSWER
    except OSError as exc:
        print(f"earthcut operator: {exc}", file=sys.stderr)
        return EXIT_NO_ANSWER
    finally:
        sender.close()
    print(f"heartbeat ended after {args.duration:g} s (no STOP sent)", file=sys.stderr)
    return EXIT_OK
