"""The operator station: a remote all-stop, pause and resume over UDP on the loopback (docs/site-safety.md).

A run whose mission has ``executive.operator_station`` listens on ``127.0.0.1:<port>`` for
datagrams of the protocol below, and writes where it listens into ``operator.json`` in its
run folder (``earthcut stop RUN``, ``earthcut pause RUN``, ``earthcut resume-run RUN`` and
``earthcut operator RUN`` read it). With ``heartbeat: true`` (the default) the run needs a
valid heartbeat at least every ``heartbeat_timeout_s`` of wall time: it does not start moving
before the first one, and its loss stops the machine like any stopping fault (valves
neutral, the backend's e-stop latched), fault 801 in ``report.json``.

Protocol, version 1: one 28-byte datagram, big-endian, a message per datagram::

    offset size field
    0      4    magic     b"ECOS"
    4      1    version   1
    5      1    kind      1 HEARTBEAT, 2 STOP, 3 PAUSE, 4 RESUME; an answer (ACK) has 0x80 added
    6      1    state     in an ACK: the run's state (STATE_*); 0 in a request
    7      1    reserved  0
    8      8    run       the run's token from operator.json (a datagram for another run is ignored)
    16     4    sender    a number the sending process picks at random and keeps
    20     4    sequence  per sender, strictly increasing; an ACK echoes the request's
    24     4    crc       CRC-32 (zlib.crc32, IEEE 802.3) over bytes 0-23

A datagram of another length, magic, version or kind, with a bad CRC, for another run, or
with a sequence not above the last one accepted from its sender (a replay, a duplicate, one
overtaken) is ignored and counted. Every accepted request is answered with an ACK to the
address it came from, at once, by the receiving thread: the ACK says the run heard it, not
that the loop has acted (it acts at its next check, at most one tick later).

Timing logic takes an injected wall clock (:class:`OperatorLink` has no socket; tests drive it
with their own clock); the socket thread (:class:`OperatorReceiver`) stamps each datagram
with that clock as it arrives.
"""

from __future__ import annotations

import enum
import json
import os
import secrets
import socket
import struct
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from earthcut.model.messages import Fault, FaultSeverity

MAGIC = b"ECOS"
VERSION = 1
_FORMAT = struct.Struct(">4sBBBBQII")  # magic, version, kind, state, reserved, run, sender, sequence
SIZE = _FORMAT.size + 4  # + CRC-32
ACK = 0x80
HOST = "127.0.0.1"
#: the run folder's file saying where its operator station listens
FILE_NAME = "operator.json"
#: the fault source the report gives the operator station's faults
SOURCE = "operator_station"


class Kind(enum.IntEnum):
    HEARTBEAT = 1
    STOP = 2
    PAUSE = 3
    RESUME = 4


class State(enum.IntEnum):
    """What the run is doing, as an ACK says."""

    WAITING = 1  #: waiting for the first heartbeat: the machine has not moved yet
    RUNNING = 2
    PAUSING = 3  #: paused asked for; the action under way is being finished
    PAUSED = 4  #: holding at a quiet point, valves neutral
    STOPPED = 5  #: stopped (a STOP, a lost heartbeat): latched until the run ends


class OperatorFault(enum.IntEnum):
    """The operator station's fault codes (``report.json``'s ``faults``; docs/reliability.md): the executive's 800s."""

    REMOTE_STOP = 800  #: a STOP from an operator station (``earthcut stop RUN``)
    HEARTBEAT_LOST = 801  #: no valid heartbeat within ``heartbeat_timeout_s``
    NOT_CONNECTED = 802  #: no first heartbeat within ``connect_timeout_s`` of the run's start
    LINK_FAILED = 803  #: the receiver's socket or thread failed: nothing could stop the machine from outside


class ProtocolError(ValueError):
    """A datagram that is not a valid message of this protocol: ``what`` (length, crc, magic, version, kind) and why."""

    def __init__(self, what: str, detail: str):
        super().__init__(f"{what}: {detail}")
        self.what = what


@dataclass(frozen=True)
class Message:
    kind: int  # a Kind, or a Kind + ACK
    run: int
    sender: int
    sequence: int
    state: int = 0

    def encode(self) -> bytes:
        head = _FORMAT.pack(MAGIC, VERSION, self.kind, self.state, 0, self.run, self.sender, self.sequence)
        return head + struct.pack(">I", zlib.crc32(head))


def decode(data: bytes) -> Message:
    """The message in ``data``; :class:`ProtocolError` if it is none (length, magic, version, CRC, kind)."""
    if len(data) != SIZE:
        raise ProtocolError("length", f"{len(data)} bytes, not {SIZE}")
    head, (crc,) = data[:-4], struct.unpack(">I", data[-4:])
    if zlib.crc32(head) != crc:
        raise ProtocolError("crc", "the CRC-32 does not match")
    magic, version, kind, state, _, run, sender, sequence = _FORMAT.unpack(head)
    if magic != MAGIC:
        raise ProtocolError("magic", repr(magic))
    if version != VERSION:
        raise ProtocolError("version", f"{version} (this is {VERSION})")
    if kind & ~ACK not in {k.value for k in Kind}:
        raise ProtocolError("kind", str(kind))
    return Message(kind, run, sender, sequence, state)


@dataclass(frozen=True)
class LinkSettings:
    """The mission's ``executive.operator_station`` as the link needs it."""

    port: int = 0
    heartbeat: bool = True
    heartbeat_timeout_s: float = 0.5
    connect_timeout_s: float = 30.0


@dataclass
class OperatorLink:
    """What the operator station asks of the run, from the messages accepted; no socket, an injected wall clock.

    :meth:`receive` takes each datagram with its arrival time; the run's loop calls :meth:`check`
    (a stop to make now, or None) and :meth:`hold` (whether to hold still now) every tick.
    """

    settings: LinkSettings
    run: int
    clock: Callable[[], float] = time.monotonic
    quiet: Callable[[], bool] = lambda: True  # whether the tree is at a quiet point (no task leaf running)
    started: float = field(init=False)
    last_heartbeat: float | None = field(init=False, default=None)
    stop_reason: tuple[OperatorFault, str] | None = field(init=False, default=None)
    pause_wanted: bool = field(init=False, default=False)
    holding: bool = field(init=False, default=False)
    fault: Fault | None = field(init=False, default=None)
    ignored: dict[str, int] = field(init=False, default_factory=dict)
    accepted: dict[str, int] = field(init=False, default_factory=dict)
    pauses: list[dict[str, Any]] = field(init=False, default_factory=list)
    _sequences: dict[int, int] = field(init=False, default_factory=dict)
    _lock: threading.Lock = field(init=False, default_factory=threading.Lock, repr=False)

    def __post_init__(self) -> None:
        self.started = self.clock()

    # -- from the socket (any thread)
    def receive(self, data: bytes, at: float | None = None) -> Message | None:
        """Take one datagram that arrived at ``at`` (default: now); the message if accepted, else None."""
        at = self.clock() if at is None else at
        try:
            message = decode(data)
        except ProtocolError as exc:
            self._count(self.ignored, exc.what)
            return None
        if message.kind & ACK:
            self._count(self.ignored, "ack")
            return None
        if message.run != self.run:
            self._count(self.ignored, "other_run")
            return None
        with self._lock:
            last = self._sequences.get(message.sender)
            if last is not None and message.sequence <= last:
                self._count(self.ignored, "replayed")
                return None
            self._sequences[message.sender] = message.sequence
            kind = Kind(message.kind)
            self._count(self.accepted, kind.name.lower())
            if kind == Kind.HEARTBEAT:
                self.last_heartbeat = at if self.last_heartbeat is None else max(self.last_heartbeat, at)
            elif kind == Kind.STOP:
                if self.stop_reason is None:
                    self.stop_reason = (OperatorFault.REMOTE_STOP, f"STOP from the operator station "
                                                                   f"(sender {message.sender:08x})")
            elif kind == Kind.PAUSE:
                self.pause_wanted = True
            elif kind == Kind.RESUME:
                self.pause_wanted = False
        return message

    def link_failed(self, why: str) -> None:
        with self._lock:
            if self.stop_reason is None:
                self.stop_reason = (OperatorFault.LINK_FAILED, f"the operator station's receiver failed: {why}")

    def state(self) -> State:
        if self.fault is not None or self.stop_reason is not None:
            return State.STOPPED
        if self.settings.heartbeat and self.last_heartbeat is None:
            return State.WAITING
        if self.holding:
            return State.PAUSED
        return State.PAUSING if self.pause_wanted else State.RUNNING

    # -- from the run's loop
    def check(self, machine_now: float) -> Fault | None:
        """A stop to make now (once: the fault, stamped ``machine_now``), or None."""
        if self.fault is not None:
            return None
        now = self.clock()
        with self._lock:
            reason = self.stop_reason
            settings = self.settings
            if reason is None and settings.heartbeat:
                if self.last_heartbeat is None:
                    if now - self.started > settings.connect_timeout_s:
                        reason = (OperatorFault.NOT_CONNECTED, f"no heartbeat from the operator station within "
                                                               f"{settings.connect_timeout_s:g} s of the start")
                elif now - self.last_heartbeat > settings.heartbeat_timeout_s:
                    reason = (OperatorFault.HEARTBEAT_LOST, f"heartbeat lost: none for "
                                                            f"{now - self.last_heartbeat:.3f} s (timeout "
                                                            f"{settings.heartbeat_timeout_s:g} s)")
            if reason is None:
                return None
            code, text = reason
            self.stop_reason = reason
            self.fault = Fault(int(code), SOURCE, f"[{int(code)} {code.name}] {text}", machine_now,
                               FaultSeverity.STOP)
            if self.holding and self.pauses and self.pauses[-1].get("end_machine_s") is None:
                self.pauses[-1]["ended_by"] = code.name
            return self.fault

    def hold(self, machine_now: float) -> bool:
        """Whether the loop holds still this tick (the tree not ticked): before the first heartbeat, or paused at a
        quiet point; a pause asked for mid-action takes effect at the first quiet tick."""
        with self._lock:
            if self.settings.heartbeat and self.last_heartbeat is None:
                return True
            wanted = self.pause_wanted
        if wanted and not self.holding and self.quiet():
            self.holding = True
            self.pauses.append({"start_machine_s": machine_now, "start_wall": self.clock(), "end_machine_s": None})
        elif not wanted and self.holding:
            self.holding = False
            pause = self.pauses[-1]
            pause["end_machine_s"] = machine_now
            pause["wall_s"] = self.clock() - pause.pop("start_wall")
        return self.holding

    def report(self) -> dict[str, Any]:
        pauses = [{k: v for k, v in p.items() if k != "start_wall"} for p in self.pauses]
        return {"port": self.settings.port, "heartbeat": self.settings.heartbeat,
                "heartbeat_timeout_s": self.settings.heartbeat_timeout_s,
                "accepted": dict(self.accepted), "ignored": dict(self.ignored), "pauses": pauses,
                "stopped": None if self.fault is None else self.fault.code}

    @staticmethod
    def _count(counts: dict[str, int], what: str) -> None:
        counts[what] = counts.get(what, 0) + 1


class OperatorReceiver:
    """The socket on the loopback and its thread: each datagram into the link, stamped as it arrives, and answered."""

    def __init__(self, link: OperatorLink, port: int = 0):
        self.link = link
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((HOST, port))
        except OSError:
            self.sock.close()
            raise
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        link.settings = LinkSettings(self.port, link.settings.heartbeat, link.settings.heartbeat_timeout_s,
                                     link.settings.connect_timeout_s)
        self._closing = threading.Event()
        self._arrived = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="operator-station", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        try:
            while not self._closing.is_set():
                try:
                    data, addr = self.sock.recvfrom(64)
                except TimeoutError:
                    continue
                except OSError as exc:
                    if self._closing.is_set():
                        return
                    if isinstance(exc, ConnectionRefusedError):  # an ACK's ICMP echo: a sender that went away
                        continue
                    raise
                message = self.link.receive(data, self.link.clock())
                if message is not None:
                    answer = Message(message.kind | ACK, message.run, message.sender, message.sequence,
                                     int(self.link.state()))
                    try:
                        self.sock.sendto(answer.encode(), addr)
                    except OSError:
                        pass  # the sender is gone: the run goes on
                    self._arrived.set()
        except Exception as exc:  # noqa: BLE001 - a receiver that died must stop the machine, not vanish
            self.link.link_failed(f"{type(exc).__name__}: {exc}")

    def alive(self) -> bool:
        return self._thread.is_alive() or self._closing.is_set()

    def wait(self, timeout: float) -> None:
        """Sleep up to ``timeout`` s of wall time, less when a message arrives."""
        self._arrived.wait(timeout)
        self._arrived.clear()

    def close(self) -> None:
        self._closing.set()
        self._thread.join(timeout=1.0)
        self.sock.close()


class OperatorStation:
    """The run's side as the tick loop sees it (``run_tree(..., supervisor=)``): the link and its receiver."""

    def __init__(self, settings: LinkSettings, folder: Path | None, *, clock: Callable[[], float] = time.monotonic,
                 quiet: Callable[[], bool] = lambda: True, run: int | None = None):
        self.link = OperatorLink(settings, secrets.randbits(63) + 1 if run is None else run, clock, quiet)
        self.receiver = OperatorReceiver(self.link, settings.port)
        self.folder = folder
        if folder is not None:
            write_run_file(folder, self.receiver.port, self.link.run, settings)

    @property
    def port(self) -> int:
        return self.receiver.port

    def check(self, machine_now: float) -> Fault | None:
        if not self.receiver.alive():
            self.link.link_failed("its thread ended")
        return self.link.check(machine_now)

    def hold(self, machine_now: float) -> bool:
        return self.link.hold(machine_now)

    def idle(self, seconds: float) -> None:
        """Wait while holding on a backend whose clock only moves when asked (a simulator)."""
        self.receiver.wait(seconds)

    def report(self) -> dict[str, Any]:
        return self.link.report()

    def close(self) -> None:
        self.receiver.close()
        if self.folder is not None:
            try:
                path = self.folder / FILE_NAME
                info = json.loads(path.read_text(encoding="utf-8"))
                info["ended"] = True
                path.write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
            except (OSError, ValueError):
                pass


# ----------------------------------------------------------------------------- the run folder's operator.json


def write_run_file(folder: Path, port: int, run: int, settings: LinkSettings) -> Path:
    """``operator.json``: where the run listens and its token (written to a temporary name, then renamed)."""
    path = folder / FILE_NAME
    info = {"protocol": VERSION, "host": HOST, "port": port, "run": f"{run:016x}", "pid": os.getpid(),
            "heartbeat": settings.heartbeat, "heartbeat_timeout_s": settings.heartbeat_timeout_s, "ended": False}
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class RunAddress:
    port: int
    run: int
    heartbeat: bool
    heartbeat_timeout_s: float
    ended: bool
    host: str = HOST


def read_run_file(folder: Path) -> RunAddress:
    """Where the run in ``folder`` listens; :class:`FileNotFoundError` or ValueError (with why) if it cannot be said."""
    path = Path(folder)
    if path.is_dir():
        path = path / FILE_NAME
    info = json.loads(path.read_text(encoding="utf-8"))
    if info.get("protocol") != VERSION:
        raise ValueError(f"{path}: protocol {info.get('protocol')!r}, not {VERSION}")
    return RunAddress(int(info["port"]), int(info["run"], 16), bool(info.get("heartbeat", True)),
                      float(info.get("heartbeat_timeout_s", 0.5)), bool(info.get("ended", False)),
                      str(info.get("host", HOST)))


# ----------------------------------------------------------------------------- the sending side


class OperatorSender:
    """An operator station's side: sends requests to a run and reads its answers."""

    def __init__(self, address: RunAddress, sender: int | None = None):
        self.address = address
        self.sender = secrets.randbits(32) if sender is None else sender
        self.sequence = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect((address.host, address.port))

    def send(self, kind: Kind) -> int:
        self.sequence += 1
        self.sock.send(Message(int(kind), self.address.run, self.sender, self.sequence).encode())
        return self.sequence

    def answer(self, sequence: int, timeout: float) -> State | None:
        """The run's state from its ACK of ``sequence``, or None if none came within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(64)
            except (TimeoutError, ConnectionRefusedError):
                if time.monotonic() >= deadline:
                    return None
                time.sleep(min(0.02, max(deadline - time.monotonic(), 0)))  # nobody listens (yet)
                continue
            except OSError:
                return None
            try:
                message = decode(data)
            except ProtocolError:
                continue
            if message.kind & ACK and message.sender == self.sender and message.sequence == sequence:
                try:
                    return State(message.state)
                except ValueError:
                    return None

    def request(self, kind: Kind, *, tries: int = 10, wait: float = 0.2) -> State | None:
        """Send ``kind`` until it is answered (each try a new sequence number); the run's state, or None."""
        for _ in range(tries):
            try:
                sequence = self.send(kind)
            except OSError:
                time.sleep(wait)
                continue
            state = self.answer(sequence, wait)
            if state is not None:
                return state
        return None

    def close(self) -> None:
        self.sock.close()
