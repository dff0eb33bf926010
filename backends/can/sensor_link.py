"""Sensors that are not on CAN — the LiDARs and the stereo camera — and the simulator's truth side channel.

On a machine the LiDARs and the camera stream over Ethernet through their own drivers;
the backend needs only what :class:`SensorSource` gives: completed revolutions (points
in the sensor frame, the sensor's name, the machine time of the revolution's end) and,
on request, a rectified stereo pair. The backend itself places them in the site frame
from the configuration it decoded off the bus at that time, as it would on a machine.

:class:`LoopbackSensors` is the in-process stream between the emulator and the backend
(a queue of scans, a request callback for stereo pairs). :class:`TruthChannel` hands the
simulator's true state and terrain to the report — never to plugins: the backend exposes
it only through ``ground_truth()`` and ``true_state()``, which the executive keeps for
evaluation.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from earthcut.model.messages import CameraIntrinsics, MachineState

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RawScan:
    """One LiDAR revolution as the sensor's driver delivers it."""

    sensor: str
    time: float  # machine time of the revolution's end [s]
    points: FloatArray  # (N, 3) sensor frame [m]


@dataclass(frozen=True)
class RawStereo:
    """One rectified stereo pair as the camera's driver delivers it."""

    time: float
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    intrinsics: CameraIntrinsics
    baseline: float


class SensorSource(Protocol):
    def scans(self) -> list[RawScan]: ...
    def capture_stereo(self) -> RawStereo | None: ...


class TruthSource(Protocol):
    def ground_truth(self): ...
    def true_state(self) -> MachineState | None: ...


class LoopbackSensors:
    """In-process sensor stream: the emulator pushes scans, the backend pulls them; stereo through a callback."""

    def __init__(self, stereo: Callable[[], RawStereo | None] | None = None, max_scans: int = 64):
        self._scans: deque[RawScan] = deque(maxlen=max_scans)  # a slow reader loses the oldest, never blocks
        self._lock = threading.Lock()
        self._stereo = stereo

    def push_scan(self, scan: RawScan) -> None:
        with self._lock:
            self._scans.append(scan)

    def scans(self) -> list[RawScan]:
        with self._lock:
            out = list(self._scans)
            self._scans.clear()
        return out

    def capture_stereo(self) -> RawStereo | None:
        return self._stereo() if self._stereo is not None else None


class NoSensors:
    """No LiDAR or camera connected (the bus alone)."""

    def scans(self) -> list[RawScan]:
        return []

    def capture_stereo(self) -> RawStereo | None:
        return None


class TruthChannel:
    """The simulator's truth for the report, from an object with ``ground_truth()`` and ``true_state()``."""

    def __init__(self, source: object):
        self._source = source

    def ground_truth(self):
        return self._source.ground_truth()  # type: ignore[attr-defined]

    def true_state(self) -> MachineState | None:
        return self._source.true_state()  # type: ignore[attr-defined]
