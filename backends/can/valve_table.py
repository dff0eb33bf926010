"""The valve calibration table: each spool direction's pilot-pressure-to-speed map, and its inverse.

Written by the valve calibration (:mod:`.calibration`) and loaded by the CAN backend,
which turns the executive's velocity references into pilot pressures with it. One
entry per actuator (swing, boom, stick, bucket) and direction (``extend`` = port A,
``retract`` = port B):

* ``crack_bar`` — the pilot pressure below which the spool does not open (deadband);
* ``pressure_bar``, ``speed`` — the steady speed [rad/s or m/s, non-negative] reached
  after a step from neutral to each pressure (the rising branch), increasing;
* per actuator, ``hysteresis_bar`` — how much lower the pressure may fall than the
  rising branch says before the speed drops.

The file is JSON: ``{"machine": ..., "actuators": {"boom": {"hysteresis_bar": h,
"extend": {"crack_bar": c, "pressure_bar": [...], "speed": [...]}, "retract": {...}}}}``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

ACTUATORS = ("swing", "boom", "stick", "bucket")
DIRECTIONS = ("extend", "retract")
#: where the table calibrated on the simulated HX300 is shipped
DEFAULT_TABLE = Path(__file__).with_name("data") / "hx300_valves.json"


@dataclass(frozen=True)
class SpoolCurve:
    """One direction of one spool: rising-branch steady speed against pilot pressure."""

    crack_bar: float
    pressure_bar: FloatArray  # (n,) increasing, all above crack_bar
    speed: FloatArray  # (n,) non-decreasing, >= 0

    def pressure_for(self, speed: FloatArray) -> FloatArray:
        """Rising-branch pilot pressure for non-negative speeds (0 for 0; the top pressure beyond the top speed)."""
        p = np.concatenate([[self.crack_bar], self.pressure_bar])
        v = np.maximum.accumulate(np.concatenate([[0.0], self.speed]))
        v = v + np.arange(v.size) * 1e-12  # strictly increasing for interp
        out = np.interp(speed, v, p)
        return np.where(speed > 0.0, out, 0.0)

    def speed_at(self, pressure: FloatArray) -> FloatArray:
        p = np.concatenate([[self.crack_bar], self.pressure_bar])
        v = np.concatenate([[0.0], self.speed])
        return np.where(pressure > self.crack_bar, np.interp(pressure, p, v), 0.0)


@dataclass(frozen=True)
class ValveTable:
    """Curves of the four spools, both directions; see the module docstring."""

    machine: str
    curves: dict[str, dict[str, SpoolCurve]]  # actuator -> direction -> curve
    hysteresis_bar: dict[str, float]

    def top_speed(self) -> FloatArray:
        """(4,) the slower direction's top speed per actuator: the most a reference may ask for."""
        return np.array([min(float(self.curves[a][d].speed[-1]) for d in DIRECTIONS) for a in ACTUATORS])

    def rising_pressures(self, velocity: ArrayLike) -> FloatArray:
        """Signed net pilot pressure per actuator [bar] for velocity references (rising branch)."""
        v = np.asarray(velocity, dtype=float)
        out = np.zeros(4)
        for i, name in enumerate(ACTUATORS):
            curves = self.curves[name]
            if v[i] > 0.0:
                out[i] = float(curves["extend"].pressure_for(np.array([v[i]]))[0])
            elif v[i] < 0.0:
                out[i] = -float(curves["retract"].pressure_for(np.array([-v[i]]))[0])
        return out

    # ------------------------------------------------------------------ file

    def to_json(self) -> str:
        actuators = {}
        for name in ACTUATORS:
            entry: dict[str, object] = {"hysteresis_bar": round(self.hysteresis_bar[name], 4)}
            for d in DIRECTIONS:
                c = self.curves[name][d]
                entry[d] = {"crack_bar": round(c.crack_bar, 4),
                            "pressure_bar": [round(float(x), 4) for x in c.pressure_bar],
                            "speed": [round(float(x), 6) for x in c.speed]}
            actuators[name] = entry
        return json.dumps({"machine": self.machine, "actuators": actuators}, indent=1) + "\n"

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_json())
        return path

    @staticmethod
    def load(path: str | Path = DEFAULT_TABLE) -> "ValveTable":
        data = json.loads(Path(path).read_text())
        curves, hysteresis = {}, {}
        for name in ACTUATORS:
            entry = data["actuators"][name]
            hysteresis[name] = float(entry["hysteresis_bar"])
            curves[name] = {d: SpoolCurve(float(entry[d]["crack_bar"]), np.asarray(entry[d]["pressure_bar"], float),
                                          np.asarray(entry[d]["speed"], float)) for d in DIRECTIONS}
        return ValveTable(str(data["machine"]), curves, hysteresis)


class PilotMap:
    """Velocity references -> pilot pressures ``(4, 2)`` [bar] with the table, compensating hysteresis.

    The table's rising branch lies half a hysteresis width above the spool's middle
    curve; like a backlash inverse, the map adds that half width while the pressure
    rises and takes it away while it falls, so the spool lands on the speed asked for.
    """

    def __init__(self, table: ValveTable):
        self.table = table
        self._half = 0.5 * np.array([table.hysteresis_bar[a] for a in ACTUATORS])
        self._top = table.top_speed()
        self.reset()

    def reset(self) -> None:
        self._middle = np.zeros(4)
        self._direction = np.zeros(4)

    def limit(self, velocity: ArrayLike) -> FloatArray:
        """References scaled down together so that none exceeds what its valve can give."""
        v = np.asarray(velocity, dtype=float)
        over = float(np.max(np.abs(v) / self._top))
        return v / over if over > 1.0 else v

    def pilot(self, velocity: ArrayLike) -> FloatArray:
        v = self.limit(velocity)
        rising = self.table.rising_pressures(v)
        middle = rising - np.sign(rising) * self._half
        change = np.sign(middle - self._middle)
        self._direction = np.where(change != 0.0, change, self._direction)
        self._middle = middle
        net = np.where(rising != 0.0, middle + self._half * self._direction, 0.0)
        return np.stack([np.maximum(net, 0.0), np.maximum(-net, 0.0)], axis=-1)
