"""earthcut.backends.can: the real excavator over CAN (``CanBackend``, entry point ``can``) and its emulator.

The protocol (``earthcut.dbc``, docs/can-protocol.md), the frame codec with alive
counters and CRCs, the valve calibration table, the backend with its I/O thread and
monitors, and an emulator that puts the simulator behind the same bus.
"""
