"""No ghost cells beside the crawler: the mapper fed by the simulator on the quick mission's site.

The scans' poses are the *measured* ones (the sim's default ``scan_pose``), whose swing
carries the encoder's error. With a poor encoder — 2 deg of noise on every reading, as the
sim modelled the paper's "2 deg accuracy" until the encoder was modelled as one is — the
crawler, which does not swing, gets the LiDARs' hits up to ~30 cm (3 sigma at its corners)
outside its box; with only the 15 cm body margin they made ~1 m high cells beside the
tracks. The mapper turns the crawler's box through the swing's uncertainty
(``swing_sigmas``); ``swing_sigmas=0`` is the old behaviour, run beside it on the same scans
to show the test can fail. This machine's encoder is that poor one on purpose. Known answer:
the simulator's true terrain.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from earthcut.backends.sim.backend import SimBackend
from earthcut.executive.mission import load_mission
from earthcut.executive.mission.runtime import site_setup
from earthcut.model.grid import HeightMap
from earthcut.model.machine import Machine
from earthcut.model.machine_file import SwingEncoder
from earthcut.model.messages import ActuatorCommand
from earthcut.plugins.mapping.kalman_grid import KalmanGridMapper

pytestmark = pytest.mark.slow

QUICK = Path(__file__).resolve().parents[1] / "missions" / "quick.yaml"
STILL_S, SWING_S = 10.0, 4.0  # arm at rest, then swinging at SWING_RATE
SWING_RATE = 0.3  # rad/s
NEAR = 1.5  # m from the crawler's footprint


def noisy_encoder(machine: Machine) -> Machine:
    """The machine with a swing encoder that reads with 2 deg of fresh noise every time."""
    sensors = machine.spec.sensors.model_copy(
        update={"swing_encoder": SwingEncoder(resolution=0.0, nonlinearity=0.0, noise=2.0)})
    return Machine(machine.spec.model_copy(update={"sensors": sensors}), machine.source)


@pytest.fixture(scope="module")
def run(machine):
    machine = noisy_encoder(machine)
    mission = load_mission(QUICK)
    backend = SimBackend(machine, site_setup(mission), None, seed=1)
    config = mission.plugins["mapping"].config  # the site's extent, filled by the loader
    mappers = {"fixed": KalmanGridMapper(machine, config),
               "old": KalmanGridMapper(machine, config.model_copy(update={"swing_sigmas": 0.0}))}
    backend.start()
    try:
        state = backend.state()
        start_swing = state.q[0]
        scans, swept, next_update = [], [state.q], state.time + 0.2
        while backend.now() < STILL_S + SWING_S:
            if backend.now() >= STILL_S:
                backend.command(ActuatorCommand(state.time, np.array([SWING_RATE, 0.0, 0.0, 0.0]), hold=0.5))
            backend.advance(0.1)
            state = backend.state()
            swept.append(state.q)
            scans.extend(backend.lidar_scans())
            if state.time >= next_update - 1e-9:
                for mapper in mappers.values():
                    mapper.update(scans, swept_q=np.array(swept), time=state.time, base=state.base)
                scans, swept, next_update = [], [state.q], next_update + 0.2
        truth = backend.ground_truth()
        boxes = machine.body_boxes(state.q, state.base)
    finally:
        backend.stop()
    assert state.q[0] - start_swing > 0.5 * SWING_RATE * SWING_S  # the arm really swung (rad)
    crawler = boxes.names.index("crawler")
    grid = mappers["fixed"].grid
    xs, ys = grid.centres()
    local = (np.stack([xs, ys, np.zeros_like(xs)], axis=-1) - boxes.centres[crawler]) @ boxes.rotations[crawler]
    outside = np.maximum(np.abs(local[..., :2]) - boxes.half_extents[crawler, :2], 0.0)
    distance = np.hypot(outside[..., 0], outside[..., 1])  # 0 on the footprint
    near = (distance > 0.0) & (distance <= NEAR)
    true_heights = HeightMap(truth.grid, truth.heights).at(np.stack([xs, ys], axis=-1))
    return mappers, near, true_heights


def _errors(mapper: KalmanGridMapper, near: np.ndarray, true_heights: np.ndarray) -> np.ndarray:
    estimate = mapper.estimate()
    seen = near & estimate.known()
    return np.abs(estimate.heights - true_heights)[seen]


def test_cells_beside_the_crawler_match_the_true_terrain(run):
    mappers, near, true_heights = run
    error = _errors(mappers["fixed"], near, true_heights)
    assert error.size > 1200  # of 3148 cells within 1.5 m (the crawler and the house hide the rest)
    # measured (seed 1): 1519 cells seen, median 0.4 cm, p99 3.2 cm, max 7.1 cm (cells hit by a few points);
    # swing_sigmas=0: 1645 seen (ground in the turned box's reach is no longer fused), max 1.05 m
    assert np.median(error) < 0.01
    assert np.percentile(error, 99) < 0.05
    assert error.max() < 0.10  # no ghost: the crawler's top is 1.05 m up


def test_without_the_swing_uncertainty_the_crawler_leaves_ghosts(run):
    mappers, near, true_heights = run
    error = _errors(mappers["old"], near, true_heights)
    assert error.max() > 0.5  # the crawler's hits, ~1 m high cells beside the tracks
