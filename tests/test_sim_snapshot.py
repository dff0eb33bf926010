"""The simulator saved mid-dig and restored into a fresh backend goes on as the original does.

Two backends of the demo's bank with the same seed: one digs on, the other is built
afresh and restored from a snapshot of the first, taken while the bucket is in the
ground, then both follow the same scripted dig. Their true states, terrain, soil in the
bucket, measured pressures and LiDAR scans agree (to PyBullet's round-off: the solver
restarts from the saved joint states, not its own internals) — the restored one does not start from
the site's initial ground, the machine's rest pose or fresh random streams. A snapshot
of another seed is refused.
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.backends.sim import demo, scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.snapshot import SnapshotMismatch

CONFIG = {"collision_rate": 10.0}


def _backend(machine, seed: int = 0) -> SimBackend:
    return SimBackend(machine, scenarios.bank_site(), CONFIG, seed=seed)


def _dig(backend: SimBackend, tracker: demo.TrajectoryTracker, seconds: float) -> list:
    scans = []
    end = backend.now() + seconds
    while backend.now() < end - 1e-9:
        backend.command(tracker.command(backend.state()))
        backend.advance(0.1)
        scans += backend.lidar_scans()
    return scans


def test_a_restored_backend_continues_exactly_where_the_saved_one_was(machine):
    original = _backend(machine)
    original.start()
    waypoints = demo.cycle_waypoints(machine, depth=0.4)
    tracker = demo.TrajectoryTracker(machine, demo.script_trajectory(machine, original.state().q, waypoints),
                                     original.now())
    _dig(original, tracker, 7.0)
    data = original.snapshot()
    saved = original.ground_truth()

    restored = _backend(machine)
    initial = restored.ground_truth()
    assert np.abs(saved.heights - initial.heights).max() > 0.05  # the saved ground is not the site's initial one
    assert saved.bucket_soil > 0.05  # saved with soil in the bucket
    restored.restore(data)
    restored.start()
    assert restored.now() == pytest.approx(original.now())

    scans_a = _dig(original, tracker, 6.0)
    scans_b = _dig(restored, tracker, 6.0)
    a, b = original.ground_truth(), restored.ground_truth()
    np.testing.assert_allclose(b.state.q, a.state.q, atol=1e-9)
    np.testing.assert_allclose(b.heights, a.heights, atol=1e-9)
    assert b.bucket_soil == pytest.approx(a.bucket_soil, abs=1e-9)
    np.testing.assert_allclose(restored.state().pressures, original.state().pressures, rtol=1e-9, atol=1e-6)
    assert [s.sensor for s in scans_a] == [s.sensor for s in scans_b] and scans_a
    for sa, sb in zip(scans_a, scans_b):
        # the same noise (the random streams came back); points on the arm move with PyBullet's round-off
        np.testing.assert_allclose(sb.points, sa.points, rtol=0, atol=1e-5)


def test_a_snapshot_of_another_seed_is_refused(machine):
    original = _backend(machine, seed=0)
    original.start()
    data = original.snapshot()
    with pytest.raises(SnapshotMismatch, match="seed"):
        _backend(machine, seed=1).restore(data)
