"""Valve calibration: step tests per spool direction, as commissioning a real machine does.

For each actuator and direction, from neutral and with the arm held clear of the
ground, the routine:

1. steps to the full pilot pressure and waits for a steady speed (the top of the curve);
2. finds by bisection the lowest pressure whose step still moves the actuator faster
   than :data:`CREEP_SHARE` of the top speed;
3. steps from neutral to each pressure of a grid above it and records the steady speed
   (the rising branch); the lower part of the branch, extrapolated to zero speed, gives
   the crack pressure (the deadband);
4. steps *down* from full pressure to the middle of the curve: the speed there, read
   back through the rising branch, says how far the falling branch lies below it —
   the hysteresis.

Speeds are means of the *measured* rates (gyros, swing encoder) over a window once two
successive windows agree; nothing of the valve model is read. The plant is anything
with ``command_pilot((4, 2) bar)``, ``advance(dt)``, ``state()`` and ``now()``: the
simulator (``SimBackend``) or the machine over the bus (``CanBackend``). Between tests
the actuator is driven back from an end it approaches (the stroke ends are the machine
file's).

``python -m earthcut.backends.can.calibration [--out FILE]`` calibrates the simulated
HX300 and writes the table the CAN backend ships with.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from earthcut.model.machine import Machine
from earthcut.model.messages import MachineState

from .valve_table import ACTUATORS, DEFAULT_TABLE, DIRECTIONS, SpoolCurve, ValveTable

FloatArray = NDArray[np.float64]

#: pilot supply pressure [bar]
FULL_BAR = 40.0
#: a step "moves" the actuator when its steady speed exceeds this share of the top speed
CREEP_SHARE = 0.003
#: bisection stops when the crack pressure is bracketed this closely [bar]
CRACK_RESOLUTION = 0.05
#: pressures of the rising branch, as shares of the span from the crack to full pressure
GRID_SHARES = (0.02, 0.05, 0.1, 0.17, 0.25, 0.35, 0.5, 0.65, 0.8, 1.0)
#: the crack is fitted to the rising branch below this share of the top speed
FIT_SHARE = 0.4
#: steady-state detection: window [s], least settling time [s], longest test [s]
WINDOW, SETTLE, LONGEST = 0.3, 0.4, 4.0
#: two successive windows agree within this share of the top speed (or the noise floor)
STEADY_SHARE = 0.005
#: keep this much stroke [m] from either end when a cylinder test starts
STROKE_MARGIN = 0.15


class PilotPlant(Protocol):
    """What the calibration needs of a machine."""

    def command_pilot(self, pressures: FloatArray | None) -> None: ...
    def advance(self, dt: float) -> None: ...
    def state(self) -> MachineState: ...
    def now(self) -> float: ...


@dataclass
class StepTest:
    """One step test's result: the steady speed along the tested direction and how long it took."""

    speed: float
    duration: float


class Calibrator:
    """Runs the step tests on one plant; see the module docstring."""

    def __init__(self, plant: PilotPlant, machine: Machine, dt: float = 0.01,
                 prepare: Callable[[int], None] | None = None):
        self.plant = plant
        self.prepare = prepare  # puts the arm where actuator i can be tested clear of the ground
        self.dt = dt
        self.length_min, self.length_max = machine.length_min, machine.length_max
        self.tests = 0

    # ------------------------------------------------------------------ one test

    def _pilot(self, axis: int, sign: float, pressure: float) -> FloatArray:
        p = np.zeros((4, 2))
        p[axis, 0 if sign > 0 else 1] = pressure
        return p

    def _neutral(self, seconds: float = 0.3) -> None:
        self.plant.command_pilot(np.zeros((4, 2)))
        self.plant.advance(seconds)

    def step(self, axis: int, sign: float, pressure: float, start: float = 0.0) -> StepTest:
        """Steady speed [>= 0 along ``sign``] after a step from ``start`` (bar, same port) to ``pressure``."""
        self.tests += 1
        self._make_room(axis, sign)
        if start > 0.0:
            self.plant.command_pilot(self._pilot(axis, sign, start))
            self._settle(axis, sign)
        self.plant.command_pilot(self._pilot(axis, sign, pressure))
        result = self._settle(axis, sign)
        self._neutral()
        return result

    def _settle(self, axis: int, sign: float) -> StepTest:
        n = int(round(WINDOW / self.dt))
        rates: list[float] = []
        t0 = self.plant.now()
        while True:
            self.plant.advance(self.dt)
            state = self.plant.state()
            rates.append(sign * float(state.q_rate[axis]))
            elapsed = self.plant.now() - t0
            if axis and not self.length_min[axis - 1] + 0.02 < state.q[axis] < self.length_max[axis - 1] - 0.02:
                raise RuntimeError(f"step test of actuator {axis} ran into its end stop (travel too long)")
            if elapsed >= SETTLE and len(rates) >= 2 * n:
                last, before = np.mean(rates[-n:]), np.mean(rates[-2 * n:-n])
                scale = max(abs(last), 1e-3 if axis else math.radians(0.5))
                if abs(last - before) < STEADY_SHARE * scale * 4 or elapsed >= LONGEST:
                    return StepTest(max(float(last), 0.0), elapsed)

    def _make_room(self, axis: int, sign: float) -> None:
        """Drive a cylinder back to the far side of its stroke when too little is left in the test direction."""
        if axis == 0:
            return
        i = axis - 1
        lo, hi = self.length_min[i] + STROKE_MARGIN, self.length_max[i] - STROKE_MARGIN
        q = float(self.plant.state().q[axis])
        need = 0.6 * (hi - lo)  # a test never travels more than this (speeds x longest test, checked below)
        room = hi - q if sign > 0 else q - lo
        if room >= need:
            return
        target = lo + 0.05 * (hi - lo) if sign > 0 else hi - 0.05 * (hi - lo)
        back = -sign
        self.plant.command_pilot(self._pilot(axis, back, 0.6 * FULL_BAR))
        t0 = self.plant.now()
        while (float(self.plant.state().q[axis]) - target) * back < 0.0 and self.plant.now() - t0 < 20.0:
            self.plant.advance(self.dt)
        self._neutral(0.5)

    # ------------------------------------------------------------------ one direction

    def curve(self, axis: int, sign: float) -> tuple[SpoolCurve, float]:
        """Rising-branch curve of one direction and its top speed.

        The bisection's bracket lies where the speed reaches the creep threshold, a
        little above the crack; the crack itself comes from the curve through the points
        above it (:func:`crack_pressure`).
        """
        top = self.step(axis, sign, FULL_BAR).speed
        creep = CREEP_SHARE * top
        lo, hi = 0.0, FULL_BAR / 2.0
        moved = self.step(axis, sign, hi).speed
        while moved <= creep and hi < FULL_BAR:  # the crack lies above half the supply: widen
            lo, hi = hi, min(hi * 1.5, FULL_BAR)
            moved = self.step(axis, sign, hi).speed
        while hi - lo > CRACK_RESOLUTION:
            mid = 0.5 * (lo + hi)
            speed = self.step(axis, sign, mid).speed
            if speed > creep:
                hi, moved = mid, speed
            else:
                lo = mid
        grid = hi + np.asarray(GRID_SHARES) * (FULL_BAR - hi)
        speeds = np.array([self.step(axis, sign, float(p)).speed for p in grid])
        pressures = np.concatenate([[hi], grid])
        speeds = np.maximum.accumulate(np.concatenate([[moved], speeds]))
        return SpoolCurve(crack_pressure(pressures, speeds, top, lo, hi), pressures, speeds), top

    def hysteresis(self, axis: int, curves: dict[str, SpoolCurve]) -> float:
        """Pressure gap [bar] between rising and falling branch, from a step down to mid-curve (both directions)."""
        gaps = []
        for sign, d in ((1.0, "extend"), (-1.0, "retract")):
            c = curves[d]
            middle = float(c.crack_bar + 0.5 * (FULL_BAR - c.crack_bar))
            falling = self.step(axis, sign, middle, start=FULL_BAR).speed
            # the pressure the rising branch needs for the speed the falling branch gave
            gaps.append(float(c.pressure_for(np.array([falling]))[0]) - middle)
        return max(float(np.mean(gaps)), 0.0)

    def run(self, machine_name: str) -> ValveTable:
        curves: dict[str, dict[str, SpoolCurve]] = {}
        hysteresis: dict[str, float] = {}
        for axis, name in enumerate(ACTUATORS):
            if self.prepare is not None:
                self.prepare(axis)
            curves[name] = {d: self.curve(axis, s)[0] for d, s in zip(DIRECTIONS, (1.0, -1.0))}
            hysteresis[name] = self.hysteresis(axis, curves[name])
        self.plant.command_pilot(None)
        return ValveTable(machine_name, curves, hysteresis)


def crack_pressure(pressures: FloatArray, speeds: FloatArray, top: float, lo: float, hi: float) -> float:
    """Where the lower part of the rising branch reaches zero speed [bar].

    A progressive metering curve ``v = g (p - c) ** e`` fitted to the points below
    :data:`FIT_SHARE` of the top speed (least squares on all of them rather than the few
    slow ones near the crack, whose speeds are the noisiest); if the fit fails or lands
    outside the bisection's bracket widened by a bar, the line through the two lowest
    points.
    """
    from scipy.optimize import curve_fit  # noqa: PLC0415 - only when calibrating

    slope = (speeds[1] - speeds[0]) / (pressures[1] - pressures[0])
    linear = float(np.clip(hi - speeds[0] / slope, lo - 1.0, hi)) if slope > 0.0 else hi
    low = speeds < FIT_SHARE * top
    if low.sum() < 4:
        return linear

    def model(p, g, c, e):
        return g * np.maximum(p - c, 0.0) ** e

    try:
        start = (speeds[low][-1] / (pressures[low][-1] - linear), linear, 1.0)
        (g, c, e), _ = curve_fit(model, pressures[low], speeds[low], p0=start,
                                 bounds=((0.0, lo - 1.0, 0.5), (np.inf, hi, 3.0)), maxfev=2000)
    except (RuntimeError, ValueError):
        return linear
    return float(c)


def spring_crack(table: ValveTable, actuator: str, direction: str) -> float:
    """The spool's own crack pressure (deadband) [bar]: the rising branch's less half the hysteresis band."""
    return table.curves[actuator][direction].crack_bar - 0.5 * table.hysteresis_bar[actuator]


#: start configurations for the tests of each actuator: the bucket stays clear of the ground over the
#: whole stroke tested (boom: stick tucked in; the others: boom high)
TEST_POSES = {0: (0.0, 3.70, 4.60, 2.30), 1: (0.0, 3.15, 5.00, 2.30), 2: (0.0, 3.75, 4.17, 2.30),
              3: (0.0, 3.75, 4.60, 2.36)}


def calibration_plant(machine: Machine, valves: dict | None = None, seed: int = 0):
    """A simulator set up for the step tests: flat ground, the arm high and clear, contact checks off.

    Returns the plant and its ``prepare`` (puts the arm at :data:`TEST_POSES`, as an operator would).
    """
    from earthcut.backends.sim import scenarios  # noqa: PLC0415 - the sim (PyBullet) only when calibrating it
    from earthcut.backends.sim.backend import SimBackend  # noqa: PLC0415

    config = scenarios.quiet(noise_scale=1.0, repose_rate=0.0, **({"valves": valves} if valves else {}))
    plant = SimBackend(machine, scenarios.flat_site(), config, seed=seed)
    plant.start()

    def prepare(axis: int) -> None:
        plant.place_arm(np.asarray(TEST_POSES[axis]))

    return plant, prepare


def main(argv: list[str] | None = None) -> int:
    from earthcut.model.machine import load_machine  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog="python -m earthcut.backends.can.calibration",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_TABLE)
    args = parser.parse_args(argv)
    machine = load_machine()
    plant, prepare = calibration_plant(machine)
    calibrator = Calibrator(plant, machine, plant.dt, prepare)
    table = calibrator.run(machine.name)
    path = table.write(args.out)
    print(f"{calibrator.tests} step tests, {plant.now():.0f} s of machine time; table: {path}")
    plant.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
