"""Relocalisation after a crawler move: scan registration, and odometry kept where it cannot be trusted.

Known answers from the simulator's own LiDAR model (backends/sim/lidar.py): the cabin
LiDAR casts against a Terrain and the machine's body boxes (so about a third of its returns
are self-hits), from the true crawler pose; the scans are posed from a drifted odometry
pose, as the backend poses them. The site is missions/slope45.yaml's (a 40 deg bank from
x = 4.2 m rising 2.4 m, 5 cm / 1.5 m uneven ground, 0.1 m cells); the crawler moves 1.1 m
sideways between the paper's first two base locations. Truth: ``BaseCorrection.between``
the odometry and the true pose, judged with ``pose_error``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import TypeAdapter

from earthcut.backends.sim.lidar import LidarSensor, TerrainBlocks
from earthcut.backends.sim.terrain import Terrain
from earthcut.model import load_machine
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.model.localisation import BaseCorrection, pose_error
from earthcut.model.messages import LidarScan
from earthcut.model.terrain import TerrainSpec, rasterize
from earthcut.plugins.mapping.config import RelocalisationConfig
from earthcut.plugins.mapping.kalman_grid import KalmanGridMapper
from earthcut.plugins.mapping.relocalisation import Relocalisation, ground_points, relocalise

SLOPE45 = Path(__file__).resolve().parents[1] / "missions" / "slope45.yaml"
BEFORE, AFTER = BasePose(-1.0, 2.4), BasePose(-1.0, 3.5)  # base locations 1 and 2 of slope45
#: odometry's error at the end of the move: along it (y), across it (x), heading
ALONG, ACROSS, HEADING_DEG = 0.3, 0.15, 2.0
POSITION_TOL, HEADING_TOL = 0.05, math.radians(0.3)
REVOLUTIONS = 3  # cabin LiDAR scans on each side of the move (0.3 s at 10 Hz)
DEFAULT = RelocalisationConfig()


@lru_cache(maxsize=1)
def machine():
    return load_machine()


@lru_cache(maxsize=1)
def site() -> tuple[GridSpec, dict]:
    """slope45's site section (read directly: only the ground matters here)."""
    section = yaml.safe_load(SLOPE45.read_text())["site"]
    area = section["area"]
    return GridSpec.covering(tuple(area["x"]), tuple(area["y"]), float(section["cell"])), section["ground"]


GROUNDS = {
    "slope45": None,  # the mission's own ground
    "flat": {"kind": "plane", "height": 0.0},
    "inclined_plane": {"kind": "slope", "angle": 8.0, "toe": -100.0, "height": 100.0},  # one plane across the site
    "smooth_bank": {"kind": "slope", "angle": 40.0, "toe": 4.2, "height": 2.4},  # the bank without its bumps
}


class Scene:
    """A terrain and the cabin LiDAR over it, with the arm in its travel pose."""

    def __init__(self, ground: str):
        grid, spec = site()
        heights = rasterize(TypeAdapter(TerrainSpec).validate_python(GROUNDS[ground] or spec), grid)
        self.terrain = Terrain(grid, heights)
        self.blocks = TerrainBlocks(self.terrain)
        m = machine()
        self.lidar = LidarSensor("cabin_lidar", m.spec.sensors.cabin_lidar)
        self.rigid = tuple(i for i, link in enumerate(m.bodies.links) if link == m.spec.sensors.cabin_lidar.link)
        self.q = m.kinematics.ik_one(3.0, 2.5, math.radians(-90.0), swing=0.0)  # bucket pulled in

    def on_ground(self, base: BasePose) -> BasePose:
        return BasePose(base.x, base.y, self.terrain.height_at(base.x, base.y), base.yaw)

    def scans(self, true: BasePose, posed: BasePose, rng: np.random.Generator, bodies: bool = True,
              n: int = REVOLUTIONS) -> list[LidarScan]:
        """Revolutions cast from the true pose (hitting the machine's boxes if ``bodies``), posed from ``posed``."""
        m = machine()
        pose = m.sensor_transform("cabin_lidar", self.q, true)
        boxes = m.body_boxes(self.q, true) if bodies else None
        rigid = self.rigid if bodies else ()
        return [LidarScan("cabin_lidar", 0.1 * k, self.lidar.scan(self.terrain, self.blocks, pose, boxes, rng, 1.0,
                                                                   (), rigid),
                          m.sensor_transform("cabin_lidar", self.q, posed), self.q, posed) for k in range(n)]


@lru_cache(maxsize=None)
def scene(ground: str) -> Scene:
    return Scene(ground)


def drifted(truth: BasePose, along: float = ALONG, across: float = ACROSS, heading_deg: float = HEADING_DEG):
    return BasePose(truth.x + across, truth.y + along, truth.z, truth.yaw + math.radians(heading_deg))


def move(ground: str = "slope45", seed: int = 0, bodies: bool = True, **error: float):
    """Scans before (true pose) and after (odometry pose) the move, the after-scans' odometry pose and the truth."""
    sc = scene(ground)
    rng = np.random.default_rng(seed)
    start, truth = sc.on_ground(BEFORE), sc.on_ground(AFTER)
    odometry = drifted(truth, **error)
    return sc.scans(start, start, rng, bodies), sc.scans(truth, odometry, rng, bodies), odometry, truth


def errors(result: Relocalisation, odometry: BasePose, truth: BasePose) -> tuple[tuple[float, float], ...]:
    """pose_error of the accepted estimate and of the candidate fit (also when refused)."""
    candidate = result.candidate or BaseCorrection()
    return pose_error(result.correction.pose(odometry), truth), pose_error(candidate.pose(odometry), truth)


# ------------------------------------------------------------------ 1: a drifted move is corrected


@pytest.mark.parametrize("seed, error", [(0, {}), (1, {}), (2, dict(along=-0.25, across=0.2, heading_deg=-1.5))])
def test_a_move_with_odometry_error_is_corrected(seed, error):
    before, after, odometry, truth = move(seed=seed, **error)
    assert pose_error(odometry, truth)[0] > 0.3  # what there is to correct
    result = relocalise(before, after, machine())
    (distance, heading), _ = errors(result, odometry, truth)
    assert result.method == "scan_registration", result.reason
    assert result.reason.startswith("scan registration moved the crawler")
    # measured: 0.1-0.3 cm and 0.01 deg, rms 2.6 cm, 100 % inliers, ~12k points, ~70 ms
    assert distance < POSITION_TOL and heading < HEADING_TOL, (distance, math.degrees(heading))
    assert abs(result.correction.dz) < 0.02  # odometry's height was right
    # the geometry is observable in every direction here: y (from the 5 cm bumps alone) at 0.010, ~1.5x the
    # threshold (below it, y would be kept from odometry and the rest fitted: the smooth-bank test)
    assert result.observability[0] > DEFAULT.min_observability
    assert result.rms_m < 0.035 and result.inlier_share > 0.95 and result.points > 5000
    assert result.iterations > 0 and result.time_s > 0.0


def test_the_plugin_relocalises_on_top_of_a_prior_against_its_map():
    """MappingPlugin.relocalise: scans posed with an earlier correction applied, the map as extra target."""
    before, after, odometry, truth = move(seed=3)
    prior = BaseCorrection(0.05, -0.08, 0.0, math.radians(1.0))  # from an earlier move
    c, s = math.cos(-prior.dyaw), math.sin(-prior.dyaw)  # the raw odometry that the prior turns into `odometry`
    x, y = odometry.x - prior.dx, odometry.y - prior.dy
    raw = BasePose(c * x - s * y, s * x + c * y, odometry.z, odometry.yaw - prior.dyaw)
    assert prior.pose(raw).x == pytest.approx(odometry.x) and prior.pose(raw).y == pytest.approx(odometry.y)
    m, sc = machine(), scene("slope45")
    posed = [prior.scan(LidarScan(s_.sensor, s_.time, s_.points, m.sensor_transform("cabin_lidar", sc.q, raw),
                                  s_.q, raw)) for s_ in after]  # what the executive hands over
    grid, _ = site()
    extent = grid.extent
    mapper = KalmanGridMapper(m, KalmanGridMapper.Config(x_range=extent[:2], y_range=extent[2:]))
    mapper.update(before, time=0.5)
    result = mapper.relocalise(before, posed)
    assert result.method == "scan_registration", result.reason
    distance, heading = pose_error(prior.then(result.correction).pose(raw), truth)
    assert distance < POSITION_TOL and heading < HEADING_TOL, (distance, math.degrees(heading))
    # the mission's mapping section carries the settings
    strict = KalmanGridMapper(m, mapper.config.model_copy(
        update={"relocalisation": RelocalisationConfig(max_translation=0.2)}))
    assert strict.relocalise(before, posed).method == "odometry"


# ------------------------------------------------------------------ 2: degenerate ground keeps odometry


@pytest.mark.parametrize("ground", ["flat", "inclined_plane"])
def test_featureless_ground_keeps_odometry_instead_of_a_wrong_fit(ground):
    before, after, odometry, truth = move(ground)
    result = relocalise(before, after, machine())
    (distance, heading), (fit_distance, _) = errors(result, odometry, truth)
    assert result.method == "odometry"
    assert result.correction == BaseCorrection()
    assert "too smooth" in result.reason and "not observable" in result.reason, result.reason
    # measured: 0.0002-0.0006 (slope45's ground: 0.010)
    assert result.observability[0] < DEFAULT.min_observability / 3.0
    assert (distance, heading) == pytest.approx(pose_error(odometry, truth))  # odometry, untouched
    assert fit_distance > 0.1  # what the fit would have made of it: 0.5-1 m off (sliding along y)


def test_a_face_uniform_along_y_fixes_x_and_the_heading_and_keeps_y_from_odometry():
    """The bank without its bumps: its face fixes x and the heading, nothing fixes y. The fit is confined to what
    the ground observes (solution remapping): x and heading corrected, y left as odometry had it, and it says so."""
    before, after, odometry, truth = move("smooth_bank")
    result = relocalise(before, after, machine())
    assert result.method == "partial_registration" and result.accepted
    assert "sliding along site y kept from odometry" in result.reason, result.reason
    estimate = result.correction.pose(odometry)
    assert abs(estimate.x - truth.x) < 0.005 and abs(math.degrees(estimate.yaw - truth.yaw)) < 0.02
    assert estimate.y - truth.y == pytest.approx(odometry.y - truth.y, abs=0.005)  # y: odometry's, untouched
    full = relocalise(before, after, machine(), config=DEFAULT.model_copy(update={"min_observability": 0.0}))
    assert abs(full.correction.pose(odometry).y - truth.y) > 0.05 or full.method == "odometry"  # a free y slides


# ------------------------------------------------------------------ 3: self-hits


def test_self_hits_are_in_the_scans_and_none_reach_the_registration():
    _, after, _, _ = move()
    m = machine()
    for scan in after:
        boxes = m.body_boxes(scan.q, scan.base)  # the scans' own (odometry) pose: points and boxes agree
        # within the 3 cm ranging noise of the boxes: measured 0.48 with the arm pulled in (0.24 strictly inside)
        assert boxes.contains(scan.points_site(), DEFAULT.body_margin).mean() > 0.3
    used = ground_points(after, m, DEFAULT)
    assert len(used) > 10_000
    assert not m.body_boxes(after[0].q, after[0].base).contains(used).any()


def test_without_body_rejection_the_machine_fools_the_degeneracy_check():
    """On featureless ground the machine is the only 'feature': it moves with the scans and the fit follows it."""
    before, after, odometry, truth = move("inclined_plane")
    kept = relocalise(before, after, machine())
    fooled = relocalise(before, after, None)  # every point taken as ground
    assert kept.method == "odometry" and "too smooth" in kept.reason
    # measured: observability 0.006-0.007 (0.010 on the smooth bank, as much as slope45's ground), the fit
    # 1.2-1.5 m off, back onto the machine where it stood before the move; only convergence or the 1 m bound
    # refuse it
    assert fooled.observability[1] > DEFAULT.min_observability > kept.observability[1]
    assert errors(fooled, odometry, truth)[1][0] > 0.5


# ------------------------------------------------------------------ 4: too few points, implausible or poor fits


def test_too_few_points_keep_odometry():
    before, after, odometry, truth = move()
    few = [LidarScan(s.sensor, s.time, s.points[:200], s.pose, s.q, s.base) for s in after]
    result = relocalise(before, few, machine())
    assert result.method == "odometry" and result.correction == BaseCorrection()
    assert "too few ground points" in result.reason, result.reason
    # only self-hits after the move: all of them rejected
    m = machine()
    hits = []
    for s in after:
        inside = m.body_boxes(s.q, s.base).contains(s.points_site())
        hits.append(LidarScan(s.sensor, s.time, s.points[inside], s.pose, s.q, s.base))
    assert sum(len(h.points) for h in hits) > 10_000
    result = relocalise(before, hits, m)
    assert result.method == "odometry" and "too few ground points" in result.reason
    assert relocalise(before, [], m).method == "odometry"


@pytest.mark.parametrize("bound", [dict(max_translation=0.2), dict(max_yaw_deg=1.0)])
def test_an_implausible_correction_is_refused(bound):
    before, after, odometry, truth = move()
    result = relocalise(before, after, machine(), config=RelocalisationConfig(**bound))
    assert result.method == "odometry" and result.correction == BaseCorrection()
    assert "implausible correction" in result.reason, result.reason
    assert errors(result, odometry, truth)[1][0] < POSITION_TOL  # the fit was right: the bound refused it


@pytest.mark.parametrize("error", [dict(along=0.9, across=-0.7, heading_deg=9.0),
                                   dict(along=-1.2, across=0.5, heading_deg=-12.0)])
def test_a_wrong_fit_is_not_accepted(error):
    """Odometry beyond the registration's reach: wherever the fit lands, it is not taken unless it is right."""
    before, after, odometry, truth = move(**error)
    result = relocalise(before, after, machine(), config=RelocalisationConfig(max_translation=3.0, max_yaw_deg=20.0))
    (distance, heading), (fit_distance, _) = errors(result, odometry, truth)
    assert fit_distance > POSITION_TOL  # the fit did go wrong...
    assert result.method == "odometry", result.reason  # ...and was refused (poor fit, or no convergence)


def test_a_fit_that_has_not_converged_is_refused():
    before, after, _, _ = move()
    result = relocalise(before, after, machine(), config=RelocalisationConfig(fine_iterations=2))
    assert result.method == "odometry" and "did not converge" in result.reason, result.reason


# ------------------------------------------------------------------ the coarse stage's reach


@pytest.mark.parametrize("error", [dict(along=0.7, across=0.4, heading_deg=6.0),
                                   dict(along=0.6, across=-0.6, heading_deg=9.5)])
def test_a_large_odometry_error_is_corrected_thanks_to_kiss_icp(error):
    """Beyond the point-to-surface stage's reach from odometry (bumps 1.5 m apart), within KISS-ICP's."""
    before, after, odometry, truth = move(**error)
    result = relocalise(before, after, machine())
    assert result.method == "scan_registration", result.reason
    distance, heading = errors(result, odometry, truth)[0]
    assert distance < POSITION_TOL and heading < HEADING_TOL, (distance, math.degrees(heading))
    alone = relocalise(before, after, machine(), config=RelocalisationConfig(kiss_iterations=0))
    assert not alone.accepted or errors(alone, odometry, truth)[0][0] > POSITION_TOL  # fails without it
