"""Hard ground: a stall told from cutting, and the target raised over where it was found.

Synthetic pressure and tip series with known answers: relief held with the edge still is
a stall after ``hold_s`` and not a tick before; relief while the edge moves on, relief on
the swing, a spike shorter than ``hold_s`` or a sensor that does not vouch for itself is
not. The floored target is checked against hand-worked heights.
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.behaviours.hard_ground import StallWatch
from earthcut.model.hard_ground import FlooredTarget, HardSpot, floor_at
from earthcut.model.terrain import PlaneTerrain, heights

RELIEF = 343e5  # Pa
TICK = 0.1


def pressures(actuator: int, value: float) -> np.ndarray:
    p = np.full((4, 2), 20e5)
    p[actuator, 0] = value
    return p


def first_stall(watch: StallWatch, series) -> float | None:
    """Machine time of the first stall over ``(time, pressures, tip)`` ticks."""
    for time, p, tip, *valid in series:
        if watch.update(time, p, np.asarray(tip, dtype=float), valid[0] if valid else None) is not None:
            return time
    return None


def ticks(seconds: float):
    return [k * TICK for k in range(int(round(seconds / TICK)) + 1)]


def test_relief_held_with_the_edge_still_is_a_stall_after_hold_s_and_not_before():
    watch = StallWatch(RELIEF, fraction=0.95, hold_s=1.0, progress_m=0.05)
    cutting = [(t, pressures(2, 200e5), (8.0 - 0.2 * t, 0.0, 0.3)) for t in ticks(2.0)]  # below relief, moving
    stuck = [(2.0 + t, pressures(2, 0.97 * RELIEF), (7.6 + 0.01 * t, 0.0, 0.3)) for t in ticks(3.0)[1:]]
    assert first_stall(watch, cutting + stuck) == pytest.approx(3.1)  # relief from 2.1 s, held 1.0 s
    stall = watch.update(5.0, pressures(2, 0.97 * RELIEF), np.array([7.62, 0.0, 0.3]))
    assert stall is not None and stall.actuator == 2 and "stick" in watch.describe(stall)


def test_relief_while_the_edge_cuts_on_is_not_a_stall():
    watch = StallWatch(RELIEF, hold_s=1.0, progress_m=0.05)
    slow_cut = [(t, pressures(3, RELIEF), (8.0 - 0.1 * t, 0.0, 0.3)) for t in ticks(5.0)]  # 10 cm/s at relief
    assert first_stall(watch, slow_cut) is None


def test_a_spike_shorter_than_hold_s_a_swing_at_relief_or_a_dead_sensor_is_not_a_stall():
    spikes = [(t, pressures(2, RELIEF if (t % 1.2) < 0.6 else 50e5), (7.6, 0.0, 0.3)) for t in ticks(5.0)]
    assert first_stall(StallWatch(RELIEF, hold_s=1.0), spikes) is None
    swing = [(t, pressures(0, RELIEF), (7.6, 0.0, 0.3)) for t in ticks(3.0)]
    assert first_stall(StallWatch(RELIEF, hold_s=1.0), swing) is None
    invalid = np.ones((4, 2), dtype=bool)
    invalid[1, 0] = False  # the boom's cap-side sensor says its reading is not to be trusted
    dead = [(t, pressures(1, RELIEF), (7.6, 0.0, 0.3), invalid) for t in ticks(3.0)]
    assert first_stall(StallWatch(RELIEF, hold_s=1.0), dead) is None
    nan = [(t, pressures(1, np.nan), (7.6, 0.0, 0.3)) for t in ticks(3.0)]
    assert first_stall(StallWatch(RELIEF, hold_s=1.0), nan) is None


def test_the_floor_is_the_highest_spot_reaching_each_point():
    spots = [HardSpot(1.0, 0.0, 0.30, 0.5, 0.0), HardSpot(1.6, 0.0, 0.45, 0.5, 1.0)]
    x = np.array([0.0, 0.8, 1.3, 1.45, 2.0, 3.0])
    np.testing.assert_allclose(floor_at(spots, x, np.zeros_like(x)),
                               [-np.inf, 0.30, 0.45, 0.45, 0.45, -np.inf])
    target = FlooredTarget.over(PlaneTerrain(kind="plane", height=0.1))
    for spot in spots:
        target = target.with_spot(spot)
    assert FlooredTarget.over(target) is target
    np.testing.assert_allclose(heights(target, x, np.zeros_like(x)), [0.1, 0.30, 0.45, 0.45, 0.45, 0.1])


def test_relief_while_the_edge_rides_above_its_path_is_a_stall_even_as_it_slides_on():
    """A grading pass on rock: the edge slides along (moving) but stays 15 cm above where it should cut."""
    watch = StallWatch(RELIEF, hold_s=1.0, progress_m=0.05, lift_m=0.08)
    riding = [(t, pressures(1, RELIEF), (8.0 - 0.3 * t, 0.0, 0.3)) for t in ticks(3.0)]
    found = None
    for time, p, tip in riding:
        stall = watch.update(time, p, np.asarray(tip, dtype=float), above=0.15)
        if stall is not None:
            found = time, stall
            break
    assert found is not None and found[0] == pytest.approx(1.0)
    assert "riding 15 cm above its path" in watch.describe(found[1])
    # the same slide cutting along its path (the edge where it should be) is cutting, not hard ground
    watch = StallWatch(RELIEF, hold_s=1.0, progress_m=0.05, lift_m=0.08)
    assert all(watch.update(t, p, np.asarray(tip, dtype=float), above=0.01) is None for t, p, tip in riding)


def test_relief_read_on_every_other_sample_still_counts_as_held():
    """A relief valve cracking and reseating (the simulator's pressures alternate step to step)."""
    chatter = [(t, pressures(1, RELIEF if k % 2 == 0 else 150e5), (7.6, 0.0, 0.3))
               for k, t in enumerate(ticks(3.0))]
    assert first_stall(StallWatch(RELIEF, hold_s=1.0), chatter) == pytest.approx(1.0)
    # relief once a second is not held
    rare = [(t, pressures(1, RELIEF if k % 10 == 0 else 150e5), (7.6, 0.0, 0.3)) for k, t in enumerate(ticks(5.0))]
    assert first_stall(StallWatch(RELIEF, hold_s=1.0), rare) is None


def test_relief_held_again_where_an_earlier_cycle_held_it_is_no_progress():
    from earthcut.behaviours.hard_ground import ReliefEpisode, repeated

    watch = StallWatch(RELIEF, hold_s=1.0)
    episodes = []
    for k, t in enumerate(ticks(2.0)):  # a pass at relief, following its path at 12 cm/s
        watch.update(t, pressures(1, RELIEF), np.array([8.4 - 0.012 * k, -0.57, 0.24]))
        found = watch.held()
        if found is not None:
            episodes.append(found)
    assert len(episodes) == 1 and episodes[0].time == pytest.approx(1.0)  # once per stretch of relief
    first = episodes[0]
    assert repeated(ReliefEpisode(first.x + 0.1, first.y, first.z + 0.02, 30.0), episodes, before=25.0) is first
    assert repeated(ReliefEpisode(first.x, first.y, first.z - 0.15, 30.0), episodes, before=25.0) is None  # lower
    assert repeated(ReliefEpisode(first.x + 1.0, first.y, first.z, 30.0), episodes, before=25.0) is None  # elsewhere
    assert repeated(first, episodes, before=0.5) is None  # this cut's own
