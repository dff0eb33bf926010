"""Loads on the arm: soil resistance, soil weight, bedrock contact — and the pressures they cause.

The forces here are applied to the PyBullet arm as external forces (at the cutting
edge and at the centroid of the bucket's load). PyBullet's velocity motors then need
exactly the joint torques that gravity, inertia and these loads demand; a torque
divided by the cylinder's moment arm ``dl/dtheta`` is the cylinder force, and the
force over the loaded side's area is that side's pressure (the other side near tank
pressure, plus the valve's pressure drop on the supplied side). That is how digging
shows up in the pressures the MPC's power constraint is built from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.machine import Machine

from .arm import ArmFrame
from .earthmoving import digging_force
from .soil_presets import SoilParameters

FloatArray = NDArray[np.float64]

GRAVITY = 9.81
#: Soil resists motion; it never drives it. Two guards keep an explicitly applied
#: resistance passive when it is larger than what the cylinders can push against:
#: the part against the travel is capped at what stops an effective tip mass of
#: ``RESISTANCE_MASS`` within one (sub)step (Coulomb friction with a stiction cap),
#: and the part across the travel (FEE's V) fades in with speed up to ``FULL_SPEED``.
RESISTANCE_MASS = 2000.0  # kg, below the arm's effective mass at the edge in any pose [E]
FULL_SPEED = 0.15  # m/s
#: the FEE failure wedge is no deeper than about the bucket: deeper, the bucket is buried [m]
MAX_CUT_DEPTH = 1.0
#: bedrock contact stiffness and damping at the cutting edge [E]
ROCK_STIFFNESS = 2.0e7  # N/m
ROCK_DAMPING = 4.0e5  # N s/m


def polygon_centroid(poly: FloatArray) -> FloatArray:
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)


@dataclass(frozen=True)
class ArmLoad:
    """External forces on the bucket this step (site frame) and where they act."""

    dig_force: FloatArray  # (3,) at the cutting edge
    weight: FloatArray  # (3,) soil weight at the load centroid
    edge_point: FloatArray  # (3,)
    load_point: FloatArray  # (3,)


class LoadModel:
    """Soil and bedrock forces on one machine's bucket."""

    def __init__(self, machine: Machine, soil: SoilParameters):
        self.soil = soil
        outline = machine.geometry.bucket_outline
        self.load_centroid = polygon_centroid(outline)  # bucket frame (2D)
        bottom = outline[1] - outline[0]
        self.bottom = bottom / np.linalg.norm(bottom)  # inner bottom, from the edge into the bucket
        self.width = machine.spec.bucket.width
        self.bucket_length = math.sqrt(machine.geometry.bucket_cross_section())

    def rake_angle(self, travel: FloatArray, bottom: FloatArray) -> float:
        """FEE rake angle from the travel direction and the bucket bottom (arm plane)."""
        back = -travel
        raw = math.atan2(back[0] * bottom[1] - back[1] * bottom[0], float(back @ bottom))
        if raw >= 0.0:
            return raw
        return math.radians(10.0) if raw > -math.pi / 2 else math.radians(90.0)  # heel first / bucket backwards

    def loads(self, frame: ArmFrame, tip_velocity: FloatArray, depth: float, bucket_soil: float,
              dt: float = 0.01) -> ArmLoad:
        """Digging resistance and soil weight for the next ``dt`` seconds."""
        e_r, e_l, e_z = frame.e_r, frame.e_l, frame.e_z
        v_r, v_l, v_z = float(tip_velocity @ e_r), float(tip_velocity @ e_l), float(tip_velocity @ e_z)
        speed = math.sqrt(v_r * v_r + v_l * v_l + v_z * v_z)
        dig = np.zeros(3)
        if depth > 0.0 and speed > 1e-6:
            plane_speed = math.hypot(v_r, v_z)
            travel = np.array([v_r, v_z]) / plane_speed if plane_speed > 1e-9 else np.array([-1.0, 0.0])
            rake = self.rake_angle(travel, frame.rotate_bucket(self.bottom))
            digging = digging_force(self.soil, min(depth, MAX_CUT_DEPTH), self.width, rake, speed, bucket_soil,
                                    self.bucket_length)
            along = min(digging.along, RESISTANCE_MASS * speed / dt)
            across = digging.normal * min(1.0, speed / FULL_SPEED) ** 2
            normal = np.array([-travel[1], travel[0]])  # the side of the travel away from the bucket bottom
            in_plane = (-along * travel + across * normal) * (plane_speed / speed)
            lateral = -along * v_l / speed
            dig = in_plane[0] * e_r + in_plane[1] * e_z + lateral * e_l
        load_point = frame.bucket_point(self.load_centroid)
        weight = np.array([0.0, 0.0, -self.soil.density * bucket_soil * GRAVITY])
        return ArmLoad(dig, weight, frame.tip.copy(), load_point)


def rock_force(penetration: float, normal: FloatArray, tip_velocity: FloatArray) -> FloatArray:
    """Bedrock's push on an edge ``penetration`` metres into it: a stiff, damped contact along its normal."""
    if penetration <= 0.0:
        return np.zeros(3)
    closing = max(-float(tip_velocity @ normal), 0.0)
    return (ROCK_STIFFNESS * penetration + ROCK_DAMPING * closing) * normal


def pressures_from_torques(machine: Machine, torques: FloatArray, arms: FloatArray, u: FloatArray,
                           valve_drop: float) -> FloatArray:
    """Extend/retract pressures (4, 2) [Pa] from the joint torques the motors applied.

    Cylinder force = torque / (dl/dtheta); swing torque = pressure difference x
    displacement. The loaded side carries force / area on top of the tank pressure
    acting on the other side; the supplied side adds the valve's drop, growing with
    the square of the speed. Everything is capped at the relief pressure.
    """
    hyd = machine.hydraulics
    force = np.empty(4)
    force[0] = torques[0]
    force[1:] = torques[1:] / arms
    a_e, a_r, pt = hyd.extend_area, hyd.retract_area, hyd.tank_pressure
    p = np.full((4, 2), pt)
    push = force >= 0.0
    p[:, 0] = np.where(push, (force + pt * a_r) / a_e, pt)
    p[:, 1] = np.where(push, pt, (-force + pt * a_e) / a_r)
    drop = valve_drop * np.minimum(np.abs(u) / hyd.velocity_max, 1.0) ** 2
    p[:, 0] += np.where(u > 0.0, drop, 0.0)
    p[:, 1] += np.where(u < 0.0, drop, 0.0)
    return np.minimum(p, hyd.relief_pressure)
