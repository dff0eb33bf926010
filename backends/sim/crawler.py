"""Driving the crawler between base locations: turn, drive straight, turn.

The plan turns on the spot toward the target (or away from it, to drive in reverse
when that needs less turning), drives straight at the machine file's drive speed,
then turns to the target heading at the turn rate. Height follows linearly from
start to target. A 10 m move of the HX300 takes ~11 s of driving plus the turns.

The machine follows the plan by its track odometry; where it truly goes differs by the
drive's slip (:class:`SlippingDrive`): the simulator reports the odometry pose, as a
machine knows it, and keeps the true one for evaluation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from earthcut.model.frames import BasePose, wrap_angle


@dataclass(frozen=True)
class DrivePlan:
    start: BasePose
    target: BasePose
    t0: float
    heading: float  # heading while driving straight
    reverse: bool
    turn1: float  # durations [s]
    drive: float
    turn2: float
    distance: float

    @property
    def duration(self) -> float:
        return self.turn1 + self.drive + self.turn2

    @staticmethod
    def plan(start: BasePose, target: BasePose, t0: float, speed: float, turn_rate: float) -> "DrivePlan":
        dx, dy = target.x - start.x, target.y - start.y
        distance = math.hypot(dx, dy)
        if distance < 1e-3:
            heading, reverse = start.yaw, False
        else:
            forward = math.atan2(dy, dx)
            backward = forward + math.pi
            reverse = abs(float(wrap_angle(backward - start.yaw))) < abs(float(wrap_angle(forward - start.yaw)))
            heading = backward if reverse else forward
        turn1 = abs(float(wrap_angle(heading - start.yaw))) / turn_rate
        turn2 = abs(float(wrap_angle(target.yaw - heading))) / turn_rate
        return DrivePlan(start, target, t0, heading, reverse, turn1, distance / speed, turn2, distance)

    def pose(self, t: float) -> BasePose:
        """Where the crawler is at time ``t``."""
        s, g = self.start, self.target
        tau = min(max(t - self.t0, 0.0), self.duration)
        frac = 0.0 if self.duration <= 0.0 else tau / self.duration
        z = s.z + (g.z - s.z) * frac
        if tau < self.turn1:
            turn = float(wrap_angle(self.heading - s.yaw))
            return BasePose(s.x, s.y, z, float(wrap_angle(s.yaw + turn * tau / self.turn1)))
        tau -= self.turn1
        if tau < self.drive:
            f = tau / self.drive
            return BasePose(s.x + (g.x - s.x) * f, s.y + (g.y - s.y) * f, z, float(wrap_angle(self.heading)))
        tau -= self.drive
        turn = float(wrap_angle(g.yaw - self.heading))
        f = 1.0 if self.turn2 <= 0.0 else min(tau / self.turn2, 1.0)
        return BasePose(g.x, g.y, z, float(wrap_angle(self.heading + turn * f)))

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.duration - 1e-9


@dataclass(frozen=True)
class OdometryError:
    """How a drive's true motion departs from what the track odometry counts, for one drive.

    ``travel``: share of the planned displacement lost or gained to track slip; ``lateral``:
    sideways creep per metre of displacement; ``heading``: the heading error the drive ends with
    [rad] (spot turns skid; the gyro-aided heading is off by it). Drawn once per drive from the
    backend's seeded stream, so a run is reproducible.
    """

    travel: float = 0.0
    lateral: float = 0.0
    heading: float = 0.0

    @staticmethod
    def draw(rng, travel_sigma: float, lateral_sigma: float, heading_sigma: float) -> "OdometryError":
        z = rng.standard_normal(3)
        return OdometryError(float(travel_sigma * z[0]), float(lateral_sigma * z[1]), float(heading_sigma * z[2]))


@dataclass(frozen=True)
class SlippingDrive:
    """A drive as the odometry sees it (:class:`DrivePlan`, which the machine follows) and as it happens.

    The machine steers its *odometry* pose along the plan; the true pose starts where the
    machine truly was (``true_start``, offset from the odometry start by whatever earlier
    drives left) and takes the plan's displacement scaled and skewed by ``error``, the heading
    error growing with progress. So a crawler that believes it arrived stands a few
    centimetres and a fraction of a degree off — what relocalisation must find.
    """

    plan: DrivePlan
    true_start: BasePose
    error: OdometryError

    def odometry(self, t: float) -> BasePose:
        return self.plan.pose(t)

    def true_pose(self, t: float) -> BasePose:
        p, s = self.plan.pose(t), self.plan.start
        frac = 0.0 if self.plan.duration <= 0.0 else min(max(t - self.plan.t0, 0.0) / self.plan.duration, 1.0)
        dx, dy = p.x - s.x, p.y - s.y
        e = self.error
        dx, dy = dx * (1.0 + e.travel) - dy * e.lateral, dy * (1.0 + e.travel) + dx * e.lateral
        # the displacement in the odometry's start frame, carried to the true start frame
        turn = float(wrap_angle(self.true_start.yaw - s.yaw))
        c, sn = math.cos(turn), math.sin(turn)
        yaw = float(wrap_angle(self.true_start.yaw + float(wrap_angle(p.yaw - s.yaw)) + e.heading * frac))
        return BasePose(self.true_start.x + c * dx - sn * dy, self.true_start.y + sn * dx + c * dy,
                        self.true_start.z + (p.z - s.z), yaw)

    def done(self, t: float) -> bool:
        return self.plan.done(t)

    def delayed(self, dt: float) -> "SlippingDrive":
        """The same drive ``dt`` later: what a step with the tracks blocked makes of it (no progress)."""
        return dataclasses.replace(self, plan=dataclasses.replace(self.plan, t0=self.plan.t0 + dt))


#: samples along and across each track's footprint for the settle plane fit
_ALONG, _ACROSS = 9, 3


def settled_tilt(heights_at, base: BasePose, length: float, gauge: float, track_width: float) -> tuple[float, float]:
    """Roll and pitch [rad] of a crawler at ``base`` resting on the ground ``heights_at(x, y)``.

    The tracks bear on the ground over their footprints (``length`` x ``track_width``, ``gauge``
    apart); the crawler takes the attitude of the least-squares plane through the ground
    under them. Loose soil gives under a 30-t machine, so it sits on the mean, not on the
    highest lumps.
    """
    along = np.linspace(-length / 2.0, length / 2.0, _ALONG)
    across = np.concatenate([side * gauge / 2.0 + np.linspace(-track_width / 2.0, track_width / 2.0, _ACROSS)
                             for side in (-1.0, 1.0)])
    a, b = (v.ravel() for v in np.meshgrid(along, across, indexing="ij"))  # crawler frame
    c, s = math.cos(base.yaw), math.sin(base.yaw)
    z = np.asarray(heights_at(base.x + c * a - s * b, base.y + s * a + c * b), dtype=float)
    design = np.column_stack([a, b, np.ones_like(a)])
    (slope_a, slope_b, _), *_ = np.linalg.lstsq(design, z, rcond=None)
    # the crawler's x axis rises by slope_a per metre: pitch (nose down positive) = -atan(slope_a);
    # its y axis rises by slope_b: roll (about x, left side up positive) = atan(slope_b)
    pitch = -math.atan(slope_a)
    roll = math.atan(slope_b * math.cos(pitch))
    return roll, pitch
