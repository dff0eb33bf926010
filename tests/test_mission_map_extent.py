"""The map covers the site: the loader fills the mapping plugin's extent from ``site.area``.

A new user moved a valid mission to x = 10..34 m: it validated, and the map (then
always +-20 m) fused 599 of 30,709 points. Known answers: the site area written in
the file, and points laid over that area by hand.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mapping_scenes as ms
from executive_fakes import FakeMapper, fake_registry

from earthcut.executive.mission import load_mission
from earthcut.executive.registry import using
from earthcut.model.frames import Transform
from earthcut.model.messages import LidarScan
from earthcut.model.yamlfile import ConfigError
from earthcut.plugins.mapping.kalman_grid import KalmanGridMapper

QUICK = (Path(__file__).resolve().parents[1] / "missions" / "quick.yaml").read_text()
MOVED = (QUICK.replace("area: {x: [-6, 12], y: [-7, 7]}", "area: {x: [10, 34], y: [-7, 7]}")
         .replace("toe: 5.0", "toe: 21.0").replace("centre: [7.0, 0.0]", "centre: [23.0, 0.0]")
         .replace("{x: 0.0, y: 0.0}", "{x: 16.0, y: 0.0}").replace("{x: 4.0, y: -4.6,", "{x: 20.0, y: -4.6,"))


@pytest.fixture(autouse=True)
def registry():
    with using(fake_registry()) as reg:
        reg.add("mapping", "kalman_grid", KalmanGridMapper)
        yield reg


def load_text(tmp_path: Path, text: str):
    path = tmp_path / "m.yaml"
    path.write_text(text)
    return load_mission(path)


def with_mapping_config(text: str, config: str) -> str:
    return text.replace("  mapping: kalman_grid\n", f"  mapping:\n    name: kalman_grid\n    config: {config}\n")


def test_the_extent_defaults_to_the_site_area(tmp_path):
    config = load_text(tmp_path, QUICK).plugins["mapping"].config
    assert isinstance(config, KalmanGridMapper.Config)
    assert config.x_range == (-6.0, 12.0) and config.y_range == (-7.0, 7.0)  # quick.yaml's site.area


def test_a_given_extent_is_kept_and_the_other_axis_filled(tmp_path):
    config = load_text(tmp_path, with_mapping_config(QUICK, "{x_range: [0, 15], cell: 0.2}")).plugins["mapping"].config
    assert config.x_range == (0.0, 15.0) and config.y_range == (-7.0, 7.0) and config.cell == 0.2


def test_a_moved_mission_maps_all_its_site(tmp_path, machine):
    mission = load_text(tmp_path, MOVED)
    mapper = KalmanGridMapper(machine, mission.plugins["mapping"].config)
    # points laid over the whole site area (1 cm inside its edges), seen from 10 m up
    rng = np.random.default_rng(0)
    xy = rng.uniform([10.01, -6.99], [33.99, 6.99], (30_000, 2))
    pose = Transform(np.eye(3), np.array([22.0, 0.0, 10.0]))
    points = np.column_stack([xy, np.zeros(len(xy))]) - pose.translation
    scan = LidarScan("cabin_lidar", 0.1, points, pose, ms.raised_pose(180.0), mission.base_poses()[0])
    stats = mapper.update([scan], time=0.1)
    assert stats.off_grid == 0
    assert stats.fused + stats.rejected_body == len(xy)  # every point on the map (the machine's own footprint aside)
    assert stats.fused > 0.9 * len(xy)


def test_an_extent_that_misses_the_roi_is_a_located_error(tmp_path):
    text = with_mapping_config(MOVED, "{y_range: [-20, 20], x_range: [-20, 20]}")
    with pytest.raises(ConfigError) as exc:
        load_text(tmp_path, text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if "config: {y_range" in row)
    column = text.splitlines()[line - 1].index("[-20, 20]}") + 1  # x_range's value, the second [-20, 20]
    messages = [str(m) for m in exc.value.messages]
    assert messages == [f"{tmp_path / 'm.yaml'}:{line}:{column}: plugins.mapping.config.x_range: the map's extent "
                        "[-20, 20] does not cover the ROI (x 22 to 24 m); leave x_range out to map the site area "
                        "(x 10 to 34 m)"]


def test_an_extent_that_covers_the_roi_is_accepted(tmp_path):
    config = load_text(tmp_path, with_mapping_config(MOVED, "{x_range: [20, 26]}")).plugins["mapping"].config
    assert config.x_range == (20.0, 26.0) and config.y_range == (-7.0, 7.0)


def test_a_site_too_large_for_the_map_names_the_filled_extent(tmp_path):
    text = with_mapping_config(QUICK, "{cell: 0.01}")  # 18 m x 14 m at 1 cm: 2.5 M cells, fine
    assert load_text(tmp_path, text).plugins["mapping"].config.cell == 0.01
    big = text.replace("area: {x: [-6, 12], y: [-7, 7]}", "area: {x: [-6, 100], y: [-7, 60]}")
    with pytest.raises(ConfigError) as exc:
        load_text(tmp_path, big.replace("site:\n", "site:\n  cell: 1.0\n").replace("  cell: 0.1\n", ""))
    assert any("plugins.mapping.config" in str(m) and "from site.area" in str(m) for m in exc.value.messages)


def test_a_mapping_plugin_without_an_extent_is_left_alone(tmp_path, registry):
    registry.add("mapping", "kalman_grid", FakeMapper)
    config = load_text(tmp_path, QUICK).plugins["mapping"].config
    assert isinstance(config, FakeMapper.Config) and not hasattr(config, "x_range")
