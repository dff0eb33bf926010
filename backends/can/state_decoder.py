"""Decoded sensor frames -> the backend's :class:`~earthcut.model.messages.MachineState`.

Keeps the latest values of each frame the machine sends and builds the state from them
on demand (once per change): the configuration from the IMUs and the swing encoder
(:mod:`.arm_sensors`), pressures from the three pressure frames, the crawler's pose
from the position and travel frames; each signal group stamped with the receive time of
the oldest frame it is built from (``MachineState.stamps``). The live backend and the log replay
(:func:`~.frame_log.replay`) use this same decoder.
"""

from __future__ import annotations

import math

import numpy as np

from earthcut.model.frames import BasePose
from earthcut.model.kinematics import ArmKinematics
from earthcut.model.messages import MachineState
from earthcut.model.units import BAR

from .arm_sensors import ArmSensors
from .protocol import IMU_FRAMES, PRESSURE_FRAMES, PRESSURE_SIGNALS, TravelState

#: frames a MachineState needs
STATE_FRAMES = (*IMU_FRAMES, "SWING", "PRESSURE_1", "PRESSURE_2", "PRESSURE_3", "TRAVEL_STATUS", "POSITION")
_ARM_FRAMES = frozenset((*IMU_FRAMES, "SWING"))


class StateDecoder:
    def __init__(self, kin: ArmKinematics):
        self.arm = ArmSensors(kin)
        self.values: dict[str, dict[str, float]] = {}
        self.times: dict[str, float] = {}
        self._state: MachineState | None = None
        self._dirty = False

    def update(self, name: str, values: dict[str, float], now: float) -> None:
        self.values[name] = values
        self.times[name] = now
        if name in STATE_FRAMES:
            self._dirty = True

    def ready(self) -> bool:
        return all(name in self.values for name in STATE_FRAMES)

    def travel_state(self) -> TravelState | None:
        v = self.values.get("TRAVEL_STATUS")
        return None if v is None else TravelState(int(v["State"]))

    def state(self) -> MachineState | None:
        """The latest state (None until every frame it needs has arrived once)."""
        if self._dirty and self.ready():
            self._state = self._build()
            self._dirty = False
        return self._state

    def _build(self) -> MachineState:
        v = self.values
        pitch = np.array([v[n]["Pitch"] for n in IMU_FRAMES])
        rate = np.array([v[n]["PitchRate"] for n in IMU_FRAMES])
        swing = v["SWING"]
        q, q_rate = self.arm.configuration(pitch, rate, math.radians(swing["Angle"]), math.radians(swing["Rate"]))
        pressures = np.array([[v[frame][signal] for frame, signal in sides] for sides in PRESSURE_SIGNALS]) * BAR
        travel, position = v["TRAVEL_STATUS"], v["POSITION"]
        base = BasePose(position["X"], position["Y"], travel["Z"], math.radians(travel["Yaw"]))
        time = max(self.times[n] for n in _ARM_FRAMES)
        t = self.times
        # each group as old as the oldest frame it is built from (a joint angle needs two IMUs)
        stamps = {"swing": t["SWING"], "joints": min(t[n] for n in IMU_FRAMES),
                  "pressures": min(t[n] for n in PRESSURE_FRAMES), "base": min(t["TRAVEL_STATUS"], t["POSITION"])}
        return MachineState(time=time, q=q, q_rate=q_rate, pressures=pressures, base=base,
                            moving_base=int(travel["State"]) == TravelState.DRIVING, stamps=stamps)
