"""Terrain specs, grids and trajectories: the shared data every component reads."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import TypeAdapter

from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.terrain import TerrainSpec, heights, rasterize
from earthcut.model.trajectory import Trajectory

terrain = TypeAdapter(TerrainSpec)


def test_slope_rises_at_its_angle_between_toe_and_top():
    spec = terrain.validate_python({"kind": "slope", "angle": 45, "toe": 5.0, "height": 1.5, "base_height": 0.2})
    x = np.array([0.0, 5.0, 5.5, 6.5, 9.0])
    np.testing.assert_allclose(heights(spec, x, np.zeros(5)), [0.2, 0.2, 0.7, 1.7, 1.7])
    turned = terrain.validate_python({"kind": "slope", "angle": 30, "direction": 90, "toe": 0.0, "height": 2})
    assert heights(turned, 0.0, 1.0) == pytest.approx(math.tan(math.radians(30)))


def test_vertical_wall_and_crater():
    wall = terrain.validate_python({"kind": "slope", "angle": 90, "toe": 1.0, "height": 2.0})
    np.testing.assert_allclose(heights(wall, np.array([0.9, 1.1]), 0.0), [0.0, 2.0])
    crater = terrain.validate_python({"kind": "slope_crater", "angle": 20, "toe": 50, "height": 1,
                                      "crater_centre": [2, 3], "crater_radius": 1.0, "crater_depth": 0.5})
    assert heights(crater, 2.0, 3.0) == pytest.approx(-0.5)
    assert heights(crater, 3.5, 3.0) == pytest.approx(0.0)


def test_uneven_noise_is_seeded_and_has_its_amplitude():
    spec = {"kind": "uneven", "base": {"kind": "plane", "height": 1.0}, "amplitude": 0.1, "wavelength": 2.0}
    a = terrain.validate_python({**spec, "seed": 1})
    b = terrain.validate_python({**spec, "seed": 1})
    c = terrain.validate_python({**spec, "seed": 2})
    grid = GridSpec.covering((0, 40), (0, 40), 0.25)
    za, zb, zc = rasterize(a, grid), rasterize(b, grid), rasterize(c, grid)
    np.testing.assert_array_equal(za, zb)
    assert not np.allclose(za, zc)
    assert np.mean(za) == pytest.approx(1.0, abs=0.03)
    assert np.std(za) == pytest.approx(0.1, rel=0.3)


def test_heightmap_file_is_interpolated(tmp_path):
    values = np.array([[0.0, 1.0], [2.0, 3.0]])
    np.save(tmp_path / "h.npy", values)
    spec = terrain.validate_python({"kind": "heightmap", "file": str(tmp_path / "h.npy"), "origin": [0, 0], "cell": 1})
    assert heights(spec, 0.5, 0.5) == pytest.approx(1.5)
    assert heights(spec, -5.0, 0.0) == pytest.approx(0.0)  # beyond the file: border value
    assert heights(spec, 5.0, 5.0) == pytest.approx(3.0)  # beyond a corner: the corner value
    assert heights(spec, -0.4, 0.5) == pytest.approx(1.0)  # between the edge and the first centre column


def test_slope_over_90_degrees_is_rejected():
    with pytest.raises(Exception, match="less than or equal to 90"):
        terrain.validate_python({"kind": "slope", "angle": 95, "toe": 0, "height": 1})


def test_grid_indices_and_bilinear_sampling():
    grid = GridSpec.covering((-2.0, 2.0), (0.0, 1.0), 0.5)
    assert grid.shape == (2, 8)
    iy, ix, inside = grid.cell_of(np.array([[-1.9, 0.1], [1.99, 0.99], [2.5, 0.5]]))
    np.testing.assert_array_equal(ix[:2], [0, 7])
    np.testing.assert_array_equal(iy[:2], [0, 1])
    np.testing.assert_array_equal(inside, [True, True, False])
    flat, _ = grid.flat_index(np.array([[2.5, 0.5]]))
    assert flat[0] == grid.size  # off-grid points go to the spare slot
    xs, ys = grid.centres()
    plane = 2.0 * xs + 3.0 * ys  # bilinear interpolation is exact on planes
    pts = np.array([[0.1, 0.4], [-1.3, 0.6], [1.6, 0.3]])
    np.testing.assert_allclose(grid.sample(plane, pts), 2.0 * pts[:, 0] + 3.0 * pts[:, 1])
    # a NaN point (a ray that met no ground) samples as off the grid, it does not index garbage
    assert np.isnan(grid.sample(plane, np.array([[np.nan, 0.5], [0.2, np.nan]]))).all()
    sub, window = grid.crop((-1.0, 1.0), (0.0, 1.0))
    np.testing.assert_allclose(plane[window], 2.0 * sub.centres()[0] + 3.0 * sub.centres()[1])
    hm = HeightMap(grid, plane, np.full(grid.shape, np.inf))
    assert not hm.known().any()


def test_trajectory_sampling_and_velocity():
    traj = Trajectory(np.array([0.0, 1.0, 3.0]), np.array([[0, 1, 1, 1], [1, 1, 1, 1], [1, 2, 1, 1]], float))
    np.testing.assert_allclose(traj.sample([0.5, 2.0, 10.0]), [[0.5, 1, 1, 1], [1, 1.5, 1, 1], [1, 2, 1, 1]])
    np.testing.assert_allclose(traj.velocity([0.5, 2.0, 10.0]), [[1, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0, 0]])
    joined = traj.then(Trajectory(np.array([0.0, 2.0]), np.array([[1, 2, 1, 1], [1, 2, 2, 1]], float)))
    assert joined.duration == pytest.approx(5.0)
    with pytest.raises(ValueError):
        Trajectory(np.array([0.0, 0.0]), np.zeros((2, 4)))
