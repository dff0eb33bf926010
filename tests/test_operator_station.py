"""The operator station: its protocol, the heartbeat's timing on an injected clock, STOP, PAUSE and RESUME.

The link's logic is tested on a clock the test sets; the socket and its thread with real
datagrams on the loopback; the loop's handling (an e-stop, then the run ends stopped; a pause
held at a quiet point) against the fake backend of ``executive_fakes``.
"""

from __future__ import annotations

import json
import socket
import struct
import zlib

import py_trees
import pytest

from executive_fakes import FakeBackend, Recorder, fake_backend, fake_registry

from earthcut.behaviours.context import MissionContext
from earthcut.executive.operator_station import (
    ACK, SIZE, Kind, LinkSettings, Message, OperatorFault, OperatorLink, OperatorSender, OperatorStation,
    ProtocolError, State, decode, read_run_file)
from earthcut.executive.registry import using
from earthcut.executive.runner import RunSettings, run_tree
from earthcut.executive.tree import build_tree, parse_tree
from earthcut.model.yamlfile import parse_yaml

RUN = 0x1234_5678_9ABC_DEF0


class Clock:
    def __init__(self, t: float = 1000.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def link(clock: Clock, **settings) -> OperatorLink:
    return OperatorLink(LinkSettings(**settings), RUN, clock)


def msg(kind: Kind, sequence: int, sender: int = 7, run: int = RUN) -> bytes:
    return Message(int(kind), run, sender, sequence).encode()


# ----------------------------------------------------------------------------- the protocol


def test_a_message_round_trips_and_is_28_bytes():
    data = msg(Kind.PAUSE, 42)
    assert len(data) == SIZE == 28
    assert decode(data) == Message(int(Kind.PAUSE), RUN, 7, 42)
    assert data[:4] == b"ECOS" and data[4] == 1
    assert struct.unpack(">I", data[-4:])[0] == zlib.crc32(data[:-4])


@pytest.mark.parametrize("damage, what", [
    (lambda d: d[:-1], "length"),
    (lambda d: d + b"\0", "length"),
    (lambda d: d[:10] + bytes([d[10] ^ 0x01]) + d[11:], "crc"),  # one bit flipped in the run token
    (lambda d: d[:-4] + bytes(4), "crc"),
])
def test_a_damaged_datagram_is_refused_with_why(damage, what):
    with pytest.raises(ProtocolError) as exc:
        decode(damage(msg(Kind.STOP, 1)))
    assert exc.value.what == what


def test_another_version_or_kind_is_refused_even_with_a_good_crc():
    for version, kind, what in ((2, 2, "version"), (1, 9, "kind")):
        head = struct.pack(">4sBBBBQII", b"ECOS", version, kind, 0, 0, RUN, 7, 1)
        with pytest.raises(ProtocolError) as exc:
            decode(head + struct.pack(">I", zlib.crc32(head)))
        assert exc.value.what == what


# ----------------------------------------------------------------------------- the heartbeat, on an injected clock


def test_heartbeat_loss_trips_at_the_timeout_and_not_before():
    clock = Clock()
    station = link(clock, heartbeat_timeout_s=0.5)
    assert station.receive(msg(Kind.HEARTBEAT, 1), at=clock.t) is not None
    for dt in (0.1, 0.3, 0.5):  # at the timeout itself still alive
        clock.t = 1000.0 + dt
        assert station.check(machine_now=dt) is None
    clock.t = 1000.0 + 0.5 + 1e-6
    fault = station.check(machine_now=12.5)
    assert fault is not None and fault.code == OperatorFault.HEARTBEAT_LOST == 801
    assert fault.time == 12.5 and fault.source == "operator_station"
    assert "[801 HEARTBEAT_LOST]" in fault.message and "timeout 0.5 s" in fault.message
    assert station.check(machine_now=12.6) is None  # reported once
    assert station.state() == State.STOPPED


def test_each_heartbeat_moves_the_deadline_on():
    clock = Clock()
    station = link(clock, heartbeat_timeout_s=0.5)
    for n in range(1, 30):  # 10 Hz for 2.9 s: never tripped
        clock.t = 1000.0 + 0.1 * n
        station.receive(msg(Kind.HEARTBEAT, n), at=clock.t)
        assert station.check(machine_now=0.1 * n) is None
    clock.t += 0.45
    assert station.check(0.0) is None
    clock.t += 0.1
    assert station.check(0.0).code == 801


def test_stop_trips_at_once():
    clock = Clock()
    station = link(clock)
    station.receive(msg(Kind.HEARTBEAT, 1), at=clock.t)
    assert station.check(1.0) is None
    station.receive(msg(Kind.STOP, 2), at=clock.t)
    fault = station.check(1.0)
    assert fault.code == OperatorFault.REMOTE_STOP == 800 and "STOP from the operator station" in fault.message


def test_corrupted_replayed_and_foreign_datagrams_are_ignored():
    clock = Clock()
    station = link(clock, heartbeat_timeout_s=0.5)
    station.receive(msg(Kind.HEARTBEAT, 5), at=clock.t)
    clock.t += 0.4
    stop = bytearray(msg(Kind.STOP, 6))
    stop[20] ^= 0x10  # its sequence damaged: the CRC no longer matches
    assert station.receive(bytes(stop), at=clock.t) is None
    assert station.receive(msg(Kind.STOP, 6, run=RUN + 1), at=clock.t) is None  # for another run
    assert station.receive(msg(Kind.HEARTBEAT, 5), at=clock.t) is None  # replayed
    assert station.receive(msg(Kind.HEARTBEAT, 4), at=clock.t) is None  # old
    assert station.receive(Message(int(Kind.HEARTBEAT) | ACK, RUN, 7, 9).encode(), at=clock.t) is None  # an ACK
    assert station.receive(b"garbage", at=clock.t) is None
    assert station.check(0.0) is None  # no STOP taken
    clock.t += 0.11  # 0.51 s after the last heartbeat accepted: none of the above refreshed it
    assert station.check(0.0).code == 801
    assert station.ignored == {"crc": 1, "other_run": 1, "replayed": 2, "ack": 1, "length": 1}


def test_a_new_sender_has_its_own_sequence():
    clock = Clock()
    station = link(clock)
    assert station.receive(msg(Kind.HEARTBEAT, 100, sender=1), at=clock.t)
    assert station.receive(msg(Kind.HEARTBEAT, 1, sender=2), at=clock.t)  # `earthcut stop` beside the station
    assert not station.receive(msg(Kind.HEARTBEAT, 100, sender=1), at=clock.t)


def test_no_first_heartbeat_holds_the_machine_then_stops_the_run():
    clock = Clock()
    station = link(clock, connect_timeout_s=5.0)
    assert station.state() == State.WAITING and station.hold(0.0)
    clock.t += 5.0
    assert station.check(0.0) is None and station.hold(0.0)
    clock.t += 0.01
    assert station.check(0.0).code == OperatorFault.NOT_CONNECTED == 802


def test_without_heartbeat_only_commands_count():
    clock = Clock()
    station = link(clock, heartbeat=False)
    assert not station.hold(0.0)
    clock.t += 3600.0
    assert station.check(0.0) is None and station.state() == State.RUNNING


def test_pause_waits_for_a_quiet_point_and_resume_ends_it():
    clock = Clock()
    quiet = [False]
    station = OperatorLink(LinkSettings(heartbeat=False), RUN, clock, lambda: quiet[0])
    station.receive(msg(Kind.PAUSE, 1), at=clock.t)
    assert not station.hold(3.0) and station.state() == State.PAUSING  # mid-action: finished first
    quiet[0] = True
    assert station.hold(3.1) and station.state() == State.PAUSED
    quiet[0] = False  # holding: the tree is not ticked, so it stays as it was
    clock.t += 2.0
    assert station.hold(3.1)
    assert station.receive(msg(Kind.RESUME, 1), at=clock.t) is None  # a replayed RESUME does not resume
    station.receive(msg(Kind.RESUME, 2), at=clock.t)
    assert not station.hold(3.1) and station.state() == State.RUNNING
    assert station.report()["pauses"] == [{"start_machine_s": 3.1, "end_machine_s": 3.1, "wall_s": 2.0}]


# ----------------------------------------------------------------------------- the socket, on the loopback


def test_datagrams_on_the_loopback_are_answered_with_the_runs_state(tmp_path):
    station = OperatorStation(LinkSettings(heartbeat_timeout_s=0.5), tmp_path)
    try:
        address = read_run_file(tmp_path)
        assert address.port == station.port and address.run == station.link.run and not address.ended
        sender = OperatorSender(address)
        assert sender.request(Kind.HEARTBEAT) == State.RUNNING
        assert sender.request(Kind.PAUSE) == State.PAUSING
        assert sender.request(Kind.RESUME) == State.RUNNING
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:  # a damaged STOP: no answer, no stop
            data = bytearray(Message(int(Kind.STOP), address.run, 5, 1).encode())
            data[-1] ^= 0xFF
            raw.sendto(bytes(data), ("127.0.0.1", address.port))
        assert sender.request(Kind.STOP) == State.STOPPED
        assert station.check(7.0).code == 800
        assert station.link.ignored == {"crc": 1}
    finally:
        station.close()
    assert json.loads((tmp_path / "operator.json").read_text())["ended"] is True


def test_a_request_to_nobody_is_unanswered(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    from earthcut.executive.operator_station import RunAddress

    sender = OperatorSender(RunAddress(port, RUN, True, 0.5, False))
    assert sender.request(Kind.STOP, tries=2, wait=0.05) is None


# ----------------------------------------------------------------------------- the loop


TREE = """
tree:
  root:
    Parallel:
      name: Top
      policy: success_on_all
      children:
        - Recorder: {name: Work, ticks: 50}
"""


@pytest.fixture
def registry():
    py_trees.blackboard.Blackboard.storage.clear()
    Recorder.calls.clear()
    FakeBackend.instances.clear()
    with using(fake_registry()) as reg:
        yield reg


def build(registry, machine, backend):
    context = MissionContext(machine=machine)
    context.bind(backend)
    return build_tree(parse_tree(parse_yaml(TREE, "tree.yaml"), ("tree",), registry), context, registry).root


class Scripted:
    """A supervisor from an :class:`OperatorLink` whose wall clock is the fake backend's machine time (a real
    machine's); datagrams arrive at the wall times a script gives, ``idle`` lets wall time pass."""

    def __init__(self, backend: FakeBackend, script: dict[float, Kind], **settings):
        self.backend = backend
        self.wall = Clock(backend.t)
        self.link = OperatorLink(LinkSettings(**settings), RUN, self.wall)
        self.script = sorted(script.items())
        self.sequence = 0
        self.idled = 0.0

    def _deliver(self) -> None:
        self.wall.t = max(self.wall.t, self.backend.t)
        while self.script and self.script[0][0] <= self.wall.t - 100.0 + 1e-9:
            _, kind = self.script.pop(0)
            self.sequence += 1
            self.link.receive(msg(kind, self.sequence), at=self.wall.t)

    def check(self, machine_now):
        self._deliver()
        return self.link.check(machine_now)

    def hold(self, machine_now):
        self._deliver()
        return self.link.hold(machine_now)

    def idle(self, seconds):
        self.wall.t += seconds
        self.idled += seconds


def test_a_lost_heartbeat_estops_the_backend_and_ends_the_run(registry, machine):
    backend = fake_backend(machine)
    script = {t / 10: Kind.HEARTBEAT for t in range(0, 21)}  # heartbeats at 10 Hz for 2 s, then none
    supervisor = Scripted(backend, script, heartbeat_timeout_s=0.5)
    outcome = run_tree(build(registry, machine, backend), backend, RunSettings(10, 60), handle_signals=False,
                       supervisor=supervisor)
    assert outcome.status == "stopped" and "fault 801 from operator_station" in outcome.reason
    codes = [(f.code, f.source) for f in outcome.faults]
    assert (801, "operator_station") in codes and (1, "estop") in codes  # the fake's e-stop: called on it
    lost = next(f for f in outcome.faults if f.code == 801)
    estop = next(f for f in outcome.faults if f.source == "estop")
    assert estop.time == lost.time  # e-stopped in the same instant, before the backend advanced again
    assert lost.time - 100.0 == pytest.approx(2.0 + 0.6, abs=1e-6)  # 0.5 s after the last, at the next tick
    assert backend.calls[-1] == "stop" and "Top/Work" in outcome.stopped_running


def test_a_pause_holds_the_tree_and_the_resume_continues_it(registry, machine):
    backend = fake_backend(machine)
    supervisor = Scripted(backend, {0.0: Kind.PAUSE}, heartbeat=False)
    root = build(registry, machine, backend)
    real_hold = supervisor.hold
    resumed = []

    def hold(machine_now):  # resume after 3 s of wall time held
        if supervisor.idled >= 3.0 and not resumed:
            resumed.append(machine_now)
            supervisor.sequence += 1
            supervisor.link.receive(msg(Kind.RESUME, supervisor.sequence), at=supervisor.wall.t)
        return real_hold(machine_now)

    supervisor.hold = hold
    outcome = run_tree(root, backend, RunSettings(10, 60), handle_signals=False, supervisor=supervisor)
    assert outcome.status == "success" and outcome.ticks == 50
    assert supervisor.idled == pytest.approx(3.0, abs=0.05)  # the fake backend is a simulator: its clock waited
    assert outcome.machine_s == pytest.approx(5.0)
    (pause,) = supervisor.link.report()["pauses"]
    assert pause["start_machine_s"] == pause["end_machine_s"] == 100.0 and pause["wall_s"] == pytest.approx(3.0,
                                                                                                            abs=0.05)


def test_a_real_machine_pauses_with_its_time_running_and_its_valves_told_neutral(registry, machine):
    backend = fake_backend(machine)
    backend.realtime = True
    supervisor = Scripted(backend, {0.0: Kind.PAUSE, 2.0: Kind.RESUME}, heartbeat=False)
    outcome = run_tree(build(registry, machine, backend), backend, RunSettings(10, 60), handle_signals=False,
                       supervisor=supervisor)
    assert outcome.status == "success" and outcome.ticks == 50
    assert outcome.machine_s == pytest.approx(5.0 + 2.0, abs=1e-6)  # the 2 s held, in machine time
    assert backend.calls.count("command") == 1  # the neutral command as the hold began


# ----------------------------------------------------------------------------- the commands


def test_the_commands_speak_to_a_run_and_say_when_there_is_none(tmp_path, capsys):
    from earthcut.executive.cli import main

    assert main(["stop", str(tmp_path)]) == 2
    assert "no operator.json" in capsys.readouterr().err
    station = OperatorStation(LinkSettings(heartbeat_timeout_s=0.5), tmp_path)
    try:
        assert main(["operator", str(tmp_path), "--duration", "0.3"]) == 0
        assert station.link.accepted["heartbeat"] >= 2
        assert main(["pause", str(tmp_path)]) == 0 and station.link.pause_wanted
        assert "PAUSE acknowledged" in capsys.readouterr().out
        assert main(["resume-run", str(tmp_path)]) == 0 and not station.link.pause_wanted
        assert main(["stop", str(tmp_path)]) == 0
        assert station.check(1.0).code == 800
    finally:
        station.close()
    assert main(["stop", str(tmp_path)]) == 2  # the run ended: said so, not waited for
    assert "has ended" in capsys.readouterr().err
