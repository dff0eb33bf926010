"""Replay a planned digging path through the simulator's soil model, kinematically.

The planner's own volume and pour model is what a pass is built on; to check a plan
against something independent, the cutting edge is moved knot by knot over a copy of
the ground in :class:`earthcut.backends.sim.soil.SoilModel` (the simulator's cutting,
carrying and spilling) and what the sim's bucket takes, pushes and pours is counted.
No dynamics and no tracking error: the edge is where the plan puts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from earthcut.backends.sim.soil import Edge, SoilModel
from earthcut.backends.sim.terrain import Terrain
from earthcut.model import BasePose, GridSpec

#: time the bucket spends at each knot [s]: long enough for any excess to pour out at once
KNOT_TIME = 1.0


@dataclass
class Replay:
    taken: float = 0.0  # bank m^3 that entered the bucket
    pushed: float = 0.0  # bank m^3 pushed ahead of the edge
    poured: float = 0.0  # bank m^3 poured out of the soil
    pours: list[tuple[float, float, float]] = field(default_factory=list)  # (x, z, volume) per pouring knot


def replay(machine, tips: np.ndarray, bucket_angles: np.ndarray, swing: float, grid: GridSpec,
           heights: np.ndarray, base: BasePose = BasePose()) -> Replay:
    """Move the edge through ``tips`` (r, z in the excavation plane at ``swing``) over ``heights``."""
    bucket = machine.spec.bucket
    soil = SoilModel(Terrain(grid, heights), bucket.capacity, 1.25, math.radians(bucket.spill_angle),
                     math.tan(math.radians(34.0)))
    heading = base.yaw + swing
    e_r = np.array([math.cos(heading), math.sin(heading), 0.0])
    e_l = np.array([-math.sin(heading), math.cos(heading), 0.0])
    origin = np.array([base.x, base.y, 0.0])
    half = 0.5 * float(bucket.width)
    out = Replay()
    edge = None
    for (r, z), phi in zip(np.asarray(tips, float), np.asarray(bucket_angles, float)):
        mid = origin + r * e_r + np.array([0.0, 0.0, z])
        new = Edge(mid - half * e_l, mid + half * e_l, -e_r[:2])  # pulled toward the cabin
        if edge is not None:
            cut = soil.cut(edge, new, 0.0)
            out.taken += cut.into_bucket
            out.pushed += cut.pushed
            cutting = cut.removed > 0.0 or soil.terrain.height_at(mid[0], mid[1]) > z + 1e-3
            tilt = math.acos(max(-1.0, min(1.0, -math.cos(phi))))
            poured = soil.carry(new, tilt, cutting, KNOT_TIME, 0.0)
            if poured > 0.0:
                out.poured += poured
                out.pours.append((float(mid[0]), float(z), poured))
        edge = new
    return out
