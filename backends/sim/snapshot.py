"""A simulator's whole state as bytes, and back: what a checkpoint needs to resume a mission.

Everything the backend holds is plain Python and numpy — terrain, loose soil, the soil
in the bucket and in the air, spools, the drive under way, the random streams, the
sensors' phases, injected faults — and is pickled as it is. What is not is the PyBullet
world (a C client) and the collision tiles in it: they are left out, and on restore
the backend's own, freshly built world is put back into the saved state (base pose,
joint angles and rates, motor targets) and its collision tiles are resent from the
saved terrain. The objects the backend was built from (machine, site, config) are not
saved either: they come from the mission again, and the backend restoring must be built
from the same mission and seed (checked through :data:`IDENTITY`).

PyBullet's solver keeps no state between steps that matters at the control rate, so a
restored backend continues as the saved one would have, to within the solver's
round-off — not bit for bit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from earthcut.model import named_pickle

if TYPE_CHECKING:
    from .backend import SimBackend

#: attributes rebuilt from the mission, never saved: PyBullet handles and what the backend was built from
REBUILT = ("world", "collision", "machine", "kin", "site", "config", "cfg")
#: attributes that must agree between the saved backend and the one restoring it
IDENTITY = ("seed", "dt")
#: format of the saved state; a different one is refused, not guessed at
VERSION = 1


class SnapshotMismatch(ValueError):
    """A snapshot taken of another setup (version, seed, control rate) than the backend restoring it."""


def _shared(backend: SimBackend) -> dict[str, Any]:
    """The objects built from the mission that saved state may refer to, by name."""
    machine = backend.machine
    return {"machine": machine, "kinematics": machine.kinematics, "site": backend.site, "config": backend.cfg,
            "soil_parameters": backend.soil_params}


def dumps(backend: SimBackend) -> bytes:
    """The backend's state (see the module docstring)."""
    joints = backend.world.joint_states()
    state = {name: value for name, value in vars(backend).items() if name not in REBUILT}
    state["_world"] = {"theta": np.array(joints[0]), "rate": np.array(joints[1]), "torque": np.array(joints[2]),
                       "motors": backend.world._motors}
    state["_collision_centre"] = None if backend.collision is None else backend.collision.centre().copy()
    header = {"version": VERSION, **{name: getattr(backend, name) for name in IDENTITY}}
    return named_pickle.dumps((header, state), _shared(backend))


def load_into(backend: SimBackend, data: bytes) -> None:
    """Put the state ``dumps`` saved into ``backend`` (built from the same mission and seed)."""
    header, state = named_pickle.loads(data, _shared(backend))
    if header.get("version") != VERSION:
        raise SnapshotMismatch(f"simulator snapshot format {header.get('version')}, this earthcut reads {VERSION}")
    for name in IDENTITY:
        if header[name] != getattr(backend, name):
            raise SnapshotMismatch(f"the snapshot was taken with {name} {header[name]!r}, "
                                   f"this backend has {getattr(backend, name)!r}")
    world_state = state.pop("_world")
    centre = state.pop("_collision_centre")
    for name, value in state.items():
        setattr(backend, name, value)
    world = backend.world
    world.set_base(backend._base)
    world.restore(world_state["theta"], world_state["rate"])
    world._motors = world_state["motors"]
    world._states = (world_state["theta"], world_state["rate"], world_state["torque"])
    if backend.collision is not None:
        backend.collision.terrain = backend.terrain  # the saved ground, already subscribed for the tiles
        backend.collision.recentre((float(centre[0]), float(centre[1])))
