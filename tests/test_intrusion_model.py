"""The intrusion classifier (model/intrusion.py) on synthetic scenes with known truth: a person's box in the swing
envelope is found where it stands; the ground, the machine's own arm, the bucket's load, falling soil and scattered
dust are not; a map that absorbs a standing person does not hide them; the travel path of a base move is watched."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.model.bodies import BoxSet
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.intrusion import IntrusionWatch, WatchSettings, unexplained, watch_envelope

GRID = GridSpec.covering((-30.0, 30.0), (-30.0, 30.0), 0.2)


def flat_map(level: float = 0.0) -> HeightMap:
    return HeightMap(GRID, np.full(GRID.shape, level))


def ground_points(rng: np.random.Generator, n: int = 20000, half: float = 20.0) -> np.ndarray:
    xy = rng.uniform(-half, half, size=(n, 2))
    return np.column_stack([xy, 0.02 * rng.standard_normal(n)])


def box_surface(centre, half, rng: np.random.Generator, n: int = 300, rotation=None) -> np.ndarray:
    """Points on the faces of a box (what a LiDAR sees of it)."""
    u = rng.uniform(-1.0, 1.0, size=(n, 3))
    face = rng.integers(0, 3, size=n)
    u[np.arange(n), face] = np.sign(u[np.arange(n), face]) + (u[np.arange(n), face] == 0)
    local = u * np.asarray(half)
    rotation = np.eye(3) if rotation is None else rotation
    return local @ rotation.T + np.asarray(centre)


def machine_points(boxes: BoxSet, rng: np.random.Generator, per_box: int = 400) -> np.ndarray:
    """Points on the machine's own boxes' faces (its arm, house, bucket)."""
    return np.concatenate([box_surface(boxes.centres[b], boxes.half_extents[b], rng, per_box, boxes.rotations[b])
                           for b in range(len(boxes.names))])


def person(x: float, y: float, rng, n: int = 250) -> np.ndarray:
    return box_surface([x, y, 0.9], [0.3, 0.3, 0.9], rng, n)


@pytest.fixture(scope="module")
def pose(machine):
    q = machine.mid_stroke(0.0)
    return q, BasePose(), machine.body_boxes(q, BasePose())


def run(watch: IntrusionWatch, frames, q, base, estimate=None, rates=None, travel=None, start=0.0):
    out = []
    for k, points in enumerate(frames):
        out.append(watch.update(start + 0.1 * k, points, q, base, rates, estimate or flat_map(), travel_to=travel))
    return out


def test_a_person_in_the_envelope_is_found_where_they_stand_after_the_persistence(machine, pose):
    q, base, boxes = pose
    rng = np.random.default_rng(0)
    bucket = boxes.centres[boxes.names.index("bucket")]
    target = np.array([bucket[0] + 2.5, 3.0])  # beside the bucket's reach, inside the envelope
    watch = IntrusionWatch(machine)
    frames = [np.concatenate([ground_points(rng), machine_points(boxes, rng), person(*target, rng)])
              for _ in range(4)]
    found = run(watch, frames, q, base)
    assert [len(f) for f in found[:2]] == [0, 0]  # not before it persisted over 3 scans
    assert len(found[2]) == 1 and len(found[3]) == 1
    cluster = found[3][0]
    assert np.hypot(*(cluster.centre[:2] - target)) < 0.25
    assert cluster.height == pytest.approx(1.8, abs=0.1)
    assert cluster.points > 100
    # its distance is the plan gap between the person's box and the nearest body box's footprint
    lo, hi = boxes.bounds()
    person_lo, person_hi = target - 0.3, target + 0.3
    gaps = np.maximum(np.maximum(lo[:, :2] - person_hi, person_lo - hi[:, :2]), 0.0)
    assert cluster.distance == pytest.approx(np.hypot(gaps[:, 0], gaps[:, 1]).min(), abs=0.05)


def test_ground_the_arm_the_bucket_load_falling_soil_and_dust_are_not_found(machine):
    rng = np.random.default_rng(1)
    q = machine.mid_stroke(0.3)
    # the bucket opened downwards (dumping): soil falls in a column under it
    q[3] = machine.length_min[2] + 0.02
    assert not bool(machine.holds_soil(q))
    base = BasePose()
    boxes = machine.body_boxes(q, base)
    b = boxes.names.index("bucket")
    centre, half = boxes.centres[b], boxes.half_extents[b]
    watch = IntrusionWatch(machine)
    frames = []
    for _ in range(12):
        load = centre + (rng.uniform(-1, 1, (300, 3)) * half) @ boxes.rotations[b].T  # soil in the bucket
        z = rng.uniform(0.0, centre[2], 400)
        falling = np.column_stack([centre[0] + 0.3 * rng.standard_normal(400),
                                   centre[1] + 0.3 * rng.standard_normal(400), z])
        dust_dir = rng.standard_normal((15, 3))
        dust = centre + 1.5 * dust_dir / np.linalg.norm(dust_dir, axis=1, keepdims=True) * rng.uniform(0, 1, (15, 1))
        stray = np.column_stack([rng.uniform(-12, 12, (3, 2)), rng.uniform(0.6, 3.0, 3)])  # a few wild returns
        frames.append(np.concatenate([ground_points(rng), machine_points(boxes, rng), load, falling, dust, stray]))
    found = run(watch, frames, q, base)
    assert all(not f for f in found), [c.sentence() for f in found for c in f]
    # and the same scene with a person walking in through it is found
    walk = [np.concatenate([frames[k], person(11.0 - 0.15 * k, -3.0, rng)]) for k in range(6)]
    found = run(watch, walk, q, base, start=2.0)
    assert found[-1] and np.hypot(*(found[-1][0].centre[:2] - [11.0 - 0.75, -3.0])) < 0.4


def test_a_person_outside_the_envelope_is_not_reported(machine, pose):
    q, base, boxes = pose
    rng = np.random.default_rng(2)
    envelope = watch_envelope(machine, q, base, WatchSettings())
    far = envelope.radius + 1.0
    watch = IntrusionWatch(machine)
    found = run(watch, [np.concatenate([ground_points(rng, half=28.0), person(far, 0.0, rng)]) for _ in range(5)],
                q, base)
    assert not any(found)


def test_a_standing_person_the_map_has_absorbed_is_still_found(machine, pose):
    q, base, boxes = pose
    rng = np.random.default_rng(3)
    watch = IntrusionWatch(machine)
    at = (6.0, -6.0)
    found = run(watch, [np.concatenate([ground_points(rng), person(*at, rng)]) for _ in range(4)], q, base)
    assert found[-1]
    absorbed = flat_map()
    heights = absorbed.heights.copy()
    X, Y = GRID.centres()
    heights[(np.abs(X - at[0]) < 0.4) & (np.abs(Y - at[1]) < 0.4)] = 1.8  # the map took the person for ground
    absorbed = HeightMap(GRID, heights)
    for k in range(10):  # standing still, not held: the reference must not take the rise the machine did not make
        found = watch.update(1.0 + 0.1 * k, np.concatenate([ground_points(rng), person(*at, rng)]), q, base, None,
                             absorbed)
        assert found, k
    # they leave, the map comes back down: clear again after the persistence window
    for k in range(3):
        found = watch.update(3.0 + 0.1 * k, ground_points(rng), q, base, None, flat_map())
    assert not found


def test_a_rise_the_bucket_made_is_taken_as_ground(machine, pose):
    q, base, boxes = pose
    rng = np.random.default_rng(4)
    bucket = boxes.centres[boxes.names.index("bucket")]
    watch = IntrusionWatch(machine)
    watch.update(0.0, ground_points(rng), q, base, None, flat_map())
    pile = flat_map().heights.copy()
    X, Y = GRID.centres()
    near = np.hypot(X - bucket[0], Y - bucket[1]) < 1.5
    pile[near] = 1.0  # dumped soil under the bucket, 1 m high
    pile_points = np.column_stack([bucket[0] + rng.uniform(-1, 1, 300), bucket[1] + rng.uniform(-1, 1, 300),
                                   np.full(300, 1.0)])
    found = run(watch, [np.concatenate([ground_points(rng), pile_points]) for _ in range(5)], q, base,
                estimate=HeightMap(GRID, pile), start=0.1)
    assert not any(found)


def test_the_travel_path_of_a_base_move_is_watched(machine, pose):
    q, base, boxes = pose
    rng = np.random.default_rng(5)
    settings = WatchSettings()
    standing = watch_envelope(machine, q, base, settings)
    ahead = (standing.radius + 6.0, 0.0)  # beyond the swing circle, on the way the crawler drives
    frames = [np.concatenate([ground_points(rng, half=28.0), person(*ahead, rng)]) for _ in range(4)]
    assert not any(run(IntrusionWatch(machine), frames, q, base))
    moving = run(IntrusionWatch(machine), frames, q, base, travel=BasePose(x=15.0))
    assert moving[-1] and moving[-1][0].centre[0] == pytest.approx(ahead[0], abs=0.3)


def test_the_envelope_grows_with_the_joints_rates_by_the_stopping_distance(machine, pose):
    q, base, boxes = pose
    settings = WatchSettings(stopping_time=1.0)
    still = watch_envelope(machine, q, base, settings)
    swinging = watch_envelope(machine, q, base, settings, rates=np.array([math.radians(30.0), 0, 0, 0]))
    corners = boxes.corners().reshape(-1, 3)
    axis = machine.link_transforms(q, base)["cabin"].translation[:2]
    farthest = np.hypot(*(corners[:, :2] - axis).T).max()
    # at 30 deg/s the farthest corner moves farthest * 0.52 m/s: the envelope grows by that over the detection (3
    # scans, 0.3 s) and the stopping time
    assert swinging.radius - still.radius == pytest.approx(farthest * math.radians(30.0) * 1.3, rel=0.05)
    assert still.reach == pytest.approx(farthest)


def test_unexplained_is_vectorised_and_keeps_only_what_it_should(machine, pose):
    q, base, boxes = pose
    rng = np.random.default_rng(6)
    settings = WatchSettings()
    envelope = watch_envelope(machine, q, base, settings)
    ground = ground_points(rng, 50000)
    own = machine_points(boxes, rng)
    visitor = person(5.0, 5.0, rng)
    points = np.concatenate([ground, own, visitor])
    mask = unexplained(points, envelope, np.zeros(len(points)), boxes, settings, falling=False)
    assert not mask[:len(ground) + len(own)].any()
    # the person's points above the height margin are kept, those near the ground are not
    kept = mask[len(ground) + len(own):]
    assert np.array_equal(kept, visitor[:, 2] > settings.above_ground)
