"""An MPC plugin closing the loop on the simulator, as a phase leaf does: filtered state in, commands out."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from earthcut.model.trajectory import Trajectory


def mpc_on_sim(backend: Any, mpc: Any, estimator: Any, reference: Trajectory, ticks: int,
               steps_per_tick: int = 10) -> Iterator[None]:
    """Tick ``mpc`` from ``estimator``'s state of ``backend`` along ``reference`` (its time from now), sending each
    command; yields after every 10 ms control step, so the caller reads what the simulator does then. Every tick's
    result must be usable."""
    command, start = np.zeros(4), backend.now()
    for _ in range(ticks):
        result = mpc.track(estimator.update(backend.state(), command), reference, backend.now() - start)
        assert result.ok, result.reason
        command = result.command
        backend.command(result.actuator_command())
        for _ in range(steps_per_tick):
            backend.advance(0.01)
            yield
