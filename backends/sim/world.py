"""The PyBullet world: the machine's URDF as a rigid-body arm, and the ground for contact checks.

What PyBullet does here, and why:

* **Arm dynamics.** The URDF from :func:`earthcut.model.urdf.machine_urdf` is loaded
  with a fixed base (its pose set when the crawler drives). Swing, boom, stick and
  bucket are velocity motors whose targets are the actuator model's cylinder speeds
  over the moment arms and whose force limits are relief pressure on the loaded side.
  PyBullet integrates the motion, so joint states are the simulation's, and the motor
  torques it reports — gravity, inertia and the soil forces applied at the bucket —
  are what the cylinder pressures are computed from. (``calculateInverseDynamics``
  rejects this URDF: its tree builder demands an exactly symmetric inertia tensor
  and PyBullet's own frame changes leave ~1e-12 asymmetry. The motor torques agree
  with a hand computation of the gravity torques to 1e-6 relative.) ~40 us a step.
* **Contact checks.** The ground near the machine is mirrored into heightfield tiles
  (:class:`CollisionGround`) and ``getClosestPoints`` reports where boom, stick or
  upper structure touch it. The tiles are excluded from the dynamics (collision
  filter) because soil forces come from the soil model, not from rigid contact.

Sensors never use PyBullet: ray casting and rendering against the numpy height grid
is 10-50x faster (see docs/sim.md).
"""

from __future__ import annotations

import contextlib
import importlib
import math
import os
import sys
import tempfile
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.machine import Machine
from earthcut.model.urdf import machine_urdf

from .terrain import Terrain

FloatArray = NDArray[np.float64]
JOINTS = ("swing", "boom", "stick", "bucket")

#: what PyBullet's C module prints when it is imported (``pybullet build time: <date>``), dropped
BANNER = b"pybullet build time:"


def _import_quietly(name: str) -> ModuleType:
    """Import ``name`` with the process's stdout and stderr (file descriptors 1 and 2) caught, and pass on
    what it printed there except PyBullet's build-time banner, so that no command prints it."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, OSError, ValueError):
            stream.flush()
    try:
        saved = (os.dup(1), os.dup(2))
    except OSError:  # no such descriptors (an embedding host): nothing to guard
        return importlib.import_module(name)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            return importlib.import_module(name)
        finally:
            with contextlib.suppress(Exception):  # C stdio buffers the banner when stdout is not a terminal
                import ctypes

                ctypes.CDLL(None).fflush(None)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            rest = b"".join(line for line in sink.read().splitlines(keepends=True) if not line.startswith(BANNER))
            if rest:
                sys.stderr.write(rest.decode(errors="replace"))


class _OnFirstUse:
    """A module imported (quietly) when one of its attributes is first read: loading the ``sim`` backend
    to check a mission's ``backend:`` section (``earthcut validate``) does not import PyBullet."""

    def __init__(self, name: str):
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attribute: str) -> Any:
        if self._module is None:
            self._module = _import_quietly(self._name)
        return getattr(self._module, attribute)


pb: Any = _OnFirstUse("pybullet")
bullet_client: Any = _OnFirstUse("pybullet_utils.bullet_client")


@contextlib.contextmanager
def _c_stdout_silenced():
    """Silence C-level stdout: PyBullet prints ``argv[0]=`` there when a client connects,
    which would corrupt machine-readable output (``earthcut bench --json``). C's stdout is
    descriptor 1 whatever Python's ``sys.stdout`` is: also with that captured in a
    ``StringIO`` (a benchmark quieting a mission it runs), descriptor 1 is what to silence."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # Python's stdout is captured: C's is still descriptor 1
        fd = 1
    with contextlib.suppress(AttributeError, OSError, ValueError):
        sys.stdout.flush()
    try:
        saved = os.dup(fd)
    except OSError:  # no such descriptor (an embedding host): nothing to protect
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _quaternion_z(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


class ArmWorld:
    """A DIRECT PyBullet client holding one machine."""

    def __init__(self, machine: Machine, base: BasePose, dt: float, substeps: int = 1):
        self.machine = machine
        with _c_stdout_silenced():
            self.client = bullet_client.BulletClient(connection_mode=pb.DIRECT)
        self.client.setGravity(0.0, 0.0, -9.81)
        self.substeps = substeps
        self.dt = dt
        self.client.setTimeStep(dt / substeps)
        urdf = machine_urdf(machine)
        handle, path = tempfile.mkstemp(suffix=".urdf", prefix="earthcut_")
        try:
            with os.fdopen(handle, "w") as file:
                file.write(urdf)
            self.robot = self.client.loadURDF(path, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE)
        finally:
            os.unlink(path)
        c = self.client
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        for j in range(c.getNumJoints(self.robot)):
            info = c.getJointInfo(self.robot, j)
            self.joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
            c.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        self.joints = [self.joint_index[name] for name in JOINTS]
        self._base_com = np.array(c.getDynamicsInfo(self.robot, -1)[3])  # base inertial origin in the base frame
        self._forces: list[tuple[int, list[float], list[float]]] = []
        self._motors: tuple[list[float], list[float]] = ([0.0] * 4, [1e9] * 4)
        self._states: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self.set_base(base)

    # ---------------------------------------------------------------- state

    def set_base(self, base: BasePose) -> None:
        """Place the crawler: PyBullet poses the base's centre of mass, so offset by it."""
        com = self._base_com
        position = (np.array([base.x, base.y, base.z]) + base.rotation() @ com).tolist()
        orientation = (_quaternion_z(base.yaw) if base.level
                       else list(self.client.getQuaternionFromEuler([base.roll, base.pitch, base.yaw])))
        self.client.resetBasePositionAndOrientation(self.robot, position, orientation)

    def restore(self, theta: FloatArray, rate: FloatArray) -> None:
        """Put the joints back to a state (to redo a step), motors and loads as they are set."""
        for j, angle, velocity in zip(self.joints, theta, rate):
            self.client.resetJointState(self.robot, j, float(angle), float(velocity))
        self._states = None

    def reset_joints(self, theta: FloatArray) -> None:
        for j, angle in zip(self.joints, theta):
            self.client.resetJointState(self.robot, j, float(angle), 0.0)
        self.drive(np.zeros(4), np.full(4, 1e9))
        self._states = None

    def joint_states(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Joint angles, rates and the motor torques of the last step."""
        if self._states is None:
            self._states = self._read_states()
        return self._states

    def _read_states(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        states = self.client.getJointStates(self.robot, self.joints)
        theta = np.array([s[0] for s in states])
        rate = np.array([s[1] for s in states])
        torque = np.array([s[3] for s in states])
        return theta, rate, torque

    # ---------------------------------------------------------------- acting

    def drive(self, joint_rates: FloatArray, max_torques: FloatArray) -> None:
        """Velocity motors on the four joints, each limited to a torque (applied at the next step)."""
        self._motors = ([float(v) for v in joint_rates], [float(f) for f in max_torques])

    def _apply_motors(self) -> None:
        rates, forces = self._motors
        self.client.setJointMotorControlArray(self.robot, self.joints, pb.VELOCITY_CONTROL,
                                              targetVelocities=rates, forces=forces)

    def push(self, link: str, force: FloatArray, point: FloatArray) -> None:
        """An external force (site frame) at a point, for the next step."""
        if float(np.abs(force).max()) > 0.0:
            self._forces.append((self.link_index[link], [float(v) for v in force], [float(v) for v in point]))

    def step(self, extra=None, substeps: int | None = None) -> None:
        """Advance one control step.

        ``extra``, if given, is called before every substep and returns further
        ``(link, force, point)`` loads computed from the current state — for stiff
        contacts (bedrock) that would chatter if evaluated once per control step.

        PyBullet turns a motor's force limit into an impulse limit with the time step
        in force when the motor is set, and reports motor torques as impulse over the
        time step in force when asked: both must see the substep's time step.
        """
        n = substeps or self.substeps
        if n != self.substeps:
            self.client.setTimeStep(self.dt / n)
        self._apply_motors()
        for _ in range(n):
            for link, force, point in self._forces:
                self.client.applyExternalForce(self.robot, link, force, point, pb.WORLD_FRAME)
            if extra is not None:
                self._states = None
                for link, force, point in extra():
                    if float(np.abs(force).max()) > 0.0:
                        self.client.applyExternalForce(self.robot, self.link_index[link], [float(v) for v in force],
                                                       [float(v) for v in point], pb.WORLD_FRAME)
            self.client.stepSimulation()
        self._states = self._read_states()
        if n != self.substeps:
            self.client.setTimeStep(self.dt / self.substeps)
        self._forces.clear()

    def close(self) -> None:
        try:
            self.client.disconnect()
        except Exception:  # noqa: BLE001 - closing must never raise
            pass


class CollisionGround:
    """Heightfield tiles mirroring the ground in a window around the machine (updated in place).

    PyBullet facts this works around (docs/sim.md): a heightfield keeps the height range
    it was created with, so each tile is created once with sentinel corners spanning
    the range it will ever need; edits must resend the same dimensions and rebuild the
    whole tile, so only tiles whose ground changed are resent; re-creating a field
    leaks memory, so tiles are only ever replaced in place and moved.
    """

    def __init__(self, world: ArmWorld, terrain: Terrain, centre: tuple[float, float], cell: float,
                 window: float, tile: float, margin: float = 10.0):
        self.world = world
        self.terrain = terrain
        self.cell = cell
        self.per_tile = max(int(round(tile / cell)), 2)  # cells per tile side
        self.tile = self.per_tile * cell
        self.count = max(int(math.ceil(window / self.tile)), 1)
        self.vertices = self.per_tile + 1
        self.z_low = float(terrain.heights.min()) - margin
        self.z_high = float(terrain.heights.max()) + margin
        self.z_mid = 0.5 * (self.z_low + self.z_high)
        terrain.subscribe("collision", everything=False)
        c = world.client
        self.shapes: list[int] = []
        self.bodies: list[int] = []
        self.origin = np.zeros(2)
        self.tile_top = np.full(self.count * self.count, np.inf)
        first = np.zeros((self.vertices, self.vertices))
        first[0, 0], first[-1, -1] = self.z_low, self.z_high
        for _ in range(self.count * self.count):
            shape = c.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[cell, cell, 1.0],
                                           heightfieldData=first.ravel().tolist(),
                                           numHeightfieldRows=self.vertices, numHeightfieldColumns=self.vertices)
            body = c.createMultiBody(0, shape)
            for link in range(-1, c.getNumJoints(world.robot)):
                c.setCollisionFilterPair(world.robot, body, link, -1, 0)
            self.shapes.append(shape)
            self.bodies.append(body)
        self.recentre(centre)

    def _tile_data(self, k: int) -> FloatArray:
        ty, tx = divmod(k, self.count)
        xs = self.origin[0] + (tx * self.per_tile + np.arange(self.vertices)) * self.cell
        ys = self.origin[1] + (ty * self.per_tile + np.arange(self.vertices)) * self.cell
        gx, gy = np.meshgrid(xs, ys)
        return np.clip(self.terrain.sample(gx, gy), self.z_low + 0.01, self.z_high - 0.01)

    def _send(self, k: int) -> None:
        data = self._tile_data(k)  # absolute heights: the shape subtracts its creation mid-range, the body sits there
        self.tile_top[k] = float(data.max())
        self.world.client.createCollisionShape(
            pb.GEOM_HEIGHTFIELD, meshScale=[self.cell, self.cell, 1.0], heightfieldData=data.ravel().tolist(),
            numHeightfieldRows=self.vertices, numHeightfieldColumns=self.vertices,
            replaceHeightfieldIndex=self.shapes[k])

    def recentre(self, centre: tuple[float, float]) -> None:
        """Move the window to be centred on ``centre`` and resend every tile."""
        half = 0.5 * self.count * self.tile
        self.origin = np.round((np.asarray(centre, dtype=float) - half) / self.cell) * self.cell
        c = self.world.client
        for k, body in enumerate(self.bodies):
            ty, tx = divmod(k, self.count)
            x = self.origin[0] + (tx + 0.5) * self.tile
            y = self.origin[1] + (ty + 0.5) * self.tile
            c.resetBasePositionAndOrientation(body, [x, y, self.z_mid], [0.0, 0.0, 0.0, 1.0])
            self._send(k)
        self.terrain.take("collision")

    def centre(self) -> FloatArray:
        return self.origin + 0.5 * self.count * self.tile

    def sync(self) -> int:
        """Resend the tiles whose ground changed; returns how many."""
        box = self.terrain.take("collision")
        if box is None:
            return 0
        t = self.terrain
        x0 = t.x_first + (box[2] - 1) * t.cell
        x1 = t.x_first + box[3] * t.cell
        y0 = t.y_first + (box[0] - 1) * t.cell
        y1 = t.y_first + box[1] * t.cell
        tx0 = max(int(math.floor((x0 - self.origin[0]) / self.tile)), 0)
        tx1 = min(int(math.floor((x1 - self.origin[0]) / self.tile)), self.count - 1)
        ty0 = max(int(math.floor((y0 - self.origin[1]) / self.tile)), 0)
        ty1 = min(int(math.floor((y1 - self.origin[1]) / self.tile)), self.count - 1)
        sent = 0
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                self._send(ty * self.count + tx)
                sent += 1
        return sent

    def contacts(self, links: tuple[str, ...], distance: float = 0.0) -> dict[str, float]:
        """Deepest penetration (negative distance) of each named link into the ground.

        Only tiles under a link's bounding box whose highest point reaches the box are
        asked (``getClosestPoints`` costs ~0.1 ms per link and tile).
        """
        c = self.world.client
        found: dict[str, float] = {}
        for name in links:
            link = self.world.link_index[name]
            lo, hi = c.getAABB(self.world.robot, link)
            tx0 = max(int(math.floor((lo[0] - distance - self.origin[0]) / self.tile)), 0)
            tx1 = min(int(math.floor((hi[0] + distance - self.origin[0]) / self.tile)), self.count - 1)
            ty0 = max(int(math.floor((lo[1] - distance - self.origin[1]) / self.tile)), 0)
            ty1 = min(int(math.floor((hi[1] + distance - self.origin[1]) / self.tile)), self.count - 1)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    k = ty * self.count + tx
                    if self.tile_top[k] < lo[2] - distance:
                        continue
                    for point in c.getClosestPoints(self.world.robot, self.bodies[k], distance, linkIndexA=link):
                        found[name] = min(found.get(name, 0.0), float(point[8]))
        return found

    def height_at(self, x: float, y: float) -> float:
        """Height of the mirrored ground under a point (a vertical ray test), NaN if missed."""
        hit = self.world.client.rayTest([x, y, self.z_high + 1.0], [x, y, self.z_low - 1.0])[0]
        return float(hit[3][2]) if hit[0] >= 0 else math.nan
