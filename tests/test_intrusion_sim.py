"""``AreaClear?`` against the simulator: a person walks towards the swinging machine from several bearings at several
speeds; the machine must be at rest (the sim's *true* joint rates) before any part of it (its true body boxes) comes
within the stated clearance of the person's true box, and it must stop within the stated stopping time.

Each episode is a short stretch of machine time: the arm at mid-stroke swings back and forth at 25 deg/s through the
backend (as a dig cycle's convey does), a person appears outside the envelope and walks straight at the swing axis;
``AreaClear?`` is ticked at 10 Hz on the scans (the map is the sim's true initial ground: flat). The figures it
measures are the ones docs/site-safety.md states (printed with ``-s``).
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from earthcut.backends.base import SiteSetup
from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.obstacles import truth_boxes
from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.errors import TaskError, code_in
from earthcut.behaviours.intrusion import AreaClear
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.intrusion import WatchSettings, watch_envelope
from earthcut.model.messages import ActuatorCommand
from earthcut.model.zones import box_points

GRID = GridSpec.covering((-30.0, 30.0), (-30.0, 30.0), 0.2)
SWING_RATE = math.radians(25.0)
#: a carry pose: boom up, bucket curled, every part at least 1.2 m above the flat ground, 7.8 m reach
CARRY = (3.39, 4.153, 2.825)
SWING_LIMIT = math.radians(60.0)
#: what docs/site-safety.md states: at rest within this of machine time from the detection, this far from the person
STATED_STOP_S = 1.0
STATED_CLEARANCE_M = 1.0
REST_SWING = math.radians(0.5)  # rad/s
REST_CYLINDER = 0.002  # m/s


def box_distance(points: np.ndarray, box) -> float:
    """Least distance of points (N, 3) to an oriented box (BoxSet of one) [m]."""
    local = (points - box.centres[0]) @ box.rotations[0]
    gap = np.maximum(np.abs(local) - box.half_extents[0], 0.0)
    return float(np.linalg.norm(gap, axis=1).min())


def episode(machine, bearing_deg: float, speed: float) -> dict:
    py_trees.blackboard.Blackboard.clear()
    q0 = np.array([-SWING_LIMIT, *CARRY])
    start_envelope = watch_envelope(machine, np.array([0.0, *CARRY]), BasePose(), WatchSettings(),
                                    rates=[SWING_RATE, 0, 0, 0])
    bearing = math.radians(bearing_deg)
    direction = np.array([math.cos(bearing), math.sin(bearing)])
    start = direction * (start_envelope.radius + 2.0)
    end = direction * 2.0  # at the swing axis' side: they would walk into the machine
    walk_s = float(np.linalg.norm(start - end)) / speed
    site = SiteSetup(grid=GRID, initial_heights=np.zeros(GRID.shape), start=BasePose(), dump_site=(0.0, 6.0, 0.0))
    config = {"camera": {"enabled": False}, "terrain_cell": 0.2, "collision_rate": 0, "obstacles": [
        {"kind": "person", "start_s": 0.5, "path": [start.tolist(), end.tolist()], "speed_mps": speed}]}
    backend = SimBackend(machine, site, config, seed=0)
    backend.place_arm(q0)
    backend.start()
    sent: list[tuple[float, np.ndarray]] = []  # every command the backend is given: (its time, velocities)
    command = backend.command
    backend.command = lambda c: (sent.append((c.time, np.array(c.velocities))), command(c))[-1]
    context = MissionContext(machine=machine)
    context.bind(backend)
    leaf = AreaClear(context=context)
    elevation = HeightMap(GridSpec.covering((-30.0, 30.0), (-30.0, 30.0), 0.2), np.zeros((300, 300)))
    direction_sign = 1.0
    detected = rest = close = None
    closest = at_detection = d = math.inf
    neutral_now = False
    feedback = ""
    lattice_origin = None
    travel = 0.0
    t_end = 0.5 + walk_s + 1.0
    while backend.now() < t_end and (rest is None or backend.now() < rest + 0.3):
        now = backend.now()
        if detected is None:  # the task's motion: swing back and forth (what the phases command while not held)
            swing = backend.true_state().q[0]
            if swing > SWING_LIMIT:
                direction_sign = -1.0
            elif swing < -SWING_LIMIT:
                direction_sign = 1.0
            backend.command(ActuatorCommand(now, np.array([direction_sign * SWING_RATE, 0.0, 0.0, 0.0]), hold=0.2))
        for _ in range(10):  # 10 ms steps: the truth at every control step
            backend.advance(backend.dt)
            truth = backend.true_state()  # the truth: the sim's true state and its obstacles' true boxes
            boxes = machine.body_boxes(truth.q, truth.base)
            points, _, slack = box_points(boxes, 0.25)
            people = truth_boxes(backend.obstacles.truth(backend.now(), backend.terrain.height_at))
            if people is not None:
                d = box_distance(points, people) - slack
                closest = min(closest, d)
                if close is None and d < STATED_CLEARANCE_M:
                    close = truth.time
            if detected is not None:
                if lattice_origin is None:
                    lattice_origin = points
                travel = max(travel, float(np.linalg.norm(points - lattice_origin, axis=1).max()))
                rates = np.abs(truth.q_rate)
                at_rest = rates[0] < REST_SWING and np.all(rates[1:] < REST_CYLINDER)
                if rest is None and at_rest:
                    rest = truth.time
        state = backend.state()
        bb = py_trees.blackboard.Blackboard
        bb.set(keys.LIDAR_SCANS, backend.lidar_scans())
        bb.set(keys.MACHINE_ESTIMATE, state)
        bb.set(keys.ELEVATION_MAP, elevation)
        leaf.tick_once()
        if leaf.status == Status.RUNNING and detected is None:
            detected = backend.now()
            feedback = leaf.feedback_message
            neutral_now = bool(sent) and sent[-1][0] == detected and not np.any(sent[-1][1])
            at_detection = d
    ms = np.array(leaf.tick_ms)
    return {"neutral_now": neutral_now, "at_detection": at_detection, "detected": detected, "rest": rest, "close": close, "closest": closest, "travel": travel,
            "feedback": feedback, "log": list(context.log.intrusions), "tick_ms": ms, "walk_s": walk_s}


@pytest.mark.parametrize("speed", [0.5, 2.0])
@pytest.mark.parametrize("bearing", [0.0, 75.0, 180.0])
def test_the_machine_stops_before_a_person_comes_within_the_stated_distance(machine, bearing, speed):
    out = episode(machine, bearing, speed)
    print(f"\nbearing {bearing:.0f} deg, {speed} m/s: detected {out['detected']}, at rest {out['rest']}, "
          f"person {out['at_detection']:.2f} m from the machine then, closest {out['closest']:.2f} m, parts moved {out['travel']:.2f} m after the detection, "
          f"within {STATED_CLEARANCE_M} m at {out['close']}; AreaClear? {np.median(out['tick_ms']):.1f} ms median, "
          f"{np.percentile(out['tick_ms'], 99):.1f} ms p99")
    assert out["detected"] is not None, "the person was never detected"
    assert code_in(out["feedback"]) == TaskError.OBSTACLE_IN_ENVELOPE, out["feedback"]
    assert out["log"] and out["log"][0]["code"] == 715 and out["log"][0]["distance_m"] > 0
    assert out["neutral_now"], "the valves were not commanded neutral in the tick that saw the person"
    assert out["rest"] is not None, "the machine never came to rest"
    assert out["rest"] - out["detected"] <= STATED_STOP_S + 1e-9, out
    # at rest before any part came within the stated distance (if the person then walks into the machine, they do)
    assert out["close"] is None or out["rest"] < out["close"], out


def test_a_person_by_the_travel_path_halts_a_base_move(machine):
    """The crawler drives 12 m with the arm in its carry pose; a person walks towards the path from the side: the
    envelope covers the way to the target, the travel stops on the detection (the sim's true pose stands still). From
    the right: the cab hides the left from the cabin LiDAR (docs/site-safety.md)."""
    py_trees.blackboard.Blackboard.clear()
    site = SiteSetup(grid=GRID, initial_heights=np.zeros(GRID.shape), start=BasePose(), dump_site=(0.0, 6.0, 0.0))
    config = {"camera": {"enabled": False}, "terrain_cell": 0.2, "collision_rate": 0, "obstacles": [
        {"kind": "person", "start_s": 2.0, "path": [[8.0, -17.0], [8.0, -4.0]], "speed_mps": 1.0}]}
    backend = SimBackend(machine, site, config, seed=0)
    backend.place_arm(np.array([0.0, *CARRY]))
    backend.start()
    context = MissionContext(machine=machine)
    context.bind(backend)
    leaf = AreaClear(context=context)
    target = BasePose(x=12.0)
    bb = py_trees.blackboard.Blackboard
    bb.set(keys.BASE_LOCATION, target)
    bb.set(keys.ELEVATION_MAP, HeightMap(GridSpec.covering((-30.0, 30.0), (-30.0, 30.0), 0.2), np.zeros((300, 300))))
    backend.drive_base(target)
    detected = rest = None
    nearest_moving = math.inf
    previous = backend.base
    while backend.now() < 16.0 and (rest is None or backend.now() < rest + 0.5):
        for _ in range(10):
            backend.advance(backend.dt)
            base = backend.base
            moved = math.hypot(base.x - previous.x, base.y - previous.y) > 1e-6
            previous = base
            people = truth_boxes(backend.obstacles.truth(backend.now(), backend.terrain.height_at))
            if people is not None and moved:
                points, _, slack = box_points(machine.body_boxes(backend.true_state().q, base), 0.25)
                nearest_moving = min(nearest_moving, box_distance(points, people) - slack)
            if detected is not None and rest is None and not moved:
                rest = backend.now()
        bb.set(keys.LIDAR_SCANS, backend.lidar_scans())
        bb.set(keys.MACHINE_ESTIMATE, backend.state())
        leaf.tick_once()
        if leaf.status == Status.RUNNING and detected is None:
            detected = backend.now()
    print(f"\nbase move: detected at {detected} s with the crawler at x = {backend.base.x:.2f} m, at rest {rest}, "
          f"nearest while moving {nearest_moving:.2f} m")
    assert detected is not None and backend.base.x < target.x - 1.0  # found on the way, short of the target
    assert rest is not None and rest - detected <= STATED_STOP_S
    assert nearest_moving > STATED_CLEARANCE_M
    assert not backend.state().moving_base
