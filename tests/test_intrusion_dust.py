"""The false detection of the flat landscape (seed 0, nobody on site, area watch on): held at 125.5 s of machine time by
"7 unexplained LiDAR points at (4.3, 0.3) m, 1.4 m tall" while the bucket tip-graded close to the cab.

Those points were the sim's dust cloud round the cutting edge (a 1.2 m ball round the point 0.4 m above the edge, while
the edge cut in the last 0.3 s, docs/sim.md): every one of them lay within 1.25 m of that point and 1.0-1.3 m from the
bucket's box, just outside its 1 m growth (the edge is at the box's end; the cloud on the cab's side of it and above).
``tests/data/flat_tip_grading_dust.npz`` holds the ten updates from 125.1 s to 126.0 s as ``AreaClear?`` had them: the
estimated configuration, rates and base, the points within 4 m (plan) of the edge more than 0.3 m up (all those outside
the body boxes, every 25th inside), and the ground reference round the edge.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.intrusion import IntrusionWatch, WatchSettings

FIXTURE = Path(__file__).parent / "data" / "flat_tip_grading_dust.npz"


@pytest.fixture(scope="module")
def recorded() -> dict:
    with np.load(FIXTURE) as data:
        return {key: data[key] for key in data.files}


def ground(recorded: dict) -> HeightMap:
    heights = recorded["ground"].astype(float)
    origin = recorded["ground_origin"]
    return HeightMap(GridSpec((float(origin[0]), float(origin[1])), float(recorded["ground_cell"]), heights.shape),
                     heights)


def person(x: float, y: float, rng: np.random.Generator, n: int = 250) -> np.ndarray:
    """Points on the faces of a 0.6 x 0.6 x 1.8 m box standing on the ground at (x, y)."""
    u = rng.uniform(-1.0, 1.0, size=(n, 3))
    face = rng.integers(0, 3, size=n)
    u[np.arange(n), face] = np.where(u[np.arange(n), face] < 0, -1.0, 1.0)
    return u * [0.3, 0.3, 0.9] + [x, y, 0.9]


def replay(recorded: dict, settings: WatchSettings, machine, extra=None) -> tuple[IntrusionWatch, list]:
    """The recorded updates through a fresh watch; ``extra(k)`` more points for update k."""
    watch = IntrusionWatch(machine, settings)
    estimate = ground(recorded)
    found = []
    for k, time in enumerate(recorded["times"]):
        points = recorded["points"][recorded["tick"] == k].astype(float)
        if extra is not None:
            points = np.concatenate([points, extra(k)])
        base = BasePose(*recorded["base"][k])
        found.append(watch.update(float(time), points, recorded["q"][k], base, recorded["rates"][k], estimate))
    return watch, found


def test_the_recorded_case_is_the_false_detection_without_the_dust_cloud(recorded, machine):
    """With the cloud left out of the model (radius 0), the recorded updates hold the machine as CI saw: at 125.5 s,
    a cluster of dust about (4.3, 0.3) m, about 1.4 m tall, within 1.6 m of the dust cloud's centre."""
    watch, found = replay(recorded, WatchSettings(dust_radius=0.0), machine)
    first = next(k for k, clusters in enumerate(found) if clusters)
    assert recorded["times"][first] == pytest.approx(125.5)
    c = found[first][0]
    assert np.hypot(*(c.centre[:2] - [4.3, 0.3])) < 0.3 and 1.0 < c.height < 1.9 and c.scans == 3
    tip = machine.kinematics.tip_position(recorded["q"][first], BasePose(*recorded["base"][first]))
    assert np.linalg.norm(c.centre - (tip + [0, 0, 0.4])) < 1.3  # in the sim's cloud


def test_the_dust_of_a_cutting_edge_is_explained(recorded, machine):
    watch, found = replay(recorded, WatchSettings(), machine)
    assert not any(found), [c.sentence() for clusters in found for c in clusters]
    assert watch.dust is not None and watch.last_cut == pytest.approx(recorded["times"][-1])  # the edge at the ground


def test_a_person_beside_the_cutting_bucket_is_still_found(recorded, machine):
    """The same updates with a person standing 2.2 m to the side of the cutting edge (outside the cloud and the
    bucket's grown box): found in the third update, where they stand; nothing else is."""
    rng = np.random.default_rng(3)
    watch, found = replay(recorded, WatchSettings(), machine, extra=lambda k: person(4.7, 2.6, rng))
    assert not any(found[:2]) and all(found[2:])
    assert all(len(clusters) == 1 for clusters in found[2:])
    assert np.hypot(*(found[2][0].centre[:2] - [4.7, 2.6])) < 0.3


def test_a_bucket_in_the_air_raises_no_dust_cloud(machine):
    """The cloud is left out only round an edge at the ground, and ``dust_time`` after: a person standing on the cab's
    side of a bucket 0.5 m above the ground, outside its grown box and within the cloud's radius of the edge, is
    found."""
    settings = WatchSettings()
    q = machine.mid_stroke(0.0)
    base = BasePose()
    tip = machine.kinematics.tip_position(q, base)
    grid = GridSpec.covering((-30.0, 30.0), (-30.0, 30.0), 0.2)
    rng = np.random.default_rng(4)
    level = float(tip[2]) - 0.5
    spot = tip[:2] + [-1.25, 0.0]  # the bucket curls forward from the edge: behind it, by the stick
    them = person(float(spot[0]), float(spot[1]), rng) + [0.0, 0.0, level]
    assert np.mean(np.linalg.norm(them - (tip + [0, 0, settings.dust_lift]), axis=1) < settings.dust_radius) > 0.5
    watch = IntrusionWatch(machine, settings)
    found = [watch.update(0.1 * k, them, q, base, None, HeightMap(grid, np.full(grid.shape, level))) for k in range(4)]
    assert watch.dust is None and watch.last_cut == -np.inf
    assert found[-1] and np.hypot(*(found[-1][0].centre[:2] - spot)) < 0.4
    # the same edge at the ground cuts: its cloud is left out, until dust_time after it was last there
    at_edge = HeightMap(grid, np.full(grid.shape, float(tip[2]) - 0.1))
    cutting = IntrusionWatch(machine, settings)
    cutting.update(0.0, np.zeros((0, 3)), q, base, None, at_edge)
    assert cutting.last_cut == 0.0 and np.allclose(cutting.dust, tip + [0, 0, settings.dust_lift])
    lowered = HeightMap(grid, np.full(grid.shape, level))  # a fall: the reference takes it
    cutting.update(settings.dust_time - 0.05, np.zeros((0, 3)), q, base, None, lowered)
    assert cutting.dust is not None
    cutting.update(settings.dust_time + 0.05, np.zeros((0, 3)), q, base, None, lowered)
    assert cutting.dust is None
