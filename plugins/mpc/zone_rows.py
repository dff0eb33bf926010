"""The site's zones as linearised constraint rows of the tracking problem.

``WithinWorkspace?`` stops the machine when a body box comes within its stopping distance
of a zone (:mod:`earthcut.model.zones`); the planner's paths keep out of them. These rows
keep the MPC's plan out as well, so that a tracking error, an overshoot or a corner cut
does not take the arm there: at the *knots* ``k = stride, 2 stride, ..., N`` of the
horizon, for every zone, the clearance of the machine's moving parts

    c_z(q) = min over parts b, samples s of  d_z(p_s(q)) - R - m_b(q_lin) - buffer >= 0

linearised at the predicted state ``q_lin_k`` (the same trajectory the cost is linearised
along) to ``c + g . (q_k - q_lin_k) >= 0``. ``d_z`` is the zone's signed distance (negative
inside: :meth:`~earthcut.model.zones.ExclusionZone.signed_distances`, the line's distance
less its clearance, a buried service's height above its allowed depth for the bucket);
``m_b`` is the part's stopping margin (:func:`~earthcut.model.stopping.stopping_margins`,
what ``WithinWorkspace?`` keeps) and ``buffer`` a little more, so that the check does not
trip on the plan's own linearisation error.

**The parts as ``WithinWorkspace?`` sees them.** Each body box (the crawler's excepted: the
MPC cannot move it) is sampled on the lattice the check every tick uses
(:func:`~earthcut.model.zones.box_points`, ``TICK_STEP``), the points on its faces only (a
zone outside a box is nearest to those). As spheres of the lattice's ``slack`` (``R``) they
cover the box: ``d - R`` is the lower bound on the box's distance the check compares with the
margin, so a plan whose rows hold passes the check by ``buffer`` (less the linearisation's
error). A part is looked at only where its centre could be that near (a Lipschitz screen),
so a site's far zones cost nothing. Each row takes the worst sample at ``q_lin``; its
gradient is the zone's distance gradient there (central differences on the point) times the
sample's motion with each joint (forward differences of the link frames). A row is active
only where the clearance at ``q_lin`` is below ``activation``; others are left out (infinite
bound).

The rows are *soft*: a slack per row with an exact (linear) penalty, so a start already
within the margin (or unable to stop before it) still gives a plan — the one that leaves
it fastest — where hard rows would make the QP infeasible and stop the machine at the
zone's edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.machine import Machine
from earthcut.model.stopping import STOPPING_TIME, stopping_margins
from earthcut.model.bodies import BoxSet
from earthcut.model.zones import DIGGING_PARTS, TICK_STEP, SiteZones, box_points

FloatArray = NDArray[np.float64]

#: finite-difference steps: on a sample point [m], on the swing [rad] and cylinder lengths [m]
POINT_STEP = 1e-4
JOINT_STEP = 1e-5
#: links the MPC cannot move: their boxes are not in the rows
FIXED_LINKS = ("base",)


@dataclass(frozen=True)
class ZoneRowData:
    """The rows of one problem: at ``knots`` (K,) (state indices 1..N), per zone (Z), ``gradient . q >= lower``."""

    knots: NDArray[np.intp]  # (K,)
    gradient: FloatArray  # (K, Z, 4)
    lower: FloatArray  # (K, Z); -inf where a row is not active
    clearance: FloatArray  # (K, Z) the clearance at q_lin [m] (inf: far, or outside a service)

    @property
    def active(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.lower)))


def zone_knots(steps: int, stride: int) -> NDArray[np.intp]:
    """State indices the zone rows sit at: every ``stride``-th step and the last."""
    knots = np.arange(stride, steps + 1, stride)
    if knots.size == 0 or knots[-1] != steps:
        knots = np.append(knots, steps)
    return knots.astype(np.intp)


class PartLattice:
    """The machine's moving boxes as the lattice ``WithinWorkspace?`` checks, in their links' frames: every point a
    sphere of radius ``slack`` (the lattice's), which together cover each box (see the module docstring)."""

    def __init__(self, machine: Machine, step: float = TICK_STEP):
        model = machine.bodies
        self.boxes = np.array([b for b, link in enumerate(model.links) if link not in FIXED_LINKS])
        in_links = BoxSet(tuple(model.names), model.local.translation, model.local.rotation, model.half_extents)
        points, owner, slack = box_points(in_links, step)  # each box's lattice in its link's frame
        # a zone outside a box is nearest to its lattice on the box's faces: the interior points are left out
        local = np.einsum("sji,sj->si", model.local.rotation[owner], points - model.local.translation[owner])
        on_face = np.any(np.abs(np.abs(local) - model.half_extents[owner]) < 1e-9, axis=1)
        moving = np.isin(owner, self.boxes) & on_face
        self.local = points[moving]  # (S, 3) in their links' frames
        self.owner = owner[moving]  # (S,) body box index (of the machine's full box list)
        self.slack = float(slack)  #: every box point lies within this of a lattice point [m]
        #: per moving box: how far any of its lattice points lies from its centre, plus the slack [m] (the screen)
        self.reach = np.linalg.norm(model.half_extents[self.boxes], axis=1) + slack
        self.slot = np.searchsorted(self.boxes, self.owner)  # (S,) index into ``boxes``
        self.link_names = tuple(dict.fromkeys(model.links[b] for b in self.boxes))
        self.link_of = np.array([self.link_names.index(model.links[b]) for b in self.owner])
        self.digs = np.array([model.names[b] in DIGGING_PARTS for b in self.owner])

    def points(self, frames: dict, configs: NDArray[np.intp] | None = None,
               samples: NDArray[np.intp] | None = None) -> FloatArray:
        """Sample centres in the site frame: ``(..., S, 3)`` for link frames batched ``(...)``; or, given index arrays
        ``configs`` and ``samples`` of one shape (frames batched ``(K,)``), those samples at those configurations."""
        rotations = np.stack([frames[name].rotation for name in self.link_names], axis=-3)  # (..., L, 3, 3)
        translations = np.stack([frames[name].translation for name in self.link_names], axis=-2)  # (..., L, 3)
        if configs is None:
            r = rotations[..., self.link_of, :, :]
            return np.einsum("...sij,sj->...si", r, self.local) + translations[..., self.link_of, :]
        links = self.link_of[samples]
        r = rotations[configs, links]
        return np.einsum("...ij,...j->...i", r, self.local[samples]) + translations[configs, links]


class ZoneRows:
    """Linearised zone rows for one machine, site and base pose."""

    def __init__(self, machine: Machine, zones: SiteZones, base: BasePose | None, buffer: float,
                 activation: float, stopping_time: float = STOPPING_TIME):
        self.machine = machine
        self.zones = zones
        self.base = base or BasePose()
        self.buffer = float(buffer)
        self.activation = float(activation)
        self.stopping_time = float(stopping_time)
        self.lattice = PartLattice(machine)
        #: each zone's signed distance of points (..., 3) and whether it is a buried service (bucket only)
        self._distances = ([(z.signed_distances, False) for z in zones.exclusions]
                           + [(z.signed_distances, False) for z in zones.lines]
                           + [(z.heights_above, True) for z in zones.services])

    @property
    def count(self) -> int:
        """Rows per knot: one per zone."""
        return len(self._distances)

    def linearise(self, q_lin: FloatArray, knots: NDArray[np.intp]) -> ZoneRowData:
        """Rows at the ``knots`` of the predicted states ``q_lin`` (N+1, 4).

        A part is sampled only where its centre's distance less its points' reach could come within
        ``activation`` of its margin (the distance is 1-Lipschitz); far from every zone that is no part at all."""
        machine, lattice = self.machine, self.lattice
        q = q_lin[knots]  # (K, 4)
        frames = machine.link_transforms(q, self.base)
        boxes = machine.bodies.boxes(frames)
        margins = stopping_margins(machine, q, self.base, self.stopping_time, boxes)[:, lattice.boxes]  # (K, B)
        down = (stopping_margins(machine, q, self.base, self.stopping_time, boxes, vertical=True)[:, lattice.boxes]
                if self.zones.services else margins)
        centres = boxes.centres[:, lattice.boxes]  # (K, B, 3)
        k, z = len(knots), self.count
        gradient, lower = np.zeros((k, z, 4)), np.full((k, z), -np.inf)
        clearance = np.full((k, z), np.inf)
        for i, (distance, service) in enumerate(self._distances):
            keep = margins if not service else down
            if service:  # inf off the polygon: no Lipschitz screen, only the bucket
                near_box = np.broadcast_to(np.isin(lattice.boxes, lattice.owner[lattice.digs]), keep.shape)
            else:
                near_box = distance(centres) - lattice.reach - keep - self.buffer < self.activation
            configs, samples = np.nonzero(near_box[:, lattice.slot])  # (M,) each: the samples worth a look
            if configs.size == 0:
                continue
            points = lattice.points(frames, configs, samples)
            c = distance(points) - lattice.slack - keep[configs, lattice.slot[samples]] - self.buffer
            table = np.full((k, len(lattice.owner)), np.inf)
            table[configs, samples] = c
            worst = np.argmin(table, axis=1)
            clearance[:, i] = table[np.arange(k), worst]
            near = np.flatnonzero(clearance[:, i] < self.activation)
            if near.size == 0:
                continue
            g = self._gradient(distance, q[near], lattice.points(frames, near, worst[near]), worst[near])
            gradient[near, i] = g
            lower[near, i] = np.einsum("kj,kj->k", g, q[near]) - clearance[near, i]
        return ZoneRowData(knots, gradient, lower, clearance)

    def _gradient(self, distance, q: FloatArray, points: FloatArray, samples: NDArray[np.intp]) -> FloatArray:
        """d(distance of each sample)/dq (K, 4): the distance's gradient at the point times the point's motion."""
        eye = np.eye(3) * POINT_STEP
        shifted = points[:, None, :] + np.concatenate([eye, -eye])[None]  # (K, 6, 3)
        values = distance(shifted)
        with np.errstate(invalid="ignore"):  # a step off a service's polygon: inf - inf
            normal = (values[:, :3] - values[:, 3:]) / (2.0 * POINT_STEP)  # (K, 3)
        normal = np.where(np.isfinite(normal), normal, 0.0)
        perturbed = q[None, :, :] + np.eye(4)[:, None, :] * JOINT_STEP  # (4, K, 4)
        frames = self.machine.link_transforms(perturbed.reshape(-1, 4), self.base)
        configs = np.arange(4 * len(q))
        moved = self.lattice.points(frames, configs, np.tile(samples, 4)).reshape(4, len(q), 3)
        motion = (moved - points[None]) / JOINT_STEP  # dp/dq_j
        return np.einsum("ki,jki->kj", normal, motion)


__all__ = ["PartLattice", "ZoneRowData", "ZoneRows", "zone_knots"]
