"""Soil model of the simulator: cutting, capacity, spilling, piles, repose, bedrock, mass conservation,
digging resistance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.backends.sim.earthmoving import digging_force, fee
from earthcut.backends.sim.repose import Repose, relax_arrays
from earthcut.backends.sim.soil import Edge, SoilModel, deposit_pile, swept_cells
from earthcut.backends.sim.soil_presets import preset
from earthcut.backends.sim.terrain import Terrain
from earthcut.model.grid import GridSpec

CELL = 0.05
WIDTH = 1.45
TOWARD_MACHINE = np.array([-1.0, 0.0])


def flat(size: float = 12.0, height: float = 0.0, rock: float | None = None) -> Terrain:
    grid = GridSpec.covering((0.0, size), (-size / 2, size / 2), CELL)
    heights = np.full(grid.shape, height)
    return Terrain(grid, heights, None if rock is None else np.full(grid.shape, rock))


def edge(x: float, z: float, y: float = 0.0) -> Edge:
    return Edge(np.array([x, y - WIDTH / 2, z]), np.array([x, y + WIDTH / 2, z]), TOWARD_MACHINE)


def drag(model: SoilModel, x0: float, x1: float, z_of_x, steps: int = 150) -> None:
    xs = np.linspace(x0, x1, steps + 1)
    for k in range(steps):
        model.cut(edge(xs[k], z_of_x(xs[k])), edge(xs[k + 1], z_of_x(xs[k + 1])), now=0.01 * k)


def model(terrain: Terrain, capacity: float = 100.0) -> SoilModel:
    return SoilModel(terrain, capacity, swell=1.0, spill_angle=math.radians(30), tan_repose=math.tan(math.radians(35)))


def test_cut_lowers_exactly_the_swept_cells_to_the_edge_path():
    terrain = flat()
    soil = model(terrain)
    z_of_x = lambda x: -0.10 - 0.05 * (8.0 - x)  # noqa: E731 - the edge descends as it comes in
    drag(soil, 8.0, 5.0, z_of_x)
    xs, ys = terrain.grid.centres()
    tol = 1e-9
    swept = (xs >= 5.0 - tol) & (xs <= 8.0 + tol) & (np.abs(ys) <= WIDTH / 2 + tol)
    assert swept.sum() == 60 * 30  # 3 m x 1.45 m of 5 cm cells (edge ends on cell centres)
    np.testing.assert_allclose(terrain.heights[swept], z_of_x(xs[swept]), atol=1e-12)
    assert np.all(terrain.heights[~swept] == 0.0)  # nothing else changed
    assert soil.bucket == pytest.approx(-(z_of_x(xs[swept])).sum() * CELL**2, rel=1e-12)


def test_swept_cells_follow_a_swinging_edge():
    """An edge rotating about a pivot (a swing) sweeps an annular sector, cell centres tested exactly."""
    terrain = flat(size=20.0)
    centre = np.array([0.0, 0.0])
    angles = np.linspace(-0.2, 0.2, 41)
    hits = set()
    for a0, a1 in zip(angles[:-1], angles[1:]):
        def at(a: float) -> Edge:
            d = np.array([math.cos(a), math.sin(a)])
            return Edge(np.r_[centre + 6.0 * d, -0.2], np.r_[centre + 7.45 * d, -0.2], np.array([-d[1], d[0]]))
        iy, ix, z = swept_cells(terrain, at(a0), at(a1))
        assert np.all(z == -0.2)
        hits.update(zip(iy.tolist(), ix.tolist()))
    xs, ys = terrain.grid.centres()
    r, phi = np.hypot(xs, ys), np.arctan2(ys, xs)
    expected = (r >= 6.0 + 1e-6) & (r <= 7.45 - 1e-6) & (phi >= -0.2 + 1e-6) & (phi <= 0.2 - 1e-6)
    got = np.zeros(terrain.grid.shape, bool)
    got[tuple(np.array(sorted(hits)).T)] = True
    assert np.all(got[expected])  # every cell well inside the sector is swept
    boundary = (r >= 6.0 - 0.01) & (r <= 7.45 + 0.01) & (phi >= -0.2 - 0.002) & (phi <= 0.2 + 0.002)
    assert not np.any(got & ~boundary)  # and nothing outside it (chords: within 1 cm)


def test_bucket_capacity_limits_fill_and_the_excess_piles_ahead():
    terrain = flat()
    capacity = 1.0
    soil = model(terrain, capacity=capacity)
    total = soil.total_volume()
    drag(soil, 8.0, 4.0, lambda x: -0.4)  # 4 m x 1.45 m x 0.4 m = 2.3 m^3 of cut
    soil.flush()
    assert soil.bucket == pytest.approx(capacity, abs=1e-12)
    assert soil.total_volume() == pytest.approx(total, abs=1e-9)
    xs, ys = terrain.grid.centres()
    raised = terrain.heights > 1e-9
    assert raised.any()
    # the pushed soil piles just ahead of where the edge stopped (toward the machine), slumping a little back
    centre = (xs * terrain.heights)[raised].sum() / terrain.heights[raised].sum()
    assert 3.5 < centre < 4.0 and xs[raised].max() < 5.0 and xs[raised].min() > 2.5
    assert terrain.loose[raised].min() > 0.0  # pushed soil is loose


def test_dragging_the_bucket_backwards_pushes_instead_of_filling():
    terrain = flat()
    soil = model(terrain)
    xs = np.linspace(5.0, 6.0, 41)
    for k in range(40):
        soil.cut(edge(xs[k], -0.2), edge(xs[k + 1], -0.2), now=0.0)  # heel first, facing the other way
    soil.flush()
    assert soil.bucket == 0.0
    assert terrain.volume() == pytest.approx(0.0, abs=1e-9)  # all of it moved, none entered the bucket


def test_bedrock_is_never_cut():
    terrain = flat(rock=-0.15)
    soil = model(terrain)
    drag(soil, 8.0, 5.0, lambda x: -0.4)
    assert terrain.heights.min() == pytest.approx(-0.15, abs=1e-12)
    assert soil.bucket == pytest.approx(0.15 * 60 * 30 * CELL**2, rel=1e-9)


def test_spilling_when_tilted_and_landing_below_the_edge_conserves_volume():
    terrain = flat()
    soil = model(terrain, capacity=1.0)
    soil.bucket = 0.8
    total = soil.total_volume()
    lip = edge(6.0, 2.0)
    assert soil.carry(lip, math.radians(20.0), cutting=False, dt=0.01, now=0.0) == 0.0  # upright: holds
    assert soil.carry(lip, math.radians(150.0), cutting=True, dt=0.01, now=0.0) == 0.0  # in the cut: supported
    now = 0.0
    for _ in range(200):  # 2 s wide open
        now += 0.01
        soil.carry(lip, math.radians(150.0), cutting=False, dt=0.01, now=now)
        soil.land(now)
        assert soil.total_volume() == pytest.approx(total, abs=1e-12)
    soil.land(now + 1.0)
    assert soil.bucket == 0.0 and not soil.airborne
    assert terrain.volume() == pytest.approx(0.8, abs=1e-12)
    xs, ys = terrain.grid.centres()
    pile = terrain.heights > 1e-6
    assert abs(xs[pile].mean() - 6.0) < 0.05 and abs(ys[pile].mean()) < 0.05  # below the lip
    # a tilted-but-not-inverted bucket keeps part of its load
    assert 0.0 < soil.holding_capacity(math.radians(90.0)) < soil.capacity


def test_pile_deposit_is_exact_and_at_the_angle_of_repose():
    terrain = flat()
    tan = math.tan(math.radians(35))
    for volume in (1e-4, 0.02, 1.3):
        before = terrain.volume()
        assert deposit_pile(terrain, np.array([6.0, 0.0]), np.array([6.0, 0.0]), volume, tan) == 0.0
        assert terrain.volume() - before == pytest.approx(volume, rel=1e-12, abs=1e-15)
    # the big pile's flank rises at the repose angle (8-neighbour slope)
    h = terrain.heights
    slope = np.abs(np.diff(h, axis=1)).max() / CELL
    assert slope == pytest.approx(tan, rel=0.05)
    assert deposit_pile(terrain, np.array([-5.0, 0.0]), np.array([-5.0, 0.5]), 0.3, tan) == 0.3  # off the grid


def max_slope(h: np.ndarray) -> float:
    """Largest slope to any of the 8 neighbours."""
    s = [np.abs(np.diff(h, axis=a)).max() / CELL for a in (0, 1)]
    s.append(np.abs(h[1:, 1:] - h[:-1, :-1]).max() / (CELL * math.sqrt(2)))
    s.append(np.abs(h[1:, :-1] - h[:-1, 1:]).max() / (CELL * math.sqrt(2)))
    return max(s)


def test_repose_relaxation_converges_to_the_angle_of_repose():
    grid = GridSpec.covering((0.0, 6.0), (0.0, 6.0), CELL)
    heights = np.zeros(grid.shape)
    heights[55:65, 55:65] = 1.5  # a loose column 0.5 m square, 1.5 m tall
    terrain = Terrain(grid, heights, loose=heights.copy())
    volume = terrain.volume()
    repose = math.radians(34.0)
    relax = Repose(terrain, repose, math.radians(65.0))
    sweeps = relax.settle(max_sweeps=20_000)
    assert sweeps < 20_000
    assert terrain.volume() == pytest.approx(volume, rel=1e-12)
    tan = math.tan(repose)
    assert max_slope(terrain.heights) <= tan * (1 + 1e-3) + 1e-4 / CELL
    assert max_slope(terrain.heights) >= 0.95 * tan  # it stops at the angle, not flatter
    assert terrain.heights.max() < 1.0  # the column collapsed into a cone


def test_intact_ground_stands_steeper_than_loose_soil_up_to_its_cut_face_angle():
    grid = GridSpec.covering((0.0, 4.0), (0.0, 1.0), CELL)
    xs, _ = grid.centres()
    for angle, moves in ((45.0, False), (80.0, True)):
        heights = np.clip((xs - 2.0) * math.tan(math.radians(angle)), 0.0, 1.0)
        terrain = Terrain(grid, heights)
        before = terrain.heights.copy()
        Repose(terrain, math.radians(34.0), math.radians(60.0)).settle(max_sweeps=5000)
        if moves:
            assert np.abs(terrain.heights - before).max() > 0.01
            assert max_slope(terrain.heights) <= math.tan(math.radians(60.0)) * 1.001 + 1e-4 / CELL
            assert terrain.loose.max() > 0.0  # what slid is loose now
        else:
            assert np.array_equal(terrain.heights, before)  # a 45 deg cut face in intact soil stands
        assert terrain.volume() == pytest.approx(float(before.sum()) * CELL**2, rel=1e-12)


def test_relaxation_never_moves_bedrock():
    h = np.zeros((20, 20))
    h[8:12, 8:12] = 1.0
    rock = h.copy()  # all of it rock
    loose = np.zeros_like(h)
    changed, _ = relax_arrays(h, loose, rock, CELL, 0.7, 1.2, 50)
    assert not changed.any() and h[8:12, 8:12].min() == 1.0


def test_scalar_height_is_the_bilinear_sample():
    """``height_at`` (the simulator's per-step lookups) gives exactly what ``sample`` gives, off the grid too."""
    rng = np.random.default_rng(4)
    terrain = flat(size=4.0)
    terrain.heights[:] = rng.normal(size=terrain.heights.shape)
    x0, x1, y0, y1 = terrain.grid.extent
    pts = rng.uniform([x0 - 1.0, y0 - 1.0], [x1 + 1.0, y1 + 1.0], (2000, 2))
    pts = np.concatenate([pts, [[terrain.x_first, terrain.y_first], [x1, y1], [x0, y0]]])
    scalar = np.array([terrain.height_at(x, y) for x, y in pts])
    assert np.array_equal(scalar, terrain.sample(pts[:, 0], pts[:, 1]))


# ---------------------------------------------------------------------- digging resistance, by hand

RAKE = math.radians(45.0)
BUCKET_LENGTH = 0.9
EDGE = 0.08  # the lip and teeth's frontal thickness the simulator assumes for its penetration term [m] [E]
BETAS = np.radians(np.arange(1.0, 89.0, 0.001))  # failure-plane angles tried: 0.001 deg apart


def reece_factors(rho: float, phi: float, delta: float, beta: np.ndarray) -> dict[str, np.ndarray]:
    """The FEE's N factors in closed form (Reece 1965; McKyes 1985; ../shared/reference/machine-data.md),
    with D = cos(rho + delta) + sin(rho + delta) cot(beta + phi); ``acc`` is McKyes' inertia factor."""
    cot = lambda a: 1.0 / np.tan(a)  # noqa: E731
    d = np.cos(rho + delta) + np.sin(rho + delta) * cot(beta + phi)
    return {"gamma": (cot(rho) + cot(beta)) / (2.0 * d), "c": (1.0 + cot(beta) * cot(beta + phi)) / d,
            "q": (cot(rho) + cot(beta)) / d, "a": (1.0 - cot(rho) * cot(beta + phi)) / d,
            "acc": (np.tan(beta) + cot(beta + phi)) / (d * (1.0 + np.tan(beta) * cot(rho)))}


def fee_by_hand(soil, depth: float, q: float = 0.0, speed: float = 0.0) -> tuple[float, float]:
    """P = w (gamma d^2 N_gamma + c d N_c + c_a d N_a + q d N_q + gamma v^2 / g d N_acc), least over beta [N, deg]."""
    n = reece_factors(RAKE, math.radians(soil.friction_deg), math.radians(soil.wall_friction_deg), BETAS)
    gamma, c, ca = soil.unit_weight_kn * 1e3, soil.cohesion_kpa * 1e3, soil.adhesion_kpa * 1e3
    p = WIDTH * (gamma * depth**2 * n["gamma"] + c * depth * n["c"] + ca * depth * n["a"] + q * depth * n["q"]
                 + gamma * speed**2 / 9.81 * depth * n["acc"])
    p = np.where((n["gamma"] > 0) & np.isfinite(p) & (p > 0), p, np.inf)
    k = int(np.argmin(p))
    return float(p[k]), math.degrees(BETAS[k])


def bucket_by_hand(soil, depth: float, bucket: float, speed: float) -> tuple[float, float]:
    """What the simulator adds to the FEE for a bucket (backends/sim/earthmoving.py's docstring), by hand:
    surcharge q = gamma V / (w L) from the soil inside; the edge pushed through the soil at its bearing
    capacity w t (c N_c + gamma d N_q) with Prandtl's N_q = e^(pi tan phi) tan^2(45 + phi/2),
    N_c = (N_q - 1) cot phi; the fill dragged along the shell gamma V tan delta; and 30 % more per m/s.
    P acts at delta from the blade's normal: along = P sin(rho + delta) + penetration + fill, normal = P
    cos(rho + delta). Returns (along, normal) [N]."""
    gamma, c = soil.unit_weight_kn * 1e3, soil.cohesion_kpa * 1e3
    phi, delta = math.radians(soil.friction_deg), math.radians(soil.wall_friction_deg)
    p, _ = fee_by_hand(soil, depth, gamma * bucket / (WIDTH * BUCKET_LENGTH), speed)
    n_q = math.exp(math.pi * math.tan(phi)) * math.tan(math.pi / 4 + phi / 2) ** 2
    n_c = (n_q - 1.0) / math.tan(phi)
    penetration = WIDTH * EDGE * (c * n_c + gamma * depth * n_q)
    fill = gamma * bucket * math.tan(delta)
    rate = 1.0 + 0.3 * speed
    return rate * (p * math.sin(RAKE + delta) + penetration + fill), rate * p * math.cos(RAKE + delta)


#: The hand calculation written out, w = 1.45 m, rho = 45 deg (kN and deg, as the functions above give them).
#: loam: gamma 15 kN/m^3, c 20 kPa, c_a 8 kPa, phi 20 deg, delta 10 deg. At d = 0.3 m the least P is at
#:   beta = 44.09 deg, where N_gamma = 1.046, N_c = 1.546, N_a = 0.529:
#:   P = 1.45 (15 x 0.3^2 x 1.046 + 20 x 0.3 x 1.546 + 8 x 0.3 x 0.529) = 1.45 (1.412 + 9.273 + 1.270) = 17.34 kN.
#:   Prandtl: N_q = e^(pi tan 20) tan^2 55 = 6.399, N_c = 5.399 / tan 20 = 14.83; penetration =
#:   1.45 x 0.08 (20 x 14.83 + 15 x 0.3 x 6.399) = 37.76 kN; along = 17.34 sin 55 + 37.76 = 51.96 kN,
#:   normal = 17.34 cos 55 = 9.94 kN.
#: sandy loam: gamma 15, c 10, c_a 4, phi 35, delta 22: at d = 0.3 m beta = 33.14 deg, N_gamma = 1.666,
#:   N_c = 2.124, N_a = 0.788: P = 1.45 (2.249 + 6.372 + 0.946) = 13.87 kN; N_q = 33.30, N_c = 46.12.
HAND = [  # soil, depth [m], bucket soil [m^3], speed [m/s], P [kN], beta [deg], along [kN], normal [kN]
    ("loam", 0.3, 0.0, 0.0, 17.34, 44.09, 51.96, 9.94),
    ("loam", 0.5, 0.0, 0.0, 31.17, 44.06, 65.51, 17.88),
    ("loam", 0.3, 0.6, 0.0, 23.61, 43.95, 58.69, 13.54),
    ("loam", 0.3, 0.0, 1.0, 17.84, 43.82, 68.08, 13.30),  # docs/sim.md: ~70 kN in all
    ("loam", 0.5, 0.0, 1.0, 32.01, 43.80, 86.07, 23.87),  # ~90 kN
    ("sandy_loam", 0.3, 0.0, 0.0, 13.87, 33.14, 83.65, 5.42),
    ("sandy_loam", 0.5, 0.0, 0.0, 26.74, 33.01, 107.09, 10.45),
    ("sandy_loam", 0.5, 0.6, 0.0, 43.39, 32.61, 126.05, 16.95),
    ("sandy_loam", 0.3, 0.0, 1.0, 14.43, 32.80, 109.42, 7.33),
    ("sandy_loam", 0.5, 0.0, 1.0, 27.67, 32.70, 140.32, 14.05),
]


@pytest.mark.parametrize("name, depth, bucket, speed, p_kn, beta_deg, along_kn, normal_kn", HAND)
def test_digging_resistance_is_the_hand_calculated_fee(name, depth, bucket, speed, p_kn, beta_deg, along_kn,
                                                       normal_kn):
    """The simulator's FEE and bucket resistance against the hand calculation above, soil by soil and depth by
    depth. The written numbers are 4 figures of the calculation (0.1 %); the simulator picks beta on a 0.5 deg
    grid, which moves the least P by under 0.01 % (it is flat there): 0.1 % allowed."""
    soil = preset(name)
    q = soil.gamma * bucket / (WIDTH * BUCKET_LENGTH)
    p, beta = fee_by_hand(soil, depth, q, speed)
    along, normal = bucket_by_hand(soil, depth, bucket, speed)
    assert (p / 1e3, beta) == (pytest.approx(p_kn, abs=0.006), pytest.approx(beta_deg, abs=0.006))
    assert (along / 1e3, normal / 1e3) == (pytest.approx(along_kn, abs=0.006), pytest.approx(normal_kn, abs=0.006))
    sim_p, sim_beta = fee(soil, depth, WIDTH, RAKE, speed, q)
    assert sim_p == pytest.approx(p, rel=1e-3) and abs(math.degrees(sim_beta) - beta) <= 0.5
    force = digging_force(soil, depth, WIDTH, RAKE, speed, bucket, BUCKET_LENGTH)
    assert force.along == pytest.approx(along, rel=1e-3) and force.normal == pytest.approx(normal, rel=1e-3)


def test_digging_resistance_grows_with_depth_speed_and_fill_and_is_nil_out_of_the_soil():
    soil = preset("loam")
    shallow = digging_force(soil, 0.3, WIDTH, RAKE, 1.0, 0.0, BUCKET_LENGTH)
    assert digging_force(soil, 0.5, WIDTH, RAKE, 1.0, 0.0, BUCKET_LENGTH).along > shallow.along  # deeper: more
    assert digging_force(soil, 0.3, WIDTH, RAKE, 0.2, 0.0, BUCKET_LENGTH).along < shallow.along  # slower: less
    assert digging_force(soil, 0.3, WIDTH, RAKE, 1.0, 0.8, BUCKET_LENGTH).along > shallow.along  # fuller: more
    assert digging_force(soil, 0.0, WIDTH, RAKE, 1.0, 0.0, BUCKET_LENGTH).along == 0.0
