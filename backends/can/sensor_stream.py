"""The emulator's sensor stream between processes: LiDAR revolutions, stereo pairs and the truth side channel.

One TCP connection on 127.0.0.1 (the emulator listens, the backend connects). Every
message, either way, is

    4 bytes  big-endian length H of the header
    H bytes  UTF-8 JSON header: {"kind": ..., ..., "arrays": [[name, dtype, shape], ...]}
    payload  the arrays' bytes, C order, one after the other as listed

Kinds: emulator -> backend ``scan`` (``sensor``, ``time``; array ``points`` float32 (N, 3),
sensor frame), ``stereo`` (``time``, ``intrinsics``, ``baseline``; ``left``, ``right``
uint8 (H, W); or ``"none": true``), ``truth`` (``time``, ``base``, ``moving_base``,
``bucket_soil``, ``grid``; ``q``, ``q_rate``, ``pressures`` and, when asked for, ``heights``);
backend -> emulator ``stereo?`` and ``truth?`` (``"terrain": bool``). The emulator answers
requests between its steps, on its own thread (the simulator is never touched
concurrently); a stereo pair is taken there and rendered from a copy on the camera's own
thread, so the emulated machine does not pause for it. The true joint state is also pushed
unasked (``truth`` with ``"pushed": true``, no terrain) every :data:`TRUTH_PERIOD_S` of machine
time: the executive records it after every tick for the report (its tracking error), and a round
trip each tick cost it ~11 ms of a 100 ms tick (the answer waits for the emulator's next step);
the pushed state is at most that period (and the loopback's latency) old.
The truth is for the report only (the backend's ``ground_truth()`` / ``true_state()``).
"""

from __future__ import annotations

import json
import queue
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from earthcut.backends.base import GroundTruth
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.model.messages import CameraIntrinsics, MachineState

from .sensor_link import RawScan, RawStereo

DEFAULT_PORT = 29537
#: machine time between two pushed true states: how old the report's truth may be (a fifth of a tick)
TRUTH_PERIOD_S = 0.02
_LEN = struct.Struct(">I")


def send_message(sock: socket.socket, header: dict[str, Any], arrays: dict[str, np.ndarray] | None = None,
                 lock: threading.Lock | None = None) -> None:
    arrays = arrays or {}
    header = {**header, "arrays": [[k, str(a.dtype), list(a.shape)] for k, a in arrays.items()]}
    head = json.dumps(header).encode()
    blob = b"".join([_LEN.pack(len(head)), head, *(np.ascontiguousarray(a).tobytes() for a in arrays.values())])
    if lock is None:
        sock.sendall(blob)
    else:
        with lock:
            sock.sendall(blob)


def _read_exact(sock: socket.socket, n: int) -> bytes:
    chunks, left = [], n
    while left:
        chunk = sock.recv(min(left, 1 << 20))
        if not chunk:
            raise ConnectionError("sensor stream closed")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def read_message(sock: socket.socket) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    (size,) = _LEN.unpack(_read_exact(sock, 4))
    header = json.loads(_read_exact(sock, size))
    arrays = {}
    for name, dtype, shape in header.pop("arrays", []):
        count = int(np.prod(shape)) if shape else 1
        data = _read_exact(sock, count * np.dtype(dtype).itemsize)
        arrays[name] = np.frombuffer(data, dtype=dtype).reshape(shape).copy()
    return header, arrays


# ---------------------------------------------------------------------------------------------- emulator's side


class SensorStreamServer:
    """Serves one backend at a time; :meth:`publish` and :meth:`service` are called from the emulator's thread."""

    def __init__(self, sim: Any, host: str = "127.0.0.1", port: int = DEFAULT_PORT):
        if host not in ("127.0.0.1", "::1", "localhost"):
            raise ValueError(f"the sensor stream binds the loopback interface only, not {host!r}")
        self.sim = sim
        self._listener = socket.create_server((host, port))
        self.host, self.port = self._listener.getsockname()[:2]
        self._client: socket.socket | None = None
        self._lock = threading.Lock()
        self._requests: queue.Queue[tuple[socket.socket, dict[str, Any]]] = queue.Queue()
        self._pushed_at: float | None = None  # machine time of the last pushed truth
        self._camera = ThreadPoolExecutor(max_workers=1, thread_name_prefix="earthcut-emulated-camera")
        threading.Thread(target=self._accept, name="earthcut-sensor-stream", daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = client
            threading.Thread(target=self._read, args=(client,), daemon=True).start()

    def _read(self, client: socket.socket) -> None:
        try:
            while True:
                header, _ = read_message(client)
                self._requests.put((client, header))
        except (ConnectionError, OSError, ValueError):
            if self._client is client:
                self._client = None

    def publish(self, scan: RawScan) -> None:
        client = self._client
        if client is None:
            return
        try:
            send_message(client, {"kind": "scan", "sensor": scan.sensor, "time": scan.time},
                         {"points": scan.points.astype(np.float32)}, self._lock)
        except OSError:
            self._client = None

    def publish_truth(self) -> None:
        """Push the true joint state, when :data:`TRUTH_PERIOD_S` of machine time has passed since the last."""
        client = self._client
        if client is None:
            return
        now = float(self.sim.true_state().time)
        if self._pushed_at is not None and now < self._pushed_at + TRUTH_PERIOD_S - 1e-9:
            return
        self._pushed_at = now
        try:
            self._truth(client, False, pushed=True)
        except OSError:
            self._client = None

    def service(self) -> None:
        """Answer the requests that came in since the last call."""
        while True:
            try:
                client, header = self._requests.get_nowait()
            except queue.Empty:
                return
            try:
                if header.get("kind") == "stereo?":
                    self._stereo(client)
                elif header.get("kind") == "truth?":
                    self._truth(client, bool(header.get("terrain")))
            except OSError:
                pass

    def _stereo(self, client: socket.socket) -> None:
        """The pair is taken now and rendered on the camera's own thread: the machine does not pause for it."""
        render = self.sim.stereo_snapshot()
        if render is None:
            send_message(client, {"kind": "stereo", "none": True}, None, self._lock)
            return
        self._camera.submit(self._send_stereo, client, render)

    def _send_stereo(self, client: socket.socket, render: Any) -> None:
        pair = render()
        k = pair.intrinsics
        try:
            send_message(client, {"kind": "stereo", "time": pair.time, "baseline": pair.baseline,
                                  "intrinsics": [k.width, k.height, k.fx, k.fy, k.cx, k.cy]},
                         {"left": pair.left, "right": pair.right}, self._lock)
        except OSError:
            pass

    def _truth(self, client: socket.socket, terrain: bool, pushed: bool = False) -> None:
        state = self.sim.true_state()
        b = state.base
        header: dict[str, Any] = {"kind": "truth", "time": state.time, "base": [b.x, b.y, b.z, b.yaw],
                                  "moving_base": bool(state.moving_base), "pushed": pushed}
        arrays = {"q": state.q, "q_rate": state.q_rate, "pressures": state.pressures}
        if terrain:
            truth = self.sim.ground_truth()
            g = truth.grid
            header.update(bucket_soil=truth.bucket_soil, grid=[list(g.origin), g.cell, list(g.shape)])
            arrays["heights"] = truth.heights
        send_message(client, header, arrays, self._lock)

    def close(self) -> None:
        self._camera.shutdown(wait=False, cancel_futures=True)
        for s in (self._client, self._listener):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass


# ---------------------------------------------------------------------------------------------- backend's side


class ClockOffset:
    """The emulator's machine time -> the backend's, from when its time-stamped messages arrive.

    A sensor driver on a machine stamps in the machine's (PTP-synchronised) time; the
    emulator's simulator has a clock of its own. Each scan is sent as its revolution ends,
    so ``arrival - stamp`` is the offset plus the transport's latency: the offset follows
    the smallest such difference at once and drifts up slowly (an emulator that falls
    behind the wall clock).
    """

    def __init__(self, clock: Callable[[], float]):
        self.clock = clock
        self.offset: float | None = None

    def seen(self, stamp: float) -> None:
        d = self.clock() - stamp
        self.offset = d if self.offset is None or d < self.offset else self.offset + 0.1 * (d - self.offset)

    def __call__(self, stamp: float) -> float:
        return stamp + (self.offset or 0.0)


class StreamSensors:
    """The backend's :class:`~.sensor_link.SensorSource` and truth source over the stream.

    Times in what it returns are the backend's (``clock``), mapped by :class:`ClockOffset`.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, connect_timeout: float = 10.0,
                 request_timeout: float = 5.0, clock: Callable[[], float] = time.monotonic):
        self.to_local = ClockOffset(clock)
        deadline = time.monotonic() + connect_timeout
        while True:
            try:
                self._sock = socket.create_connection((host, port), timeout=1.0)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        self._sock.settimeout(None)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._timeout = request_timeout
        self._scans: deque[RawScan] = deque(maxlen=64)
        self._answers: queue.Queue[tuple[dict[str, Any], dict[str, np.ndarray]]] = queue.Queue()
        #: the latest true state the emulator pushed (header, arrays); replaced whole by the reader thread
        self._pushed_truth: tuple[dict[str, Any], dict[str, np.ndarray]] | None = None
        self._send_lock, self._request_lock = threading.Lock(), threading.Lock()
        self.connected = True
        threading.Thread(target=self._read, name="earthcut-sensor-client", daemon=True).start()

    def _read(self) -> None:
        try:
            while True:
                header, arrays = read_message(self._sock)
                if header["kind"] == "scan":
                    stamp = float(header["time"])
                    self.to_local.seen(stamp)
                    self._scans.append(RawScan(header["sensor"], self.to_local(stamp),
                                               arrays["points"].astype(np.float64)))
                elif header["kind"] == "truth" and header.get("pushed"):
                    self._pushed_truth = (header, arrays)
                else:
                    self._answers.put((header, arrays))
        except (ConnectionError, OSError, ValueError):
            self.connected = False

    def _ask(self, header: dict[str, Any]) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
        if not self.connected:
            return None
        with self._request_lock:
            try:
                send_message(self._sock, header, None, self._send_lock)
                return self._answers.get(timeout=self._timeout)
            except (OSError, queue.Empty):
                return None

    def scans(self) -> list[RawScan]:
        out = []
        while self._scans:
            out.append(self._scans.popleft())
        return out

    def capture_stereo(self) -> RawStereo | None:
        answer = self._ask({"kind": "stereo?"})
        if answer is None or answer[0].get("none"):
            return None
        header, arrays = answer
        w, h, fx, fy, cx, cy = header["intrinsics"]
        return RawStereo(self.to_local(float(header["time"])), arrays["left"], arrays["right"],
                         CameraIntrinsics(int(w), int(h), fx, fy, cx, cy), float(header["baseline"]))

    def _state(self, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> MachineState:
        x, y, z, yaw = header["base"]
        return MachineState(time=self.to_local(float(header["time"])), q=arrays["q"], q_rate=arrays["q_rate"],
                            pressures=arrays["pressures"], base=BasePose(x, y, z, yaw),
                            moving_base=bool(header["moving_base"]))

    def true_state(self) -> MachineState | None:
        """The latest true state the emulator pushed (no round trip); asked for until one has come."""
        pushed = self._pushed_truth
        if pushed is not None:
            return self._state(*pushed)
        answer = self._ask({"kind": "truth?", "terrain": False})
        return None if answer is None else self._state(*answer)

    def ground_truth(self) -> GroundTruth | None:
        answer = self._ask({"kind": "truth?", "terrain": True})
        if answer is None:
            return None
        header, arrays = answer
        origin, cell, shape = header["grid"]
        grid = GridSpec((float(origin[0]), float(origin[1])), float(cell), (int(shape[0]), int(shape[1])))
        return GroundTruth(time=self.to_local(float(header["time"])), grid=grid, heights=arrays["heights"],
                           state=self._state(header, arrays), bucket_soil=float(header["bucket_soil"]))

    def close(self) -> None:
        self.connected = False
        try:
            self._sock.close()
        except OSError:
            pass
