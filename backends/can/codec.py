"""Frames of earthcut's CAN protocol: encode and decode with alive counter, CRC and range checks.

The frame set is ``earthcut.dbc`` (loaded with cantools; docs/can-protocol.md). Every
frame carries, in the same place, a 4-bit alive counter (bits 52-55) and a CRC-8
SAE J1850 (byte 7) computed over the 29-bit frame id (4 bytes, little-endian) followed
by bytes 0-6 — the AUTOSAR E2E idea of a data id: a frame copied under another id fails
its CRC. cantools' ``decode`` does not range-check; :meth:`Codec.decode` does, against
the DBC's ``[min|max]`` of every signal.

A frame that fails a check raises :class:`FrameError` with one of :data:`REJECTIONS`;
the alive counter is checked by the receiver (:class:`AliveCounter`), which keeps the
last counter per id.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import can
import cantools
from crccheck.crc import Crc8SaeJ1850

from .config import BITRATE  # the bus's bit rate, beside the settings that default to it

DBC_PATH = Path(__file__).with_name("earthcut.dbc")

#: why a frame was rejected (stable names, for counters and fault messages)
REJECTIONS = ("unknown_id", "not_extended", "bad_length", "bad_crc", "bad_counter", "out_of_range", "both_ports")

#: counter advance accepted between two frames of one id (1: none lost; 2: one lost)
MAX_COUNTER_STEP = 2


class FrameError(ValueError):
    """A frame that must not be used; ``reason`` is one of :data:`REJECTIONS`."""

    def __init__(self, reason: str, name: str, detail: str = ""):
        super().__init__(f"{name}: {reason}{': ' + detail if detail else ''}")
        self.reason = reason
        self.name = name


def crc8(frame_id: int, data: bytes | bytearray) -> int:
    """CRC-8 SAE J1850 of the id (4 bytes little-endian) and ``data``."""
    return Crc8SaeJ1850.calc(frame_id.to_bytes(4, "little") + bytes(data))


@dataclass(frozen=True)
class FrameSpec:
    """One frame of the protocol: id, period, and the limits its signals are checked against."""

    name: str
    frame_id: int
    period: float  # s (GenMsgCycleTime)
    signals: tuple[str, ...]  # payload signals (without Counter and CRC)
    limits: tuple[tuple[str, float, float], ...]  # (signal, min, max)


class Codec:
    """Encode and decode the protocol's frames (one instance per bus user)."""

    def __init__(self, dbc: str | Path = DBC_PATH):
        self.db = cantools.database.load_file(str(dbc))
        self.specs: dict[str, FrameSpec] = {}
        self._by_id: dict[int, tuple[FrameSpec, cantools.database.Message]] = {}
        self._messages: dict[str, cantools.database.Message] = {}
        for m in self.db.messages:
            payload = tuple(s.name for s in m.signals if s.name not in ("Counter", "CRC"))
            limits = tuple((s.name, float(s.minimum), float(s.maximum)) for s in m.signals
                           if s.name in payload and s.minimum is not None and s.maximum is not None)
            spec = FrameSpec(m.name, m.frame_id, (m.cycle_time or 0) / 1000.0, payload, limits)
            self.specs[m.name] = spec
            self._by_id[m.frame_id] = (spec, m)
            self._messages[m.name] = m

    def frame_id(self, name: str) -> int:
        return self.specs[name].frame_id

    def name_of(self, frame_id: int) -> str | None:
        entry = self._by_id.get(frame_id)
        return entry[0].name if entry else None

    # ------------------------------------------------------------------ encode

    def encode_data(self, name: str, signals: dict[str, float], counter: int) -> bytearray:
        """Payload bytes with counter and CRC; values outside the DBC's limits raise (``strict``)."""
        m = self._messages[name]
        data = bytearray(m.encode({**signals, "Counter": counter & 0xF, "CRC": 0}, strict=True))
        data[7] = crc8(m.frame_id, data[:7])
        return data

    def encode(self, name: str, signals: dict[str, float], counter: int, timestamp: float = 0.0) -> can.Message:
        return can.Message(arbitration_id=self._messages[name].frame_id, is_extended_id=True,
                           data=self.encode_data(name, signals, counter), timestamp=timestamp)

    # ------------------------------------------------------------------ decode

    def check(self, msg: can.Message) -> FrameSpec:
        """The frame's spec after the id, length and CRC checks (no decoding)."""
        entry = self._by_id.get(msg.arbitration_id)
        if entry is None:
            raise FrameError("unknown_id", f"0x{msg.arbitration_id:08x}")
        spec, _ = entry
        if not msg.is_extended_id:
            raise FrameError("not_extended", spec.name)
        data = msg.data
        if len(data) != 8 or msg.dlc != 8:
            raise FrameError("bad_length", spec.name, f"{len(data)} bytes")
        if crc8(spec.frame_id, data[:7]) != data[7]:
            raise FrameError("bad_crc", spec.name)
        return spec

    def decode(self, msg: can.Message) -> tuple[FrameSpec, dict[str, float], int]:
        """(spec, physical signal values, alive counter) of a frame that passes every stateless check."""
        spec = self.check(msg)
        values = self._by_id[spec.frame_id][1].decode(bytes(msg.data), decode_choices=False)
        for signal, lo, hi in spec.limits:
            v = values[signal]
            if not lo <= v <= hi:
                raise FrameError("out_of_range", spec.name, f"{signal}={v} outside [{lo}, {hi}]")
        return spec, values, int(values["Counter"])


class AliveCounter:
    """Per-id alive counter check: each frame's counter must advance by 1 to :data:`MAX_COUNTER_STEP` (mod 16).

    A repeated counter (a frozen sender) or a jump (frames lost) rejects the frame; the
    counter seen is kept, so the frame after a lost one is accepted again.
    """

    def __init__(self) -> None:
        self._last: dict[int, int] = {}

    def reset(self) -> None:
        self._last.clear()

    def accept(self, frame_id: int, counter: int) -> bool:
        last = self._last.get(frame_id)
        self._last[frame_id] = counter
        return last is None or 1 <= (counter - last) % 16 <= MAX_COUNTER_STEP


def frame_bits(data_bytes: int, stuffing: str = "worst") -> int:
    """Bits on the wire of one extended (29-bit id) data frame, with stuff bits ("none" | "typical" | "worst").

    54 + 8n bits from SOF to the end of the CRC are subject to bit stuffing (one stuff
    bit after five equal bits: at most one per four after the first); CRC delimiter, ACK,
    EOF and interframe space add 13. "typical" takes one stuff bit per ten bits, what
    random payloads average.
    """
    stuffed = 54 + 8 * data_bytes
    extra = {"none": 0, "typical": stuffed // 10, "worst": (stuffed - 1) // 4}[stuffing]
    return stuffed + 13 + extra


def bus_load(codec: Codec, bitrate: int = BITRATE, stuffing: str = "worst") -> float:
    """Share of the bus the protocol's cyclic frames take at their DBC cycle times."""
    bits = sum(frame_bits(8, stuffing) / spec.period for spec in codec.specs.values() if spec.period > 0)
    return bits / bitrate
