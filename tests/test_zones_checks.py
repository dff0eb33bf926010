"""`zones:` in a mission file: the schema's own checks and the located refusals of a mission that cannot be done
without entering a zone (executive/mission/zones.py, executive/mission/zone_checks.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from earthcut.executive.mission import load_mission
from earthcut.model.yamlfile import ConfigError

MISSION = Path(__file__).resolve().parents[1] / "missions" / "benchmarks" / "short" / "level_patch.yaml"
# level_patch: base location (0, 0), ROI 1.0 m x 1.2 m round (6.5, 0) on a 10 deg slope from x = 5 (the target
# level at 0), dump area radius 2.3 m round (4, -4.6)


def write(tmp_path: Path, zones: str, replace: dict[str, str] | None = None) -> Path:
    text = MISSION.read_text()
    for old, new in (replace or {}).items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "zones.yaml"
    path.write_text(text + "\nzones:\n" + zones)
    return path


def errors(path: Path) -> list[str]:
    with pytest.raises(ConfigError) as caught:
        load_mission(path)
    return [str(m) for m in caught.value.messages]


def line_of(path: Path, fragment: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), start=1) if fragment in line)


def test_a_mission_with_zones_clear_of_its_work_loads(tmp_path):
    path = write(tmp_path, """  exclusion:
    - {name: skip, vertices: [[-5.5, -6.8], [-3.0, -6.8], [-3.0, -4.5], [-5.5, -4.5]], z: [-1, 4]}
  overhead_lines:
    - {name: 11 kV line, points: [[6.5, -15, 14], [6.5, 15, 14]], clearance: 3}
  buried_services:
    - {name: gas main, vertices: [[6, -1], [7, -1], [7, 1], [6, 1]], depth: 1.2}
""")
    mission = load_mission(path)
    zones = mission.site_zones()
    assert [z.name for z in zones.exclusions] == ["skip"] and zones.exclusions[0].z_high == 4.0
    assert zones.lines[0].clearance == 3.0 and zones.services[0].depth == 1.2
    # the planner sees the exclusion zones and the lines with the dump area
    assert [z.name for z in mission.dump_area().keep_out] == ["skip", "11 kV line"]


def test_no_zones_section_means_no_zones():
    assert load_mission(MISSION).site_zones().empty


@pytest.mark.parametrize("zones, path, fragment", [
    ("  exclusion:\n    - {name: a, vertices: [[0, 0], [1, 0], [1, 1]], z: [3, 1]}\n", "zones.exclusion[0].z",
     "must be [low, high]"),
    ("  exclusion:\n    - {name: a, vertices: [[0, 0], [1, 0]]}\n", "zones.exclusion[0].vertices", ""),
    ("  overhead_lines:\n    - {name: l, points: [[0, 0, 9], [1, 0, 9]], clearance: 0}\n",
     "zones.overhead_lines[0].clearance", ""),
    ("  buried_services:\n    - {name: g, vertices: [[0, 0], [1, 0], [1, 1]]}\n", "zones.buried_services[0]",
     ""),
    ("  exclusion:\n    - {name: a, vertices: [[-5, 5], [-4, 5], [-4, 6]]}\n"
     "  buried_services:\n    - {name: a, vertices: [[-5, 5], [-4, 5], [-4, 6]], depth: 1}\n", "zones",
     "two zones are named 'a'"),
])
def test_the_schema_refuses_malformed_zones_where_they_are(tmp_path, zones, path, fragment):
    file = write(tmp_path, zones)
    found = errors(file)
    assert any(f": {path}" in m and fragment in m for m in found), found


def test_an_exclusion_zone_on_the_roi_is_refused_at_the_zone(tmp_path):
    path = write(tmp_path, "  exclusion:\n    - {name: trench, vertices: [[6.8, -1], [8, -1], [8, 1], [6.8, 1]]}\n")
    found = errors(path)
    assert found == [f"{path}:{line_of(path, 'trench')}:7: zones.exclusion[0]: the region of interest overlaps "
                     f"exclusion zone 'trench': it comes within 0.00 m of it at (7.00, -0.60), and the bucket works "
                     f"0.725 m beside the ROI's edge; move the zone or the ROI apart"]


def test_an_exclusion_zone_high_above_the_work_does_not_overlap_it(tmp_path):
    path = write(tmp_path, "  exclusion:\n    - {name: crane, vertices: [[6.8, -1], [8, -1], [8, 1], [6.8, 1]], "
                           "z: [15, 20]}\n")
    load_mission(path)


def test_an_overhead_line_low_over_the_roi_is_refused(tmp_path):
    path = write(tmp_path, "  overhead_lines:\n    - {name: low line, points: [[6.5, -15, 3.5], [6.5, 15, 3.5]], "
                           "clearance: 1.5}\n")
    (message,) = errors(path)
    assert message.startswith(f"{path}:{line_of(path, 'low line')}:7: zones.overhead_lines[0]: overhead line "
                              f"'low line' passes ")
    assert "from the work over the region of interest" in message and "it needs 1.5 m" in message


def test_a_target_below_a_buried_service_allowed_depth_is_refused(tmp_path):
    path = write(tmp_path, "  buried_services:\n    - {name: gas main, vertices: [[6, -1], [7, -1], [7, 1], [6, 1]], "
                           "depth: 0.3}\n")
    (message,) = errors(path)
    # the slope rises 10 deg from x = 5: at x = 7 + 0.725 (the bucket's half width) the ground is 0.49 m up and the
    # target at 0: 0.19 m below the 0.3 m the service allows
    assert f"{path}:{line_of(path, 'gas main')}:7: zones.buried_services[0]: the target cuts " in message
    assert "below the depth buried service 'gas main' allows" in message


def test_a_crawler_or_tail_swing_in_an_exclusion_zone_is_refused_at_the_base_location(tmp_path):
    path = write(tmp_path, "  exclusion:\n    - {name: hut, vertices: [[-4, 2], [-3, 2], [-3, 3], [-4, 3]]}\n"
                           "    - {name: wall, vertices: [[1, 1.5], [3, 1.5], [3, 6], [1, 6]]}\n")
    found = errors(path)
    at = f"{path}:{line_of(path, '{x: 0.0, y: 0.0}')}:5: base_locations[0]: "
    # hut: its corner (-3, 2) is hypot(3, 2) = 3.61 m from the swing axis; the tail swings to 3.20 m, and the house's
    # stopping distance there is 0.3 s x 55 deg/s x 3.20 m = 0.92 m
    assert at + ("exclusion zone 'hut' reaches into the house's tail-swing circle (3.20 m round the swing axis, "
                 "upper.tail_swing_radius) grown by its stopping distance 0.92 m: it is 3.61 m from the axis; move "
                 "the base location at least 0.52 m away from it") in found
    assert at + ("the crawler would stand in exclusion zone 'wall'; it must keep 0.27 m (its stopping distance); "
                 "move the base location") in found


def test_a_dump_site_on_an_exclusion_zone_is_refused_at_the_dump_site(tmp_path):
    path = write(tmp_path, "  exclusion:\n    - {name: skip, vertices: [[3, -6], [5, -6], [5, -5], [3, -5]]}\n")
    found = errors(path)
    assert any(m.startswith(f"{path}:{line_of(path, 'dump_site:')}:12: dump_site: the dump area overlaps exclusion "
                            f"zone 'skip'") for m in found), found


#: the dump site moved behind the machine on its left (at 139 deg): the swing from the work (0 deg) goes left over +y
#: or right over -y
BEHIND = {"area: {x: [-6, 12]": "area: {x: [-10, 12]", "dump_site: {x: 4.0, y: -4.6,": "dump_site: {x: -4.6, y: 4.0,"}
FENCE = "    - {name: fence, vertices: [[1.2, 4.2], [2.2, 4.2], [2.2, 5.2], [1.2, 5.2]]}\n"
SHED = "    - {name: shed, vertices: [[1.2, -4.2], [2.2, -4.2], [2.2, -5.2], [1.2, -5.2]]}\n"


def test_a_swing_blocked_both_ways_is_refused_at_the_base_location(tmp_path):
    path = write(tmp_path, "  exclusion:\n" + FENCE + SHED, BEHIND)
    (message,) = errors(path)
    assert message.startswith(f"{path}:{line_of(path, '{x: 0.0, y: 0.0}')}:5: base_locations[0]: the arm cannot swing "
                              f"between its work and the dump site without passing over an exclusion zone: swinging "
                              f"left (anticlockwise) from the work over 'fence', right over 'shed'"), message


def test_one_way_blocked_is_not_refused(tmp_path):
    load_mission(write(tmp_path, "  exclusion:\n" + SHED, BEHIND))
    load_mission(write(tmp_path, "  exclusion:\n" + FENCE, BEHIND))
