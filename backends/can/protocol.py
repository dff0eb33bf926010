"""Names and states of the protocol's frames, shared by the backend and the emulator (docs/can-protocol.md)."""

from __future__ import annotations

import enum

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: pilot-port signals per valve-command frame, in actuator order (swing, boom, stick, bucket) x (port A, port B)
PILOT_SIGNALS = (("VALVE_CMD_2", "SwingLeft", "SwingRight"), ("VALVE_CMD_1", "BoomUp", "BoomDown"),
                 ("VALVE_CMD_1", "StickIn", "StickOut"), ("VALVE_CMD_2", "BucketCurl", "BucketDump"))
VALVE_FRAMES = ("VALVE_CMD_1", "VALVE_CMD_2")
#: pressure signals in (actuator, side) order (extend side, retract side) and the frame carrying each
PRESSURE_SIGNALS = ((("PRESSURE_3", "SwingLeft"), ("PRESSURE_3", "SwingRight")),
                    (("PRESSURE_1", "BoomHead"), ("PRESSURE_1", "BoomRod")),
                    (("PRESSURE_1", "StickHead"), ("PRESSURE_2", "StickRod")),
                    (("PRESSURE_2", "BucketHead"), ("PRESSURE_2", "BucketRod")))
PRESSURE_FRAMES = ("PRESSURE_1", "PRESSURE_2", "PRESSURE_3")
IMU_FRAMES = ("IMU_CABIN", "IMU_BOOM", "IMU_STICK", "IMU_BUCKET")
#: frames the machine sends (the executive's inputs)
SENSOR_FRAMES = ("VC_STATUS", *IMU_FRAMES, "SWING", "PRESSURE_1", "PRESSURE_2", "PRESSURE_3", "TRAVEL_STATUS",
                 "POSITION")
#: a pilot port counts as pressurised above this [bar] (both ports of one spool must never be)
PORT_ACTIVE_BAR = 1.0


class ExecState(enum.IntEnum):
    """HEARTBEAT.State: what the executive asks of the controller."""

    INIT = 0
    STANDBY = 1  #: valves neutral, not armed
    ARM_REQUEST = 2  #: please arm (needs STANDBY seen first and neutral commands)
    ACTIVE = 3  #: armed, commanding
    ESTOP = 4  #: cut the pilot supply


class VcState(enum.IntEnum):
    """VC_STATUS.State: the valve controller's state."""

    BOOT = 0
    STANDBY = 1
    ARMED = 2
    TIMEOUT = 3  #: no valid command or heartbeat in time: neutral, latched until re-armed
    FAULT = 4  #: a command that must not be executed (both ports of one spool): latched
    ESTOP = 5  #: pilot supply cut: latched until re-armed


class VcFault(enum.IntEnum):
    """VC_STATUS.FaultCode: why the controller is not armed (0: nothing wrong)."""

    NONE = 0
    COMMAND_TIMEOUT = 1
    HEARTBEAT_TIMEOUT = 2
    BAD_CRC = 3
    BAD_COUNTER = 4
    OUT_OF_RANGE = 5
    BOTH_PORTS = 6
    ESTOP_REQUEST = 7
    BAD_LENGTH = 8
    NOT_NEUTRAL_AT_ARMING = 9
    AUTO_ENABLE_OFF = 10
    MANUAL_OVERRIDE = 11


#: a rejection reason of the codec -> the controller's fault code
REJECTION_CODES = {"bad_crc": VcFault.BAD_CRC, "bad_counter": VcFault.BAD_COUNTER,
                   "out_of_range": VcFault.OUT_OF_RANGE, "both_ports": VcFault.BOTH_PORTS,
                   "bad_length": VcFault.BAD_LENGTH, "not_extended": VcFault.BAD_LENGTH}


class TravelState(enum.IntEnum):
    IDLE = 0
    DRIVING = 1
    ARRIVED = 2
    REFUSED = 3


def pilot_signals(pilot: FloatArray) -> dict[str, dict[str, float]]:
    """(4, 2) pilot pressures [bar] -> signal values of the two valve-command frames (rounded to 0.01 bar)."""
    frames: dict[str, dict[str, float]] = {name: {} for name in VALVE_FRAMES}
    p = np.round(np.clip(pilot, 0.0, 40.0), 2)
    for i, (frame, a, b) in enumerate(PILOT_SIGNALS):
        frames[frame][a] = float(p[i, 0])
        frames[frame][b] = float(p[i, 1])
    return frames


def pilot_from_signals(frames: dict[str, dict[str, float]]) -> FloatArray:
    """Inverse of :func:`pilot_signals`."""
    out = np.zeros((4, 2))
    for i, (frame, a, b) in enumerate(PILOT_SIGNALS):
        out[i] = frames[frame][a], frames[frame][b]
    return out
