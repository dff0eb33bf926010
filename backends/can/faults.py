"""Fault codes of the CAN backend: stable numbers for reports (one table in docs/reliability.md).

The family 500-599 is the bus's (the simulator has 100-400, the MPC 600-605, task leaves
700-742). 100 (e-stop) and 400 (a malformed command from the executive) mean the same
as the simulator's. Every fault here but the warnings stops the machine: valves
neutral, e-stop requested from the controller, a :class:`~earthcut.model.messages.Fault`
with the reason.
"""

from __future__ import annotations

FAULT_ESTOP = 100  #: emergency stop (asked for by the executive or caused by any fault below)
FAULT_BAD_COMMAND = 400  #: a malformed ActuatorCommand from the executive (warning; not sent)

FAULT_CAN_DEADLINE = 500  #: an input missed its deadline (3 periods): a dead, dropped or delayed sensor
FAULT_CAN_CRC = 501  #: a frame whose CRC (over data and id) does not match
FAULT_CAN_COUNTER = 502  #: an alive counter that did not advance (frozen sender) or jumped (frames lost)
FAULT_CAN_RANGE = 503  #: a signal outside its DBC range
FAULT_CAN_FORMAT = 504  #: a frame of a known id with a wrong length or a standard id
FAULT_CAN_SEND = 505  #: sending a frame failed (bus-off, transmit queue full, interface gone)
FAULT_CAN_IO_STALL = 506  #: the I/O thread stopped or fell behind its cycle
FAULT_CAN_BUS_ERROR = 507  #: error frames on the bus faster than the limit
FAULT_CAN_CONTROLLER = 508  #: the valve controller left ARMED by itself (its watchdog, a fault, the operator)
FAULT_CAN_ARMING = 509  #: the controller did not arm within the arming time
FAULT_CAN_SENSOR = 510  #: a sensor reports an error in its status field
FAULT_CAN_TRAVEL = 511  #: the travel controller refused a drive (warning)

#: codec rejection reason -> fault code
REJECTION_FAULTS = {"bad_crc": FAULT_CAN_CRC, "bad_counter": FAULT_CAN_COUNTER, "out_of_range": FAULT_CAN_RANGE,
                    "bad_length": FAULT_CAN_FORMAT, "not_extended": FAULT_CAN_FORMAT}
