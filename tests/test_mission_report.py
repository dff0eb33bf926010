"""Pieces of the mission's results that are computed from the run's records (hand-checked answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.executive.dump_report import DumpRecorder, dump_section
from earthcut.executive.mission_report import valve_openings
from earthcut.model.dump_area import DumpArea
from earthcut.model.frames import BasePose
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


def dumped_log(landing: tuple[float, float] | None, volume: float = 1.0):
    """A mission log with one cycle that reached its dump phase, aiming at ``landing``."""
    from earthcut.behaviours.telemetry import MissionLog

    log = MissionLog()
    cycle = log.begin_cycle("normal_digging", 0.0)
    if landing is not None:
        cycle.landing = {"x": landing[0], "y": landing[1], "release_z": 1.5, "pile_height": 0.5, "volume": volume}
    log.begin_phase("dump", 10.0, 3.0)
    return log


def test_dump_offset_is_the_raised_grounds_centroid_against_the_chosen_landing():
    grid = GridSpec((0.0, 0.0), 0.5, (20, 20))
    initial = np.zeros(grid.shape)
    final = initial.copy()
    final[10, 12] = 0.4  # a heap centred at x = 6.25, y = 5.25
    area = DumpArea.disc(5.25, 5.25, 2.0, 1.5, 1.0)
    aimed = dump_section(area, [BasePose()], 3.2, grid, initial, final, dumped_log((6.0, 5.25)), None)
    assert aimed["offset_m"] == pytest.approx(0.25) and aimed["target"] == pytest.approx([6.0, 5.25])
    assert aimed["volume_m3"] == pytest.approx(0.4 * 0.25)
    assert aimed["peak_height_m"] == pytest.approx(0.4) and aimed["below_max_pile_height"]
    # the heap's cell centre is 8.16 m from the swing axis: 4.96 m outside the 3.2 m tail swing
    envelope = aimed["swing_envelope"]["per_base_location"]
    assert envelope[0]["clearance_m"] == pytest.approx(math.hypot(6.25, 5.25) - 3.2)
    # no landing chosen (a point dump site): measured against the area's centre
    centred = dump_section(area, [BasePose()], 3.2, grid, initial, final, dumped_log(None), None)
    assert centred["offset_m"] == pytest.approx(1.0, abs=1e-3)


class _Truth:
    """A backend whose true ground is whatever the test sets."""

    def __init__(self, grid, heights):
        self.grid, self.heights = grid, heights

    def ground_truth(self):
        from types import SimpleNamespace

        return SimpleNamespace(grid=self.grid, heights=self.heights.copy())


def test_each_dumps_landing_is_measured_against_its_chosen_point():
    """Snapshots at the start of the dump phase and 2 s after it ends: the centroid of what rose in between."""
    grid = GridSpec((0.0, 0.0), 0.1, (100, 100))
    backend = _Truth(grid, np.zeros(grid.shape))
    log = dumped_log((5.0, 5.0))
    recorder = DumpRecorder(backend, log, DumpArea.disc(5.0, 5.0, 2.0, 1.5, 1.0))
    recorder(0, 10.0)  # the dump phase has begun: before
    backend.heights[49:51, 52:54] = 0.5  # the load lands 0.3 m beyond the chosen point in x
    log.current_cycle.phases[-1].end = 13.0
    recorder(1, 14.0)  # not settled yet
    assert recorder.landings == []
    recorder(2, 15.0)
    (dump,) = recorder.landings
    assert dump["landed"] == pytest.approx([5.3, 5.0]) and dump["error_m"] == pytest.approx(0.3)
    assert dump["landed_m3"] == pytest.approx(4 * 0.5 * 0.01)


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
