"""A scripted dig-dump cycle on the simulator, and pictures of the ground before and after.

The script is what an operator's repeated cycle looks like, built from the model's
inverse kinematics: approach above the cut, penetrate, drag the edge toward the
machine at a set depth, curl, lift, swing to the dump site, open the bucket, swing
back. Each cycle digs deeper. Waypoints are joined by straight lines in the arm
plane (subdivided through IK) and timed at the cylinders' reference speeds; a
proportional controller with feed-forward tracks them at 10 Hz from the *measured*
state, as the executive's MPC would.

Run ``python -m earthcut.backends.sim.demo --out DIR``: it writes ``before.png``,
``after.png`` and ``difference.png`` (height maps) and prints what happened.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from earthcut.backends.base import SiteSetup
from earthcut.model.cli_types import whole, within
from earthcut.model.machine import Machine, load_machine
from earthcut.model.messages import ActuatorCommand, MachineState
from earthcut.model.trajectory import Trajectory

from .backend import SimBackend
from .scenarios import bank_site

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Pose:
    """A waypoint in the arm plane: tip (r, z) above track bottom, bucket angle, swing; or a raw q."""

    r: float = 0.0
    z: float = 0.0
    bucket_angle: float = 0.0
    swing: float = 0.0
    q: tuple[float, float, float, float] | None = None
    steps: int = 1  # straight-line subdivisions from the previous waypoint
    dwell: float = 0.0  # time to stay at the waypoint [s]


def demo_site() -> SiteSetup:
    """The demo's site (:func:`.scenarios.bank_site`)."""
    return bank_site()


def cycle_waypoints(machine: Machine, depth: float, ground: float = 0.0, dump_swing: float = math.pi / 2,
                    start_r: float = 8.0, end_r: float = 5.5) -> list[Pose]:
    """One dig-dump cycle: penetrate at ``start_r``, drag to ``end_r`` at ``depth`` below ``ground``."""
    deg = math.radians
    z_cut = ground - depth
    lift = ground + 2.8
    curled = machine.kinematics.ik_one(end_r - 0.2, lift, deg(-190.0))
    dump = curled.copy()
    dump[0] = dump_swing
    dump[3] = machine.length_min[2] + 0.02  # bucket cylinder retracted: bucket wide open
    return [
        Pose(start_r, ground + 0.6, deg(-75.0)),  # approach above the cut
        Pose(start_r - 0.2, z_cut, deg(-75.0), steps=4),  # penetrate
        Pose(end_r, z_cut, deg(-105.0), steps=12),  # drag toward the machine
        Pose(end_r - 0.2, z_cut + 0.3, deg(-185.0), steps=4),  # curl
        Pose(end_r - 0.2, lift, deg(-190.0), steps=4),  # lift out
        Pose(q=tuple(dump[:3]) + (float(curled[3]),), dwell=0.5),  # swing to the dump site
        Pose(q=tuple(dump), dwell=1.5),  # open: dump
        Pose(q=tuple(dump[:3]) + (float(curled[3]),)),  # close
        Pose(q=tuple(curled[:1]) + tuple(dump[1:3]) + (float(curled[3]),)),  # swing back
    ]


def _configuration(machine: Machine, previous: FloatArray, pose: Pose, fraction: float) -> FloatArray:
    """IK of a point on the straight line from ``previous``'s tip to ``pose``."""
    kin = machine.kinematics
    if pose.q is not None:
        return previous + fraction * (np.asarray(pose.q) - previous)
    planar = kin.planar(previous)
    r0, z0 = planar.tip
    phi0 = float(planar.bucket_angle)
    r = r0 + fraction * (pose.r - r0)
    z = z0 + fraction * (pose.z - z0)
    phi = phi0 + fraction * (pose.bucket_angle - phi0)
    swing = float(previous[0]) + fraction * (pose.swing - float(previous[0]))
    return kin.ik_one(float(r), float(z), phi, swing)


def script_trajectory(machine: Machine, q_start: FloatArray, waypoints: list[Pose], speed: float = 1.0) -> Trajectory:
    """Knots through the waypoints, each segment timed at the reference speeds (x ``speed``)."""
    hyd = machine.hydraulics
    knots = [np.asarray(q_start, dtype=float)]
    times = [0.0]
    for pose in waypoints:
        start = knots[-1]
        for k in range(1, pose.steps + 1):
            q = _configuration(machine, start, pose, k / pose.steps)
            duration = max(float(np.max(np.abs(q - knots[-1]) / (hyd.reference_velocity * speed))), 0.1)
            knots.append(q)
            times.append(times[-1] + duration)
        if pose.dwell > 0.0:
            knots.append(knots[-1].copy())
            times.append(times[-1] + pose.dwell)
    return Trajectory(np.array(times), np.array(knots), label="scripted dig-dump cycle")


class TrajectoryTracker:
    """Feed-forward plus proportional feedback on the measured configuration, at 10 Hz."""

    GAINS = np.array([1.0, 2.0, 2.0, 2.0])  # 1/s

    def __init__(self, machine: Machine, trajectory: Trajectory, t0: float):
        self.machine = machine
        self.trajectory = trajectory
        self.t0 = t0

    @property
    def end(self) -> float:
        return self.t0 + self.trajectory.duration

    def command(self, state: MachineState) -> ActuatorCommand:
        tau = state.time - self.t0
        ref = self.trajectory.sample(tau)
        ff = self.trajectory.velocity(tau)
        error = ref - state.q
        error[0] = (error[0] + math.pi) % (2 * math.pi) - math.pi
        vmax = self.machine.hydraulics.velocity_max
        u = np.clip(ff + self.GAINS * error, -vmax, vmax)
        return ActuatorCommand(time=state.time, velocities=u, hold=0.2)


def run_cycles(backend: SimBackend, duration: float = 60.0, depth_step: float = 0.25, tick: float = 0.1,
               read_sensors: bool = True) -> dict[str, float]:
    """Dig-dump cycles for ``duration`` seconds of machine time; returns figures of the run."""
    machine = backend.machine
    start_volume = backend.soil_volume()
    before = backend.ground_truth().heights
    ground = float(backend.site.start.z)  # depths are below the level ground the machine stands on
    cycle = 0
    tracker: TrajectoryTracker | None = None
    max_pressure = 0.0
    peak_fill = 0.0
    scans = points = 0
    wall = time.perf_counter()
    cpu = time.process_time()
    end = backend.now() + duration
    fills: list[float] = []
    while backend.now() < end - 1e-9:
        state = backend.state()
        if tracker is None or state.time >= tracker.end + 0.5:
            if tracker is not None:
                fills.append(peak_fill)
            cycle += 1
            waypoints = cycle_waypoints(machine, depth=depth_step * cycle, ground=ground)
            tracker = TrajectoryTracker(machine, script_trajectory(machine, state.q, waypoints), state.time)
            peak_fill = 0.0
        backend.command(tracker.command(state))
        backend.advance(min(tick, end - backend.now()))
        peak_fill = max(peak_fill, backend.soil.bucket)
        max_pressure = max(max_pressure, float(backend.true_pressures.max()))
        if read_sensors:
            for scan in backend.lidar_scans():
                scans += 1
                points += len(scan.points)
    wall = time.perf_counter() - wall
    cpu = time.process_time() - cpu
    after = backend.ground_truth().heights
    cell2 = backend.terrain.cell**2
    change = after - before
    dug = float(-change[change < 0].sum()) * cell2
    dumped = float(change[change > 0].sum()) * cell2
    volume = backend.soil_volume()
    return {
        "machine_time_s": duration,
        "wall_time_s": wall,
        "real_time_factor": duration / wall,
        "cpu_time_s": cpu,
        "real_time_factor_cpu": duration / cpu,  # robust to other work on a shared machine
        "cycles_started": float(cycle),
        "mean_peak_bucket_fill_m3": float(np.mean(fills)) if fills else float(peak_fill),
        "volume_lowered_m3": dug,
        "volume_raised_m3": dumped,
        "volume_error_m3": volume["total"] - start_volume["total"],
        "max_pressure_bar": max_pressure / 1e5,
        "lidar_scans": float(scans),
        "lidar_points_per_scan": points / max(scans, 1),
        "faults": float(len(backend.faults())),
    }


def save_height_maps(backend: SimBackend, before: FloatArray, out: Path) -> list[Path]:
    """Before/after/difference images of the ground (matplotlib, headless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    grid = backend.terrain.grid
    after = backend.ground_truth().heights
    # show the working area: where the ground changed and the machine, with a margin
    changed = np.abs(after - before) > 1e-3
    xs, ys = grid.x_centres(), grid.y_centres()
    base = backend.base
    x_lo, x_hi, y_lo, y_hi = base.x, base.x, base.y, base.y
    if changed.any():
        rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
        x_lo, x_hi = min(x_lo, xs[cols[0]]), max(x_hi, xs[cols[-1]])
        y_lo, y_hi = min(y_lo, ys[rows[0]]), max(y_hi, ys[rows[-1]])
    view, (sy, sx) = grid.crop((x_lo - 3.0, x_hi + 3.0), (y_lo - 3.0, y_hi + 3.0))
    x0, x1, y0, y1 = view.extent
    paths = []
    lo = float(min(before[sy, sx].min(), after[sy, sx].min()))
    hi = float(max(before[sy, sx].max(), after[sy, sx].max()))
    for name, data, cmap, limits in (("before", before, "terrain", (lo, hi)), ("after", after, "terrain", (lo, hi)),
                                     ("difference", after - before, "RdBu", None)):
        data = data[sy, sx]
        fig, ax = plt.subplots(figsize=(7, 6))
        if limits is None:
            span = max(float(np.abs(data).max()), 1e-3)
            limits = (-span, span)
        image = ax.imshow(data, origin="lower", extent=(x0, x1, y0, y1), cmap=cmap, vmin=limits[0], vmax=limits[1])
        fig.colorbar(image, ax=ax, label="height [m]" if name != "difference" else "after - before [m]")
        ax.plot([base.x], [base.y], "k+", markersize=12)
        dump = backend.site.dump_site
        ax.plot([dump[0]], [dump[1]], "kx", markersize=8)
        ax.set(title=f"ground {name} (+ machine, x dump site)", xlabel="x [m]", ylabel="y [m]")
        path = out / f"{name}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    return paths


#: the longest demo [s of machine time]: an hour of scripted cycles is already far more than a demo needs
MAX_DURATION = 3600.0


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for the height-map images")
    parser.add_argument("--duration", type=within(0.0, MAX_DURATION, " s"), default=60.0,
                        help=f"machine time to run, in (0, {MAX_DURATION:g}] s (default 60)")
    parser.add_argument("--soil", default="loam", choices=("sandy_loam", "loam", "clay_loam"))
    parser.add_argument("--seed", type=whole(0), default=0, help="seed of the simulator's noise, at least 0")
    parser.add_argument("--no-sensors", action="store_true", help="LiDARs off (faster)")
    args = parser.parse_args(argv)
    config: dict[str, object] = {"soil": args.soil}
    if args.no_sensors:
        config["lidars"] = {"cabin_lidar": {"enabled": False}, "boom_lidar": {"enabled": False}}
    backend = SimBackend(load_machine(), demo_site(), config, seed=args.seed)
    backend.start()
    before = backend.ground_truth().heights
    figures = run_cycles(backend, args.duration)
    paths = save_height_maps(backend, before, args.out)
    figures["images"] = [str(p) for p in paths]  # type: ignore[assignment]
    print(json.dumps(figures, indent=2))
    backend.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
