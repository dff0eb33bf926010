"""A cycle plan's convey and dump phases played on the simulator, for the tests of where soil lands.

The arm is put at each 50 ms sample of the planned trajectories (no tracking error: what is tested is
the plan's release, not the MPC), then held while the falling soil lands.
"""

from __future__ import annotations

import numpy as np

from earthcut.model.messages import ActuatorCommand

STEP = 0.05  # s between the samples the arm is put at


def replay_dump(sim, plan, load: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Play ``plan``'s convey and dump on a started ``sim`` with ``load`` m^3 in the bucket.

    Returns the raised ground (clipped at 0, on the sim's grid) and the grid's x and y centres.
    """
    convey, opening = plan.phase("convey"), plan.phase("dump")
    sim.place_arm(convey.q[0])
    sim.soil.bucket = load
    before = sim.ground_truth().heights.copy()
    for traj in (convey, opening):
        for tau in np.arange(STEP, traj.duration + STEP, STEP):
            sim.place_arm(traj.sample(min(tau, traj.duration)))
            sim.command(ActuatorCommand(time=sim.now(), velocities=np.zeros(4), hold=1.0))
            sim.advance(STEP)
    for _ in range(40):  # let the falling soil land
        sim.place_arm(opening.q[-1])
        sim.advance(STEP)
    gx, gy = sim.terrain.grid.centres()
    return np.clip(sim.ground_truth().heights - before, 0.0, None), gx, gy
