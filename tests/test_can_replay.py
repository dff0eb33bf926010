"""A run's frame log replays through the decoder to the states the backend had, time stamp by time stamp."""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.backends.can.frame_log import read_log, replay

from can_rig import make_rig


@pytest.mark.parametrize("fmt", ["blf", "asc"])
def test_recorded_log_replays_to_the_same_states(machine, tmp_path, fmt):
    rig = make_rig(machine, config={"log_format": fmt}, log_dir=tmp_path)
    live = {}
    for k in range(100):  # 1 s, the executive at 100 Hz here so that every time stamp is seen
        u = np.array([0.2, 0.05, -0.1, 0.15]) * (1 if k < 50 else -1)
        rig.drive(u, 0.01, tick=0.01)
        state = rig.backend.state()
        live[round(state.time, 6)] = state
    rig.close()
    path = tmp_path / f"can.{fmt}"
    frames = list(read_log(path))
    assert any(not m.is_rx for m in frames) and any(m.is_rx for m in frames)  # both directions are logged
    replayed, rejected = replay(path, machine.kinematics)
    assert rejected == 0
    assert len(live) > 90
    for t, state in live.items():
        other = replayed[t]
        np.testing.assert_allclose(other.q, state.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(other.q_rate, state.q_rate, rtol=0, atol=1e-12)
        np.testing.assert_allclose(other.pressures, state.pressures, rtol=0, atol=1e-9)
        assert other.base == state.base
