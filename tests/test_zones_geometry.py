"""Zone geometry (model/zones.py) and the stopping-distance margin (model/stopping.py) against hand calculations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.model.bodies import BoxSet
from earthcut.model.machine import load_machine
from earthcut.model.stopping import STOPPING_TIME, joint_rate_limits, part_speed_bounds, stopping_margins
from earthcut.model.zones import (BuriedService, ExclusionZone, OverheadLine, SiteZones, box_points, intrusions,
                                  polygon_distances, polyline_distances)

SQUARE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])


@pytest.fixture(scope="module")
def machine():
    return load_machine()


def test_polygon_distances_inside_outside_and_at_a_corner():
    d = polygon_distances(np.array([[1.0, 1.0], [3.0, 1.0], [5.0, 6.0], [2.0, 1.0], [-1.0, 1.0]]), SQUARE)
    np.testing.assert_allclose(d, [0.0, 1.0, 5.0, 0.0, 1.0])  # (5, 6) to the corner (2, 2): a 3-4-5 triangle


def test_polyline_distances_to_segments_and_past_their_ends():
    line = np.array([[0.0, 0.0, 10.0], [10.0, 0.0, 10.0], [10.0, 10.0, 10.0]])
    d = polyline_distances(np.array([[5.0, 0.0, 7.0], [-3.0, 0.0, 6.0], [10.0, 5.0, 10.0], [8.0, 5.0, 10.0]]), line)
    np.testing.assert_allclose(d, [3.0, 5.0, 0.0, 2.0])


def test_exclusion_zone_prism_and_line_tube_distances():
    zone = ExclusionZone("pad", SQUARE, 0.0, 3.0)
    np.testing.assert_allclose(zone.distances(np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 7.0], [5.0, 1.0, 7.0]])),
                               [0.0, 4.0, 5.0])  # above: 4 m; beside and above: hypot(3, 4)
    tube = OverheadLine("line", np.array([[0.0, -5.0, 10.0], [0.0, 5.0, 10.0]]), 2.0)
    np.testing.assert_allclose(tube.distances(np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 9.0]])), [3.0, 0.0])


def test_buried_service_height_above_its_allowed_depth():
    service = BuriedService("gas", SQUARE, 1.5, ground=0.5)
    np.testing.assert_allclose(service.lowest(1.0, 1.0), -1.0)
    above = service.heights_above(np.array([[1.0, 1.0, -0.25], [3.0, 1.0, -5.0]]))
    assert above[0] == pytest.approx(0.75) and above[1] == np.inf  # outside the polygon: no limit


def test_box_lattice_covers_every_point_of_a_box_within_its_slack():
    boxes = BoxSet(("a",), np.array([[1.0, 2.0, 3.0]]), np.eye(3)[None], np.array([[1.0, 0.3, 0.5]]))
    points, owner, slack = box_points(boxes, 0.25)
    assert (owner == 0).all() and slack <= 0.25 * math.sqrt(3) / 2 + 1e-12
    rng = np.random.default_rng(0)
    inside = boxes.centres[0] + rng.uniform(-1, 1, (2000, 3)) * boxes.half_extents[0]
    nearest = np.linalg.norm(inside[:, None, :] - points[None], axis=-1).min(axis=1)
    assert nearest.max() <= slack + 1e-9


def test_an_intrusion_needs_the_box_within_its_margin():
    boxes = BoxSet(("bucket",), np.array([[5.0, 1.0, 1.0]]), np.eye(3)[None], np.array([[0.5, 0.5, 0.5]]))
    zones = SiteZones(exclusions=(ExclusionZone("pad", SQUARE + [6.0, 0.0]),))  # x 6..8: 0.5 m from the box
    assert intrusions(zones, boxes, 0.2, step=0.1) == []
    found = intrusions(zones, boxes, 0.6, step=0.1)
    assert [(i.zone, i.kind, i.part) for i in found] == [("pad", "exclusion zone", "bucket")]
    assert 0.5 - 0.1 <= found[0].distance <= 0.5 and "'pad'" in found[0].sentence()


def test_joint_rates_are_the_cylinder_speed_over_its_moment_arm(machine):
    q = machine.mid_stroke()
    _, arms = machine.kinematics.joint_angles_and_arms(q)
    rates = joint_rate_limits(machine, q)
    assert rates[0] == pytest.approx(math.radians(55.0))  # hx300: swing.max_rate 55 deg/s
    assert rates[1] == pytest.approx(0.25 / abs(arms[0]))  # boom: max_speed 0.25 m/s
    assert rates[2] == pytest.approx(0.35 / abs(arms[1]))


def test_stopping_margin_is_the_part_speed_bound_times_the_stopping_time(machine):
    q = machine.mid_stroke()
    boxes = machine.body_boxes(q)
    names = list(boxes.names)
    speed = part_speed_bounds(machine, q)
    # the crawler only drives: 0.9 m/s (undercarriage.drive_speed); margin 0.27 m at 0.3 s
    assert speed[names.index("crawler")] == pytest.approx(0.9)
    assert stopping_margins(machine, q)[names.index("crawler")] == pytest.approx(0.27)
    # the house swings: its farthest corner from the swing axis (site z through the origin) times 55 deg/s, plus
    # the drive
    corners = boxes.corners()[names.index("house")]
    r = np.hypot(corners[:, 0], corners[:, 1]).max()
    assert speed[names.index("house")] == pytest.approx(0.9 + math.radians(55.0) * r)
    # the bucket: the swing over its corners' radius, and every arm joint over the distance from its pin
    frames = machine.link_transforms(q)
    rates = joint_rate_limits(machine, q)
    corners = boxes.corners()[names.index("bucket")]
    expected = 0.9 + rates[0] * np.hypot(corners[:, 0], corners[:, 1]).max()
    for j, link in enumerate(("boom", "stick", "bucket"), start=1):
        origin = frames[link].translation
        expected += rates[j] * np.hypot(corners[:, 0] - origin[0], corners[:, 2] - origin[2]).max()
    assert speed[names.index("bucket")] == pytest.approx(expected)
    assert STOPPING_TIME == 0.3
    np.testing.assert_allclose(stopping_margins(machine, q, time=0.5), 0.5 * speed)


def test_vertical_margin_leaves_the_swing_and_the_drive_out(machine):
    q = machine.mid_stroke()
    down = stopping_margins(machine, q, vertical=True)
    assert down[0] == 0.0 and (down <= stopping_margins(machine, q)).all()
