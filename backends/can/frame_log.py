"""Every frame of a run, logged beside the report; and a log replayed through the decoder.

The log is a python-can file (``.blf`` by default, ``.asc`` too) of every frame the
backend received (``is_rx``) and sent, stamped with *machine* time, so a replay lines
up with the run's report. :func:`replay` feeds a log's received frames, in order, to the
same checks and :class:`~.state_decoder.StateDecoder` the live backend uses.
"""

from __future__ import annotations

from pathlib import Path

import can

from earthcut.model.kinematics import ArmKinematics
from earthcut.model.messages import MachineState

from .codec import AliveCounter, Codec, FrameError
from .protocol import SENSOR_FRAMES
from .state_decoder import StateDecoder

#: id of the log's first frame, at machine time 0 (not a protocol frame; never on the bus)
TIME_ORIGIN_ID = 0x1FFFFFFF


class FrameLog:
    """Writes frames to a log file as they pass (closed by :meth:`close`)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = can.Logger(str(self.path))
        self.frames = 0
        # BLF and ASC writers keep times relative to the first frame and store that one's coarsely (ms or
        # worse): a marker at machine time 0 makes every later stamp exact
        self._writer.on_message_received(can.Message(timestamp=0.0, arbitration_id=TIME_ORIGIN_ID, is_extended_id=True,
                                                     data=b"earthcut", is_rx=False, channel=1))

    def write(self, msg: can.Message, now: float, rx: bool) -> None:
        self._writer.on_message_received(can.Message(
            timestamp=now, arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
            is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=msg.data, is_rx=rx, channel=1))
        self.frames += 1

    def close(self) -> None:
        try:
            self._writer.stop()
        except Exception:  # noqa: BLE001 - closing a log must not stop the machine from stopping
            pass


def read_log(path: str | Path):
    """The frames of a log file, in order (python-can's LogReader; ``.asc`` with absolute timestamps)."""
    path = Path(path)
    kwargs = {"relative_timestamp": False} if path.suffix.lower() == ".asc" else {}
    return can.LogReader(str(path), **kwargs)


def replay(path: str | Path, kin: ArmKinematics, codec: Codec | None = None) -> tuple[dict[float, MachineState], int]:
    """Decoded states at the end of each time stamp of a log's received frames, and the frames rejected.

    Keys are machine times rounded to the microsecond.
    """
    codec = codec or Codec()
    decoder, alive = StateDecoder(kin), AliveCounter()
    states: dict[float, MachineState] = {}
    rejected = 0
    group: float | None = None
    for msg in read_log(path):
        if not msg.is_rx or msg.is_error_frame:
            continue
        name = codec.name_of(msg.arbitration_id)
        if name not in SENSOR_FRAMES:
            continue
        t = round(float(msg.timestamp), 6)
        if group is not None and t != group and (state := decoder.state()) is not None:
            states[group] = state
        group = t
        try:
            _, values, counter = codec.decode(msg)
            if not alive.accept(msg.arbitration_id, counter):
                raise FrameError("bad_counter", str(name))
        except FrameError:
            rejected += 1
            continue
        decoder.update(str(name), values, t)
    if group is not None and (state := decoder.state()) is not None:
        states[group] = state
    return states, rejected
