"""The dynamic programme of a turning pass on toy tables with known answers (plugins/planning/turning_pass.py)."""

from __future__ import annotations

import numpy as np

from earthcut.plugins.planning.turning_pass import ANGLE_STEP, reachable_angles, schedule, turn_steps


def table(rows: list[str]) -> np.ndarray:
    """Feasible (bin, angle) poses from strings, bin 0 (nearest the cabin) first: '#' feasible."""
    return np.array([[c == "#" for c in row] for row in rows])


def test_the_angle_follows_a_band_that_shifts_one_step_a_bin_and_stops_where_it_jumps():
    ok = table(["......##",   # bin 0: the band jumped two steps from bin 1: out of reach
                "....##..",   # bin 1
                "...##...",   # bin 2
                "..##....",   # bin 3
                "##......"])  # bin 4: the start, at angle 1
    reach, stop = reachable_angles(ok, 4, 1)
    assert stop == 1 and not reach[0].any()
    angles = schedule(reach, 4, stop, 1)
    assert angles.tolist() == [4, 3, 2, 1]  # bins 1..4: forced up one step a bin, nothing to spare
    # allowed two steps into bin 0 (the line turns there), it goes on
    reach, stop = reachable_angles(ok, 4, 1, np.array([2, 1, 1, 1, 0]))
    assert stop == 0 and schedule(reach, 4, stop, 1).tolist() == [6, 4, 3, 2, 1]


def test_on_a_straight_stretch_the_angle_stays():
    ok = table(["####", "####", "####"])
    reach, stop = reachable_angles(ok, 2, 1, np.zeros(3, dtype=np.intp))  # no bend: no change allowed
    assert stop == 0 and reach[:, [0, 2, 3]].sum() == 0
    assert schedule(reach, 2, stop, 1).tolist() == [1, 1, 1]
    ok = table([".###", "####", "####"])
    reach, _ = reachable_angles(ok, 2, 1)
    assert schedule(reach, 2, 0, 1).tolist() == [1, 1, 1]  # free to turn, it keeps its angle


def test_a_straight_line_allows_no_turn_and_a_bend_its_own_turn_plus_one_step():
    straight = np.full(20, np.pi)
    assert not turn_steps(straight, np.arange(20)).any()
    bend = np.concatenate([np.full(10, np.pi), np.pi - np.radians(5.0) * np.arange(1, 11)])  # 5 deg a bin
    steps = turn_steps(bend, np.arange(20), pad=0)
    assert steps[:9].tolist() == [0] * 9  # straight before the bend
    assert steps[12] == 1 + int(np.ceil(np.radians(5.0) / ANGLE_STEP))  # 5 deg: 2 steps of 2.5, plus one
