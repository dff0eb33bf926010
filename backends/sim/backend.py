"""``SimBackend``: the simulated excavator behind the backend protocol.

One control step (100 Hz by default) does, in order:

1. the command in force (neutral once older than its ``hold``; nothing after an e-stop);
2. the crawler's pose, when it is driving between base locations;
3. the loads on the bucket — digging resistance (:mod:`.earthmoving`) at the edge's
   depth and speed, bedrock contact, the weight of the soil carried (:mod:`.loads`);
4. valves (velocity references, or pilot pressures from :meth:`SimBackend.command_pilot`),
   pump and end stops (:mod:`.hydraulics_sim`, :mod:`.valves`) -> joint velocity motors with
   relief-pressure force limits; one PyBullet step (:mod:`.world`);
5. pressures from the motor torques; the soil the edge swept, what the bucket holds
   and spills, what lands (:mod:`.soil`); every ``1/repose_rate`` s a few
   angle-of-repose sweeps (:mod:`.repose`);
6. the measured state (:mod:`.proprioception`), LiDAR revolutions that completed
   (:mod:`.lidar`), and every ``1/collision_rate`` s a check of boom, stick and upper
   structure against the ground;
7. the monitor (:class:`MeasurementMonitor`) on what step 6 published: stale, invalid or frozen
   signals, valves that do not follow their commands, a drive that makes no progress — each stops
   the machine with its code.

Rehearsed faults (the config's ``faults:``, :mod:`.fault_injection`) act in steps 2, 4 and 6,
where the data is made; the monitor sees only the result. An e-stop cuts the pilot supply off
in step 4, so even a stuck pilot valve's spool centres.

The stereo camera renders on request (:meth:`SimBackend.capture_stereo`). All
randomness is drawn from streams of one ``numpy`` seed sequence: two runs with the
same seed, inputs and call sequence are bit-identical.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from earthcut.backends.base import Backend, BackendConfig, GroundTruth, SiteSetup
from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.extrinsics import Extrinsics
from earthcut.model.frames import BasePose, Transform
from earthcut.model.machine import Machine
from earthcut.model.messages import ActuatorCommand, Fault, FaultSeverity, LidarScan, MachineState, StereoPair

from .arm import ArmFrame, arm_frame, lengths_and_arms
from .board import PlacedBoard
from .camera import StereoRenderer
from .config import SimConfig
from .crawler import DrivePlan, OdometryError, SlippingDrive, settled_tilt
from .fault_injection import InjectedFaults
from .hydraulics_sim import ActuatorModel
from .lidar import LidarSensor, Scatterer, TerrainBlocks
from .monitor import MeasurementMonitor
from .obstacles import SiteObstacles
from .loads import LoadModel, pressures_from_torques, rock_force
from .proprioception import Proprioception
from .repose import Repose
from .soil import Edge, SoilModel
from .terrain import Terrain, resample
from .raw_camera import true_rig
from .true_lidars import BOOM_ANGLE_BIAS_DEG, true_lidar_mounts
from .world import ArmWorld, CollisionGround

FloatArray = NDArray[np.float64]

# Fault codes (stable, for reports).
FAULT_ESTOP = 100
FAULT_BODY_CONTACT = 200  # boom or upper structure in the ground: stopped
FAULT_STICK_CONTACT = 201  # stick touching the ground: warning
FAULT_RELIEF = 300  # a cylinder held at relief pressure: warning
FAULT_BAD_COMMAND = 400

_ACROSS = np.linspace(0.0, 1.0, 5)[:, None]  # where the cut depth is sampled along the edge

#: contact deeper than this into the (coarse) collision ground counts [m]
CONTACT_TOLERANCE = 0.05
#: a cylinder at its force limit this long raises a relief warning [s]
RELIEF_WARNING_AFTER = 0.5
#: dust is raised for this long after the edge last cut soil [s]
DUST_TIME = 0.3
#: within this distance of bedrock the step is split so the stiff contact does not chatter [m]
ROCK_SUBSTEP_MARGIN = 0.05
#: below this edge speed in soil the digging resistance is stiff in the speed: split the step too [m/s]
SUBSTEP_SPEED = 0.06
CONTACT_SUBSTEPS = 10


class SimBackend(Backend):
    """PyBullet arm + numpy soil and sensors; see the module docstring and docs/sim.md."""

    name: ClassVar[str] = "sim"
    Config: ClassVar[type[BackendConfig]] = SimConfig

    def __init__(self, machine: Machine, site: SiteSetup, config: SimConfig | Mapping[str, Any] | None = None,
                 seed: int = 0):
        config = self.validated_config(config)
        super().__init__(machine, site, config, seed)
        self.cfg: SimConfig = config
        self.dt = 1.0 / config.control_rate
        self.kin = machine.kinematics
        self.soil_params = config.soil_parameters()

        # -- ground and soil
        grid, heights = resample(site.grid, site.initial_heights, config.terrain_cell)
        rock = None if config.bedrock_depth is None else heights - config.bedrock_depth
        loose = np.full(heights.shape, config.initial_loose_depth)
        if rock is not None:
            loose = np.minimum(loose, heights - rock)
        self.terrain = Terrain(grid, heights, rock, loose)
        bucket = machine.spec.bucket
        self.soil = SoilModel(self.terrain, bucket.capacity, self.soil_params.swell, bucket.spill_angle,
                              math.tan(self.soil_params.repose))
        self.repose = Repose(self.terrain, self.soil_params.repose, self.soil_params.cut_face)
        self._flush_every = max(int(round(config.control_rate / 20.0)), 1)  # pushed/landed soil laid down at 20 Hz
        self._repose_every = (0 if config.repose_rate <= 0
                              else max(int(round(config.control_rate / config.repose_rate)), 1))

        # -- random streams: one seed sequence, one child per consumer
        seq = np.random.SeedSequence(seed if config.noise_seed is None else config.noise_seed)
        (self._rng_proprio, self._rng_cabin, self._rng_boom, self._rng_camera, self._rng_odometry,
         self._rng_tilt) = (np.random.default_rng(s) for s in seq.spawn(6))

        # -- machine
        self.world = ArmWorld(machine, site.start, self.dt, config.physics_substeps)
        self.actuators = ActuatorModel(machine, self.dt, config.valves.parameters())
        self.loads = LoadModel(machine, self.soil_params)
        self.proprio = Proprioception(machine, self._rng_proprio, config.noise_scale)
        self.collision = None
        if config.collision_rate > 0:
            self.collision = CollisionGround(self.world, self.terrain, (site.start.x, site.start.y),
                                             config.collision_cell, config.collision_window, config.collision_tile)
        self._collision_every = 0 if config.collision_rate <= 0 else max(
            int(round(config.control_rate / config.collision_rate)), 1)

        # -- sensors
        sensors = machine.spec.sensors
        self.lidars: dict[str, LidarSensor] = {}
        for name in ("cabin_lidar", "boom_lidar"):
            settings = config.lidars.get(name)
            if settings is None or settings.enabled:
                self.lidars[name] = LidarSensor(name, getattr(sensors, name), settings)
        self._lidar_rng = {"cabin_lidar": self._rng_cabin, "boom_lidar": self._rng_boom}
        self._rigid = {name: tuple(i for i, link in enumerate(machine.bodies.links)
                                   if link == getattr(sensors, name).link) for name in self.lidars}
        self.blocks = TerrainBlocks(self.terrain) if self.lidars else None
        # with mount_errors the camera is the pair as it truly is (raw: its lenses and right camera off the data
        # sheet, backends/sim/raw_camera.py; its pairs still carry the data sheet's intrinsics and baseline)
        rig = (true_rig(sensors.stereo_camera, config.camera.width, config.camera.height)
               if config.mount_errors else None)
        self.camera = StereoRenderer(sensors.stereo_camera, config.camera, rig) if config.camera.enabled else None

        # -- rehearsed faults (what they do to the data) and the monitor (what the data shows)
        self.injected = InjectedFaults.from_config(config.faults)
        self.obstacles = SiteObstacles(config.obstacles)  # people and vehicles the LiDARs see (truth only)
        self.monitor = (MeasurementMonitor(machine, self.dt, config.monitor,
                                           {name: 1.0 / lidar.rate for name, lidar in self.lidars.items()})
                        if config.monitor.enabled else None)

        # -- state
        self._step_count = 0
        self._started = False
        self._sensing = False
        self._estopped = False
        self._faults: list[Fault] = []
        self._command: ActuatorCommand | None = None
        self._pilot: FloatArray | None = None  # (4, 2) bar, in force from a valve controller (pilot mode)
        self._neutral_since: float | None = 0.0  # since when every spool is centred (None: one is not)
        self._base = site.start  # where the crawler truly is
        self._odometry = site.start  # where its odometry says it is (the same at the start: the site's origin)
        self._drive: SlippingDrive | None = None
        self._scans: list[LidarScan] = []
        self._next_scan: dict[str, int] = {}
        self._last_stereo = -math.inf
        self._frames_cache: dict[str, tuple[int, dict[str, Transform]]] = {}  # per "true"/"measured": step, frames
        self._mounts: dict[str, Transform] = {}
        # with mount_errors, where the LiDARs truly are (their scans still carry the nominal mounts) and the boom IMU's
        # zero error (measured minus true boom pitch)
        self._true_mounts: dict[str, Transform] = true_lidar_mounts(machine) if config.mount_errors else {}
        self._boom_bias = math.radians(BOOM_ANGLE_BIAS_DEG) if config.mount_errors else 0.0
        self._boxes_cache = None
        self._board: PlacedBoard | None = None  # a checkerboard held in the scene (place_board)
        self._relief_steps = np.zeros(4, dtype=int)
        self._relief_after = int(RELIEF_WARNING_AFTER / self.dt)  # steps
        self._contact_active: set[str] = set()
        self._pressures = np.full((4, 2), machine.hydraulics.tank_pressure)
        self._theta = self.kin.joint_angles(self._initial_configuration())
        self._theta_rate = np.zeros(4)
        self._torques = np.zeros(4)
        self._last_external = np.zeros(3)
        self._update_kinematics()
        self.world.reset_joints(self._theta)
        self._measured = self._true_state()

    # ================================================================ lifecycle

    def start(self) -> None:
        if self.monitor is not None:
            self.monitor.reset(self.now())
        if self._started:
            self._sensing = True
            return
        self.repose.settle(max_sweeps=200)  # ground that cannot stand as given slides first
        self._settle_crawler()
        self.world.reset_joints(self._theta)
        self.world.step()  # a zero-velocity step: the motors take up gravity, pressures follow
        self._theta, self._theta_rate, self._torques = self.world.joint_states()
        self._theta_rate[:] = 0.0
        self._update_kinematics(measure=True)
        self._pressures = pressures_from_torques(self.machine, self._torques, self._arms, np.zeros(4),
                                                 self.cfg.valve_pressure_drop_bar * 1e5)
        self._edge = self._edge_now()
        self._measured = self._measured_state()
        for name, lidar in self.lidars.items():
            self._next_scan[name] = self._step_count + self._steps_per_scan(lidar)
        self._started = True
        self._sensing = True

    def stop(self) -> None:
        try:
            self._command = None
            if self._pilot is not None:
                self._pilot = np.zeros((4, 2))
            self._drive = None  # the travel motors are valves too: the crawler halts where it is
            if self._neutral_since is None:  # the pilot lines drain over a control step, then the spools centre
                self._neutral_since = self.now() + self.dt
            self.actuators.reset()
            self._sensing = False
        except Exception:  # noqa: BLE001 - stop must never raise
            pass

    def close(self) -> None:
        """Release PyBullet (the backend cannot be used afterwards)."""
        self.stop()
        self.world.close()

    # ================================================================ time

    def now(self) -> float:
        return self._step_count * self.dt

    def advance(self, dt: float) -> None:
        if not self._started:
            raise RuntimeError("SimBackend.advance() before start()")
        target = int(round((self.now() + dt) / self.dt + 1e-9))
        while self._step_count < target:
            self._step()

    # ================================================================ sensing

    def state(self) -> MachineState:
        return self._measured

    def lidar_scans(self) -> list[LidarScan]:
        scans, self._scans = self._scans, []
        return scans

    def capture_stereo(self) -> StereoPair | None:
        if not self._stereo_due():
            return None
        assert self.camera is not None
        true_pose = self._sensor_pose("stereo_camera", "true")
        left, right = self.camera.render(self.terrain, true_pose, self._rng_camera, self._boxes(), self.cfg.noise_scale,
                                         self._board)
        return self._stereo_pair(left, right)

    def stereo_snapshot(self) -> Callable[[], StereoPair] | None:
        """A stereo pair taken now and rendered later: ``capture_stereo`` for a machine that must not pause.

        The ground, the camera's pose and the machine's boxes are copied now; the returned
        function renders from the copies (on another thread, say) while the simulation goes
        on. Its noise comes from a stream drawn off the camera's, so ``capture_stereo``'s
        results are unchanged.
        """
        if not self._stereo_due():
            return None
        assert self.camera is not None
        camera, t = self.camera, self.terrain
        ground = Terrain(t.grid, t.heights, t.rock, t.loose)
        true_pose, boxes, noise = self._sensor_pose("stereo_camera", "true"), self._boxes(), self.cfg.noise_scale
        rng = np.random.default_rng(int(self._rng_camera.integers(2**63)))
        pair = self._stereo_pair(np.empty(0, np.uint8), np.empty(0, np.uint8))
        board = self._board

        def render() -> StereoPair:
            left, right = camera.render(ground, true_pose, rng, boxes, noise, board)
            return dataclasses.replace(pair, left=left, right=right)

        return render

    def _stereo_due(self) -> bool:
        """Whether the camera can take a pair now (enabled, sensing, its rate); if so, now is its last time."""
        if self.camera is None or not self._sensing:
            return False
        now = self.now()
        if now - self._last_stereo < 1.0 / self.camera.rate - 1e-9:
            return False
        self._last_stereo = now
        return True

    def _stereo_pair(self, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> StereoPair:
        assert self.camera is not None
        prior = self._sensor_pose("stereo_camera", "measured")
        return StereoPair(time=self.now(), left=left, right=right, intrinsics=self.camera.intrinsics,
                          baseline=self.camera.baseline, pose_prior=prior, q=self._measured.q.copy())

    # ================================================================ acting

    def command(self, command: ActuatorCommand) -> None:
        velocities = np.asarray(command.velocities, dtype=float)
        if velocities.shape != (4,) or not np.all(np.isfinite(velocities)) or not command.hold > 0:
            self._fault(FAULT_BAD_COMMAND, "executive", f"rejected malformed command {command!r}",
                        FaultSeverity.WARNING)
            return
        if self._estopped:
            return
        self._command = ActuatorCommand(command.time, velocities.copy(), command.hold)

    def command_pilot(self, pressures: FloatArray | None) -> None:
        """Pilot pressures ``(4, 2)`` [bar] (port A extends, B retracts) in force from now on: the input of a
        valve controller (the CAN emulator). ``None`` goes back to velocity references (:meth:`command`).

        Nothing here expires: holding, timing out and checking are the controller's job.
        """
        if pressures is None:
            self._pilot = None
            return
        pilot = np.asarray(pressures, dtype=float)
        if pilot.shape != (4, 2) or not np.all(np.isfinite(pilot)):
            self._fault(FAULT_BAD_COMMAND, "valves", f"rejected malformed pilot pressures {pressures!r}",
                        FaultSeverity.WARNING)
            return
        self._pilot = pilot.copy()

    def halt_travel(self) -> None:
        """Stop the crawler where it is (its travel valves to neutral), the arm unaffected."""
        self._drive = None
        self._measured = dataclasses.replace(self._measured, moving_base=False)

    @property
    def pilot(self) -> FloatArray:
        """Pilot pressures the spools saw in the last step (4, 2) [bar]."""
        return self.actuators.valves.pilot.copy()

    def drive_base(self, target: BasePose) -> None:
        if self._estopped:
            self._fault(FAULT_BAD_COMMAND, "executive", "drive_base refused: emergency stop latched",
                        FaultSeverity.WARNING)
            return
        spec = self.machine.spec.undercarriage
        plan = DrivePlan.plan(self._odometry, target, self.now(), spec.drive_speed, math.radians(spec.turn_rate))
        odo, scale = self.cfg.odometry, self.cfg.noise_scale
        error = OdometryError.draw(self._rng_odometry, odo.travel_error * scale, odo.lateral_error * scale,
                                   odo.heading_error * scale)
        self._drive = SlippingDrive(plan, self._base, error)
        # the machine knows it is driving from the command on, not from the next sample
        self._measured = dataclasses.replace(self._measured, moving_base=True)

    def estop(self, reason: str) -> None:
        """Neutral now and latched: commands and drives dropped, and the pilot supply cut off from the next step
        on, which drains every pilot line (a stuck pilot valve's too) so the spools centre."""
        self._latch_estop()
        self._fault(FAULT_ESTOP, "estop", f"emergency stop: {reason}", FaultSeverity.STOP)

    def faults(self) -> list[Fault]:
        return list(self._faults)

    def neutral_after_ms(self) -> list[float | None]:
        """Per fault (as :meth:`faults`): machine time from it until every spool was centred [ms].

        Centred: no spool's effective pilot pressure above its crack pressure (the pilot supply cut, or
        neutral commands the spools obey), the sim's counterpart of the CAN controller confirming the cut;
        each spool then closes with its lag (~0.4 s to 1 % from full). A spool still open when :meth:`stop`
        is called centres one control step later (its pilot line drains). 0 for a fault raised while they
        already were, None for a warning or while a spool is still open.
        """
        since = self._neutral_since
        return [None if f.severity < FaultSeverity.STOP or since is None else max(since - f.time, 0.0) * 1e3
                for f in self._faults]

    # ================================================================ evaluation

    def ground_truth(self) -> GroundTruth:
        return GroundTruth(time=self.now(), grid=self.terrain.grid, heights=self.terrain.heights.copy(),
                           state=self._true_state(), bucket_soil=self.soil.bucket,
                           obstacles=self.obstacles.truth(self.now(), self.terrain.height_at))

    def true_state(self) -> MachineState:
        return self._true_state()

    def soil_volume(self) -> dict[str, float]:
        """Where the soil is [m^3]: on the grid, in the bucket, in the air, off the grid; and the total."""
        s = self.soil
        parts = {"grid": self.terrain.volume(), "bucket": s.bucket, "air": s.air_volume(), "off_grid": s.off_grid,
                 "pushed": s.pending}
        parts["total"] = sum(parts.values())
        return parts

    def place_board(self, pose: Transform | None, size: BoardSpec | None = None) -> PlacedBoard | None:
        """Hold a checkerboard at ``pose`` (board frame -> site; None takes it away): ``size`` is its pattern and
        outline (:class:`~earthcut.model.calibration.board.BoardSpec`: inner corners, square, white border;
        default 7 x 10 corners of 10 cm, 1.2 m x 0.9 m). From the next pair and scan on the camera draws it (in
        front of the ground, behind the machine where the machine is nearer) and the LiDARs see it as a thin plane
        (:mod:`.board`); a snapshot keeps it. Returns the placed board."""
        self._board = None if pose is None else PlacedBoard(size or BoardSpec(), pose)
        return self._board

    @property
    def board(self) -> PlacedBoard | None:
        """The checkerboard held in the scene (:meth:`place_board`), if any."""
        return self._board

    def place_arm(self, q: FloatArray) -> None:
        """Put the arm at configuration ``q`` at rest (a simulator's reset, for tests and scripts)."""
        self._theta = self.kin.joint_angles(self.kin.clip_to_strokes(np.asarray(q, dtype=float)))
        self._theta_rate = np.zeros(4)
        self.world.reset_joints(self._theta)
        self.actuators.reset()
        self._frames_cache.clear()  # the configuration changed within the step: frames and boxes are stale
        self._boxes_cache = None
        self._update_kinematics(measure=True)
        if self._started:
            self.world.step()  # hold: the motors take up the load, the pressures follow
            self._theta, _, self._torques = self.world.joint_states()
            self.world.reset_joints(self._theta)
            self._update_kinematics(measure=True)
            self._pressures = pressures_from_torques(self.machine, self._torques, self._arms, np.zeros(4),
                                                     self.cfg.valve_pressure_drop_bar * 1e5)
        self._edge = self._edge_now()
        self._measured = self._measured_state()

    @property
    def base(self) -> BasePose:
        """The crawler's true pose (the measured state carries the odometry's)."""
        return self._base

    @property
    def odometry(self) -> BasePose:
        """The crawler pose the track odometry reports."""
        return self._odometry

    @property
    def true_extrinsics(self) -> Extrinsics:
        """The sensors' true mounts and the boom angle's zero error (the machine file's and none without
        ``mount_errors``): the truth a calibration is compared with, for evaluation only."""
        nominal = Extrinsics.from_machine(self.machine)
        mounts = {**nominal.mounts, **self._true_mounts}
        return Extrinsics(nominal.links, mounts, self._boom_bias, "sim truth",
                          nominal=not self._true_mounts and not self._boom_bias)

    @property
    def true_q(self) -> FloatArray:
        return self._q.copy()

    @property
    def true_pressures(self) -> FloatArray:
        return self._pressures.copy()

    # ================================================================ internals

    def _initial_configuration(self) -> FloatArray:
        """A rest pose: bucket hanging 1.2 m above the ground 6 m in front, edge down."""
        base = self.site.start
        r = 6.0
        x = base.x + r * math.cos(base.yaw)
        y = base.y + r * math.sin(base.yaw)
        ground = self.terrain.height_at(x, y) - base.z
        result = self.kin.ik(r, ground + 1.2, math.radians(-100.0))
        if result.ok:
            return np.asarray(result.q, dtype=float)
        return self.machine.mid_stroke()

    def _settle_crawler(self) -> None:
        """The crawler takes the attitude of the ground under its tracks; the cabin IMU measures it.

        The measured roll and pitch are the IMU's averaged over the second after the machine
        stops (its 1-sigma noise over the 100 readings of that second), held until the next drive.
        """
        u = self.machine.spec.undercarriage
        roll, pitch = settled_tilt(self.terrain.sample, self._base, u.length, u.track_gauge, u.track_width)
        self._base = dataclasses.replace(self._base, roll=roll, pitch=pitch)
        imu = self.machine.spec.sensors.imus.get("cabin")
        sigma = (float(imu.noise) if imu is not None else 0.0) * self.cfg.noise_scale / 10.0
        noise = sigma * self._rng_tilt.standard_normal(2)
        self._odometry = dataclasses.replace(self._odometry, roll=roll + float(noise[0]),
                                             pitch=pitch + float(noise[1]))
        self.world.set_base(self._base)
        self._frames_cache.clear()
        self._boxes_cache = None

    def _steps_per_scan(self, lidar: LidarSensor) -> int:
        return max(int(round(self.cfg.control_rate / lidar.rate)), 1)

    def _update_kinematics(self, measure: bool = False) -> None:
        """Frame, q, arms and rates of the current joint state; with ``measure``, also the measured state."""
        theta_measured = self.proprio.draw(self._theta) if measure else None
        if theta_measured is not None and self._boom_bias:
            # the boom IMU reads its pitch high: the boom angle up, the stick's (the pitches' difference) down
            theta_measured = theta_measured + np.array([0.0, self._boom_bias, -self._boom_bias, 0.0])
        q, arms, q_measured = lengths_and_arms(self.kin, self._theta, theta_measured)
        self._frame: ArmFrame = arm_frame(self.kin, self._theta, self._base, (q, arms))
        if q_measured is not None:
            self._q_measured = q_measured[0]
        self._q = self._frame.q
        self._arms = self._frame.arms
        self._q_rate = np.concatenate([self._theta_rate[:1], self._theta_rate[1:] * self._arms])

    def _edge_now(self) -> Edge:
        frame = self._frame
        half = 0.5 * self.machine.spec.bucket.width
        bottom = frame.rotate_bucket(self.loads.bottom)
        e_r = frame.e_r[:2]
        if abs(bottom[0]) > 0.1:
            facing = -math.copysign(1.0, float(bottom[0])) * e_r
        else:
            facing = math.copysign(1.0, math.sin(frame.bucket_angle)) * e_r  # the opening's horizontal side
        return Edge(frame.tip - half * frame.e_l, frame.tip + half * frame.e_l, facing)

    def _true_state(self) -> MachineState:
        return MachineState(time=self.now(), q=self._q.copy(), q_rate=self._q_rate.copy(),
                            pressures=self._pressures.copy(), base=self._base, moving_base=self._drive is not None)

    def _measured_state(self) -> MachineState:
        """The measured state from the noise drawn by the last ``_update_kinematics(measure=True)``."""
        state = self.proprio.state(self.now(), self._q_measured, self._q_rate, self._pressures, self._odometry,
                                   self._drive is not None)
        return self.injected.measure(state)

    def _fault(self, code: int, source: str, message: str, severity: FaultSeverity) -> None:
        self._faults.append(Fault(code=code, source=source, message=message, time=self.now(), severity=severity))

    def _stop_fault(self, code: int, source: str, message: str) -> None:
        """A stopping fault the backend found itself: recorded, and the e-stop latched (the pilot supply cut)."""
        self._fault(code, source, f"{message}: machine stopped", FaultSeverity.STOP)
        self._latch_estop()

    def _latch_estop(self) -> None:
        """Commands and the drive dropped (the crawler's travel valves neutral: it no longer drives), e-stop latched;
        the next step cuts the pilot supply off."""
        self._estopped = True
        self._command = None
        if self._drive is not None:
            self._drive = None
            self._measured = dataclasses.replace(self._measured, moving_base=False)

    def _commanded(self, t: float) -> FloatArray:
        cmd = self._command
        if cmd is None or self._estopped:
            return np.zeros(4)
        if t > cmd.time + cmd.hold + 1e-9:
            self._command = None  # stale: neutral
            return np.zeros(4)
        return cmd.velocities

    def _cut_depth(self, edge: Edge, travel: FloatArray) -> float:
        """Mean depth of the edge below the uncut ground just ahead of it (5 points across)."""
        norm = math.hypot(float(travel[0]), float(travel[1]))
        ahead = travel / norm * self.terrain.cell if norm > 1e-9 else np.zeros(2)
        pts = edge.a[None, :2] + _ACROSS * (edge.b[:2] - edge.a[:2])[None, :] + ahead
        h = self.terrain.sample(pts[:, 0], pts[:, 1])
        return float(np.maximum(h - edge.z, 0.0).mean())

    def _step(self) -> None:
        t = self.now()
        dt = self.dt
        u_cmd = self._commanded(t)

        # crawler
        if self._drive is not None and self.injected.tracks_blocked(t):
            self._drive = self._drive.delayed(dt)  # tracks stuck: the drive makes no progress this step
        elif self._drive is not None:
            tilt = dict(roll=self._base.roll, pitch=self._base.pitch)  # held while driving; settles on arrival
            measured = dict(roll=self._odometry.roll, pitch=self._odometry.pitch)
            self._base = dataclasses.replace(self._drive.true_pose(t + dt), **tilt)
            self._odometry = dataclasses.replace(self._drive.odometry(t + dt), **measured)
            if self._drive.done(t + dt):
                self._drive = None
                self._settle_crawler()
            self.world.set_base(self._base)
            self._frames_cache.clear()
            self._boxes_cache = None
            self._update_kinematics()
            self._edge = self._edge_now()
            if self.collision is not None and np.hypot(*(self.collision.centre() - [self._base.x, self._base.y])) > 2.0:
                self.collision.recentre((self._base.x, self._base.y))

        # loads at the current state
        q, edge = self._q, self._edge
        tip = edge.mid
        tip_velocity = self._frame.tip_velocity(self._theta_rate)
        depth = self._cut_depth(edge, tip_velocity[:2])
        rock_pen = -math.inf
        if self.terrain.rock is not None:
            rock_pen, _ = self._rock_contact(tip)
        load = self.loads.loads(self._frame, tip_velocity, depth, self.soil.bucket, dt=dt)

        # valves, pump, motors, physics
        pilot = self._pilot if self._pilot is not None else self.actuators.pilot_for_command(u_cmd, q)
        pilot = self.injected.pilot(pilot, t)  # a stuck pilot valve holds its pressure
        if self._estopped:
            pilot = np.zeros((4, 2))  # the pilot supply is cut off: every pilot line drains
        u = self.actuators.step_pilot(pilot, q, self._pressures)
        if not self.actuators.valves.centred():
            self._neutral_since = None
        elif self._neutral_since is None:
            self._neutral_since = t + dt  # centred over this step
        rates = np.concatenate([u[:1], u[1:] / self._arms])
        # never step past a stroke end: near the bucket linkage's dead points dl/dtheta is small
        theta = self._theta[1:]
        rates[1:] = np.minimum(np.maximum(rates[1:], (self.kin.angle_min - theta) / dt),
                               (self.kin.angle_max - theta) / dt)
        # Which side of each cylinder is loaded decides its relief force (head or rod area);
        # predict it from the last torques and the change of the loads on the bucket since.
        external = load.dig_force + load.weight
        predicted = self._torques - self._frame.joint_torques(external - self._last_external)
        self._last_external = external
        sign = np.sign(np.concatenate([predicted[:1], predicted[1:] / self._arms]))
        slow_in_soil = depth > 0.0 and math.sqrt(float(tip_velocity @ tip_velocity)) < SUBSTEP_SPEED
        contact = slow_in_soil or rock_pen > -ROCK_SUBSTEP_MARGIN
        scale = np.concatenate([[1.0], np.abs(self._arms)])
        for attempt in range(2):
            torque_limits = self.actuators.joint_force_limits(sign) * scale
            self.world.drive(rates, torque_limits)
            self.world.push("bucket", load.weight, load.load_point)
            if contact:
                # Stiff contact: near rest the digging resistance changes fast with speed and
                # bedrock is a stiff spring; evaluated once per control step either would
                # chatter, so the step is split and both follow the state.
                self.world.step(lambda: self._contact_forces(depth), substeps=CONTACT_SUBSTEPS)
            else:
                self.world.push("cutting_edge", load.dig_force, load.edge_point)
                self.world.step()
            theta, theta_rate, torques = self.world.joint_states()
            # A cylinder pinned at the relief force of the side it was not loaded on after all
            # (the load reversed within the step) gets the step again with the other side's.
            actual = np.sign(np.concatenate([torques[:1], torques[1:] / self._arms]))
            wrong = (actual != sign) & (actual != 0.0) & (np.abs(torques) >= 0.999 * torque_limits)
            if attempt == 1 or not wrong.any():
                break
            sign = np.where(wrong, actual, sign)
            self.world.restore(self._theta, self._theta_rate)
        arms_before = self._arms
        self._theta, self._theta_rate, self._torques = theta, theta_rate, torques
        self._update_kinematics(measure=True)
        self._pressures = pressures_from_torques(self.machine, self._torques, arms_before, self._q_rate,
                                                 self.cfg.valve_pressure_drop_bar * 1e5)
        self._step_count += 1
        now = self.now()

        # relief warning: an actuator pinned at its force limit and (nearly) not moving although asked to
        stalled = np.abs(self._theta_rate) < 0.3 * np.abs(rates)
        pinned = (np.abs(self._torques) >= 0.999 * torque_limits) & (np.abs(u) > 1e-4) & stalled
        self._relief_steps = np.where(pinned, self._relief_steps + 1, 0)
        if np.any(self._relief_steps == self._relief_after):
            names = [n for n, k in zip(("swing", "boom", "stick", "bucket"), self._relief_steps)
                     if k == self._relief_after]
            self._fault(FAULT_RELIEF, "hydraulics", f"{', '.join(names)} held at relief pressure (stalled)",
                        FaultSeverity.WARNING)

        # soil
        new_edge = self._edge_now()
        cut = self.soil.cut(edge, new_edge, now)
        cutting = cut.removed > 0.0 or self.terrain.height_at(new_edge.mid[0], new_edge.mid[1]) > new_edge.z + 1e-3
        up = self._frame.opening_up
        self.soil.carry(new_edge, math.acos(max(-1.0, min(1.0, up))), cutting, dt, now)
        self._edge = new_edge
        if self._step_count % self._flush_every == 0:
            self.soil.flush()
            self.soil.land(now)
        if self._repose_every and self._step_count % self._repose_every == 0:
            self.repose.step(self.cfg.repose_sweeps)

        # proprioception, contact checks, LiDARs
        self._measured = self._measured_state()
        if self._collision_every and self._step_count % self._collision_every == 0:
            self._check_contacts()
        if self._sensing:
            for name, lidar in self.lidars.items():
                if self._step_count >= self._next_scan[name]:
                    self._next_scan[name] += self._steps_per_scan(lidar)
                    scan = self._scan(name, lidar)  # the sensor spins on: its noise stream as without the fault
                    if self.injected.delivers_scan(name, now):
                        self._scans.append(scan)
                        if self.monitor is not None:
                            self.monitor.scan(name, now)

        # the monitor, on what was just published (off in pilot mode: there the CAN backend watches the machine)
        if self.monitor is not None and self._sensing and self._pilot is None and not self._estopped:
            finding = self.monitor.check(now, self._measured, u_cmd)
            if finding is not None:
                self._stop_fault(*finding)

    def _rock_contact(self, tip: FloatArray) -> tuple[float, FloatArray]:
        """Penetration of the edge into bedrock (negative: above it) and the rock's normal."""
        z, gx, gy = self.terrain.sample_rock(np.array([tip[0]]), np.array([tip[1]]))
        normal = np.array([-float(gx[0]), -float(gy[0]), 1.0])
        return float(z[0] - tip[2]), normal / math.sqrt(float(normal @ normal))

    def _contact_forces(self, depth: float) -> list[tuple[str, FloatArray, FloatArray]]:
        """Digging resistance (at the step's cut ``depth``) and bedrock contact on the edge from the current
        PyBullet state (per substep)."""
        theta, rate, _ = self.world.joint_states()
        frame = arm_frame(self.kin, theta, self._base, (self._q, self._arms))  # q, arms of the step's start
        velocity = frame.tip_velocity(rate)
        load = self.loads.loads(frame, velocity, depth, self.soil.bucket, dt=self.dt / CONTACT_SUBSTEPS)
        force = load.dig_force
        if self.terrain.rock is not None:
            force = force + rock_force(*self._rock_contact(frame.tip), velocity)
        return [("cutting_edge", force, frame.tip)]

    def _check_contacts(self) -> None:
        assert self.collision is not None
        self.collision.sync()
        found = self.collision.contacts(("boom", "stick", "cabin"))
        touching = {name for name, depth in found.items() if depth < -CONTACT_TOLERANCE}
        for name in sorted(touching - self._contact_active):
            if name == "stick":
                self._fault(FAULT_STICK_CONTACT, "collision", f"stick touches the ground ({-found[name]:.2f} m)",
                            FaultSeverity.WARNING)
            else:
                self._fault(FAULT_BODY_CONTACT, "collision",
                            f"{name} in the ground ({-found[name]:.2f} m): machine stopped", FaultSeverity.STOP)
                self._estopped = True
                self._command = None
                self._drive = None
        self._contact_active = touching

    def _scatterers(self) -> tuple[Scatterer, ...]:
        out = []
        now = self.now()
        if self.cfg.dust_fraction > 0.0 and now - self.soil.last_cut_time < DUST_TIME:
            centre = self._edge.mid + np.array([0.0, 0.0, 0.4])
            out.append(Scatterer(centre, self.cfg.dust_fraction, radius=self.cfg.dust_radius))
        stream = self.soil.falling_stream()
        if stream is not None and self.cfg.falling_dirt_fraction > 0.0:
            xy, top, bottom = stream
            if top > bottom + 0.05:
                rotation = np.column_stack([self._frame.e_r, self._frame.e_l, self._frame.e_z])  # along the arm
                half = np.array([0.25, 0.5 * self.machine.spec.bucket.width, 0.5 * (top - bottom)])
                out.append(Scatterer(np.array([xy[0], xy[1], 0.5 * (top + bottom)]), self.cfg.falling_dirt_fraction,
                                     rotation=rotation, half_extents=half))
        return tuple(out)

    def _link_frames(self, which: str) -> dict[str, Transform]:
        """Link frames of the true or measured configuration, computed once per step."""
        cached = self._frames_cache.get(which)
        if cached is None or cached[0] != self._step_count:
            q, base = (self._q, self._base) if which == "true" else (self._measured.q, self._odometry)
            cached = (self._step_count, self.machine.link_transforms(q, base))
            self._frames_cache[which] = cached
        return cached[1]

    def _sensor_pose(self, name: str, which: str) -> Transform:
        """Where sensor ``name`` is ("true": its true mount at the true configuration) or, from the measured
        configuration and the machine file's mount, where the machine thinks it is ("measured")."""
        mount = self.machine.mount(name)
        if name not in self._mounts:
            self._mounts[name] = Transform.from_xyz_rpy(mount.xyz, mount.rpy)
        placed = self._true_mounts.get(name, self._mounts[name]) if which == "true" else self._mounts[name]
        return self._link_frames(which)[mount.link] @ placed

    def _boxes(self):
        key = self._step_count
        if self._boxes_cache is None or self._boxes_cache[0] != key:
            self._boxes_cache = (key, self.machine.bodies.boxes(self._link_frames("true")))
        return self._boxes_cache[1]

    def _scan(self, name: str, lidar: LidarSensor) -> LidarScan:
        assert self.blocks is not None
        true_pose = self._sensor_pose(name, "true")
        boxes = self.obstacles.with_machine(self._boxes(), self.now(), self.terrain.height_at)
        points = lidar.scan(self.terrain, self.blocks, true_pose, boxes, self._lidar_rng[name],
                            self.cfg.noise_scale, self._scatterers(), self._rigid[name], board=self._board)
        if self.cfg.scan_pose == "true":
            pose, base = true_pose, self._base
        else:
            pose, base = self._sensor_pose(name, "measured"), self._odometry
        return LidarScan(sensor=name, time=self.now(), points=points, pose=pose, q=self._measured.q.copy(),
                         base=base)

    # ================================================================ checkpoint

    def snapshot(self) -> bytes:
        """The whole simulated world as bytes (:mod:`.snapshot`): terrain, soil, machine, streams."""
        from . import snapshot

        return snapshot.dumps(self)

    def restore(self, data: bytes) -> None:
        """Continue from a :meth:`snapshot` of a backend built from the same mission and seed."""
        from . import snapshot

        snapshot.load_into(self, data)
