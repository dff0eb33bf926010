"""Fault injection on the emulator's side of the bus: what can go wrong between a machine and the executive.

Each :class:`Injection` acts on frames, by name, over a window of machine time:

* ``drop`` — frames are not sent (``probability`` of each; 1: all);
* ``freeze`` — the last frame sent before the window is sent again, unchanged (a
  sender stuck in a loop: its alive counter stops);
* ``corrupt`` — one payload bit flipped (the CRC no longer matches);
* ``delay`` — frames held back ``delay_s`` and then sent (late data);
* ``out_of_range`` — a signal set beyond its DBC limits, CRC and counter valid (a faulty sensor);
* ``dead_sensor`` — all frames of the named sensor's frames stop for good;
* ``bus_off`` — the emulator's node leaves the bus: it sends and receives nothing.

``direction`` says which way: ``tx`` the frames the machine sends (sensors, status),
``rx`` the frames the controller receives (the executive's commands, heartbeat). The
emulator never reports what it injected: detection is the backend's job, from what
arrives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import can
import numpy as np

from .codec import Codec, crc8

Kind = Literal["drop", "freeze", "corrupt", "delay", "out_of_range", "dead_sensor", "bus_off"]


@dataclass(frozen=True)
class Injection:
    kind: Kind
    frames: tuple[str, ...] = ()  # frame names; empty: every frame in that direction
    at_s: float = 0.0  # machine time the fault starts
    duration_s: float = math.inf
    direction: Literal["tx", "rx"] = "tx"
    probability: float = 1.0  # drop
    delay_s: float = 0.2  # delay

    def active(self, now: float) -> bool:
        return self.at_s - 1e-9 <= now < self.at_s + self.duration_s - 1e-9

    def applies(self, name: str | None, direction: str) -> bool:
        return direction == self.direction and (not self.frames or name in self.frames)


@dataclass
class Injector:
    """Applies a list of injections to frames as they pass (see the module docstring)."""

    codec: Codec
    injections: list[Injection] = field(default_factory=list)
    seed: int = 0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._last: dict[int, can.Message] = {}
        self._held: list[tuple[float, str, can.Message]] = []

    def bus_off(self, now: float) -> bool:
        return any(i.kind == "bus_off" and i.active(now) for i in self.injections)

    def filter(self, msg: can.Message, now: float, direction: Literal["tx", "rx"]) -> list[can.Message]:
        """The frames to pass on now in place of ``msg`` (none, itself, or an altered copy)."""
        name = self.codec.name_of(msg.arbitration_id)
        for inj in self.injections:
            if not (inj.active(now) and inj.applies(name, direction)) or inj.kind == "bus_off":
                continue
            if inj.kind in ("dead_sensor",) or (inj.kind == "drop" and self._rng.random() < inj.probability):
                return []
            if inj.kind == "freeze":
                frozen = self._last.get(msg.arbitration_id)
                return [self._copy(frozen, now)] if frozen is not None else []
            if inj.kind == "corrupt":
                msg = self._copy(msg, now)
                msg.data[int(self._rng.integers(0, 7))] ^= 1 << int(self._rng.integers(0, 8))
                return [msg]
            if inj.kind == "out_of_range":
                return [self._out_of_range(msg, now, name)]
            if inj.kind == "delay":
                self._held.append((now + inj.delay_s, direction, msg))
                return []
        self._last[msg.arbitration_id] = msg
        return [msg]

    def released(self, now: float, direction: str) -> list[can.Message]:
        """Delayed frames of one direction whose time has come."""
        due = [m for t, d, m in self._held if d == direction and t <= now + 1e-9]
        self._held = [(t, d, m) for t, d, m in self._held if d != direction or t > now + 1e-9]
        return due

    @staticmethod
    def _copy(msg: can.Message, now: float) -> can.Message:
        return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                           data=bytearray(msg.data), timestamp=now)

    def _out_of_range(self, msg: can.Message, now: float, name: str | None) -> can.Message:
        """The frame with its first signal that can exceed its limits set 5 % of its span beyond the maximum."""
        m = self.codec.db.get_message_by_frame_id(msg.arbitration_id)
        values = m.decode(bytes(msg.data), decode_choices=False)
        for s in m.signals:
            if s.name in ("Counter", "CRC") or s.maximum is None or s.minimum is None:
                continue
            raw_max = (2 ** (s.length - (1 if s.is_signed else 0)) - 1) * s.scale + s.offset
            beyond = min(s.maximum + 0.05 * (s.maximum - s.minimum), raw_max)
            if beyond > s.maximum + abs(s.scale) / 2:
                values[s.name] = beyond
                break
        data = bytearray(m.encode(values, strict=False))
        data[7] = crc8(m.frame_id, data[:7])
        return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=True, data=data, timestamp=now)
