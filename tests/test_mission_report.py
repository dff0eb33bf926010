"""Pieces of the mission's results that are computed from the run's records (hand-checked answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.executive.mission_report import dump_accuracy, valve_openings
from earthcut.model.grid import GridSpec


def test_valve_openings_follow_the_first_order_lag():
    times = np.arange(4) * 0.1
    commands = np.tile([1.0, 0.0, -2.0, 0.5], (4, 1))
    tau = 0.1
    openings = valve_openings(times, commands, tau, hold=0.1)
    # mean of 1 - exp(-t/tau) over the first tick: 1 - (tau/dt)(1 - e^-1) = e^-1 for dt = tau
    assert openings[0, 0] == pytest.approx(math.exp(-1.0))
    # second tick starts at 1 - e^-1: mean = 1 - e^-1 (1 - e^-1)
    assert openings[1, 0] == pytest.approx(1.0 - math.exp(-1.0) * (1.0 - math.exp(-1.0)))
    assert openings[0, 2] == pytest.approx(-2.0 * math.exp(-1.0)) and np.all(openings[:, 1] == 0.0)


def test_a_gap_in_the_commands_closes_the_valves():
    times = np.array([0.0, 0.1, 2.0])
    openings = valve_openings(times, np.ones((3, 4)), 0.1, hold=0.1)
    assert openings[2, 0] == pytest.approx(openings[0, 0])  # after the gap it opens from closed again


def test_dump_accuracy_is_the_centroid_of_the_raised_ground():
    grid = GridSpec((0.0, 0.0), 0.5, (20, 20))
    initial = np.zeros(grid.shape)
    final = initial.copy()
    final[10, 12] = 0.4  # a heap centred at x = 6.25, y = 5.25
    result = dump_accuracy(grid, initial, final, (5.25, 5.25))
    assert result["offset_m"] == pytest.approx(1.0)
    assert result["volume_m3"] == pytest.approx(0.4 * 0.25)


def test_limits_take_the_later_of_two_commands_in_one_tick():
    from earthcut.behaviours.telemetry import MissionLog
    from earthcut.executive.mission_report import limits
    from earthcut.model.machine import load_machine

    machine = load_machine()
    log = MissionLog()
    still, fast = np.zeros(4), machine.hydraulics.velocity_max * np.array([0.0, 1.0, 0.0, 0.0])
    for t, command in ((0.0, still), (0.1, fast), (0.1, still), (0.2, still)):  # a phase ends at 0.1 s
        log.sample(t, "cut", command, np.full((4, 2), 100e5), np.zeros(4))
    summary, series = limits(log, machine)
    assert summary["samples"] == 3 and np.all(series["flow"] == 0.0)
