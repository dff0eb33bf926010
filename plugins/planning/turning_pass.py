"""A grading pass whose cutting angle turns with the line: down a steep face, round its toe, onto the floor.

A pass at one constant cutting angle cannot get round the toe of a 60 deg face: on the face
only small angles (12-20 deg, the bucket hanging nearly along the face) keep the shell off the
target, and on the floor in front of the toe only large ones (30-65 deg) keep the heel out of the
face behind it (measured on face60's map: no angle of the configured nine is feasible from the
face through the toe). An operator lets the bucket's angle to the travel change as it goes round;
so may a pass, only where the line bends (a crest, a toe, a few bins either side; on a straight
stretch the bucket keeps its angle, as the paper's passes do), and there by the line's own turn
plus at most :data:`ANGLE_STEP` per bin of the plane (2.5 deg per 4 cm bin): the bucket itself
rotates smoothly while the direction of travel turns under it (:func:`turn_steps`).

The schedule comes from the table of feasible (bin, angle) poses (:func:`.grading_poses.feasible`,
one vectorised batch) swept from the pass's start toward the cabin: the angles reachable at a
bin are the feasible ones within one step of those reachable at the bin before, and the pass
ends where none is (moved back out of a bend, as every pass). Back from its end the angle is
kept where it can be and stepped where it must, so the bucket turns only where the line forces
it. A start is taken, as for constant-angle passes, only where an entry ramp sets the bucket down
from above the ground (:func:`.grading_poses.entry_ramp`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .arm import ArmModel
from .config import PlannerConfig
from .excavation_plane import ExcavationPlane
from .grading_line import incline
from .grading_poses import entry_ramp, feasible, out_of_bend, ramp_angles

FloatArray = NDArray[np.float64]

#: Largest change of the cutting angle between neighbouring bins of a turning pass [rad].
ANGLE_STEP = np.radians(2.5)
#: Start bins tried, from the far end inward (every third bin, as for constant-angle passes).
START_TRIES = 20
#: Turn of the grading line between neighbouring bins above which it bends there [rad].
BEND_MIN = np.radians(0.5)
#: Bins each side of a bend where the angle may change too (the shell meets the face a little before the toe).
BEND_PAD = 3


@dataclass(frozen=True)
class TurningPass:
    """A pass over bins ``stop``..``start`` (indices into the pass interval's bins), far end first."""

    covered: float  #: soil above the grading line it passes under [m^2 of the plane]
    length: float  #: radius from start to stop [m]
    alpha: FloatArray  #: cutting angle at each pass knot, far end first [rad]
    path: FloatArray  #: entry ramp and pass knots, far end first (K, 4)
    n_ramp: int  #: knots of the entry ramp
    radii: FloatArray  #: radius of each pass knot, far end first [m]


def angle_grid(config: PlannerConfig, lowest: float) -> FloatArray:
    """Cutting angles a turning pass may take [rad]: from ``lowest`` (the machine's least, with margin) to the
    largest grading angle, :data:`ANGLE_STEP` apart."""
    highest = max(config.grading_angles)
    count = int(np.floor((highest - lowest) / ANGLE_STEP + 1e-9)) + 1
    return lowest + ANGLE_STEP * np.arange(max(count, 1))


def turn_steps(line_travel: FloatArray, bins: NDArray[np.intp], pad: int = BEND_PAD) -> NDArray[np.intp]:
    """Per pass bin: how many :data:`ANGLE_STEP` the cutting angle may change by from the bin beyond it.

    None on a straight stretch; where the grading line turns (more than :data:`BEND_MIN` to a neighbour,
    widened by ``pad`` bins each side) one, plus as many as the line's own turn there: round a toe the
    direction of travel turns under a bucket that need not turn with it, so the cutting angle changes by the
    line's turn while the bucket itself rotates by at most a step."""
    unwrapped = np.unwrap(line_travel)
    turn = np.abs(np.diff(unwrapped))
    local = np.zeros(len(line_travel))
    local[:-1] = np.maximum(local[:-1], turn)
    local[1:] = np.maximum(local[1:], turn)
    bends = local > BEND_MIN
    if pad > 0:
        width = 2 * pad + 1
        bends = np.convolve(bends.astype(float), np.ones(width), mode="same") > 0.0
        local = np.max(np.lib.stride_tricks.sliding_window_view(np.pad(local, pad, mode="edge"), width), axis=1)
    steps = np.where(bends, 1 + np.ceil(local / ANGLE_STEP - 1e-9), 0)
    return steps.astype(np.intp)[bins]


def reachable_angles(ok: NDArray[np.bool_], start: int, angle: int | list[int],
                     steps: NDArray[np.intp] | None = None) -> tuple[NDArray[np.bool_], int]:
    """Per bin from ``start`` toward the cabin (index 0), the angles reachable from ``angle`` (one or several) at
    ``start``
    changing by at most ``steps[j]`` grid steps into bin ``j`` (one everywhere if not given), and the nearest
    bin reached.

    The sweep is the sequential recursion of a dynamic programme (each bin's set follows from the
    one before), a loop over at most a pass's bins with a few vector operations over the angles each.
    """
    reach = np.zeros_like(ok)
    reach[start, angle] = True
    stop = start
    for j in range(start - 1, -1, -1):
        prev = reach[j + 1]
        spread = prev.copy()
        for _ in range(1 if steps is None else int(steps[j])):
            grown = spread.copy()
            grown[1:] |= spread[:-1]
            grown[:-1] |= spread[1:]
            spread = grown
        row = ok[j] & spread
        if not row.any():
            break
        reach[j] = row
        stop = j
    return reach, stop


def schedule(reach: NDArray[np.bool_], start: int, stop: int, start_angle: int) -> NDArray[np.intp]:
    """Angle indices for bins ``stop``..``start``: back from the end, the same angle where it is reachable,
    else the nearest one that is (within the steps :func:`reachable_angles` allowed into the bin before, by
    its construction; so it changes only where it let it)."""
    angles = np.empty(start - stop + 1, dtype=np.intp)
    row = np.flatnonzero(reach[stop])
    g = int(row[np.argmin(np.abs(row - start_angle))])  # the end angle nearest the start's: the least turn
    angles[0] = g
    for i, j in enumerate(range(stop + 1, start + 1), start=1):
        if not reach[j, g]:
            row = np.flatnonzero(reach[j])
            g = int(row[np.argmin(np.abs(row - g))])
        angles[i] = g
    return angles


def turning_pass(arm: ArmModel, plane: ExcavationPlane, config: PlannerConfig, r: FloatArray, z: FloatArray,
                 travel: FloatArray, owed: FloatArray, first: int, swing: float, line_travel: FloatArray,
                 bins: NDArray[np.intp], lowest: float, to_beat: float = 0.0) -> TurningPass | None:
    """The turning pass over bins ``0..first`` of a pass interval (``r``, ``z``: the grading line; ``travel``:
    its direction; ``owed``: soil above it per bin) that covers the most soil, the longer one on a tie; None
    if no start can be entered or none covers more than ``to_beat`` [m^2] (what a constant-angle pass does).

    Cheap where it cannot help: a line without a bend gives nothing a constant angle does not, and a start
    is only entered (its ramps built) when the pass the angles allow from it could cover more."""
    m = first + 1
    steps = turn_steps(line_travel, bins[:m])
    if not steps.any() or float(owed[:m].sum() * plane.dr) <= to_beat:
        return None
    grid = angle_grid(config, lowest)
    count = len(grid)
    rr = np.repeat(r[:m], count)
    phi = arm.bucket_angle_for(np.repeat(travel[:m], count), np.tile(grid, m))
    q, ok = feasible(arm, plane, config, rr, np.repeat(z[:m], count), phi, swing)
    ok, q = ok.reshape(m, count), q.reshape(m, count, 4)
    # start angles: the grid angle nearest each configured grading angle, in the configured order
    preferred = list(dict.fromkeys(int(np.argmin(np.abs(grid - a))) for a in config.grading_angles))
    best: TurningPass | None = None
    total = float(owed[:m].sum() * plane.dr)
    for start in np.arange(m - 1, -1, -3)[:START_TRIES]:
        beat = to_beat if best is None else max(to_beat, best.covered)
        if float(owed[:start + 1].sum() * plane.dr) <= beat:
            break  # starts nearer the cabin have even less soil before them
        usable = [g for g in preferred if ok[start, g]]
        if not usable:
            continue
        reach, stop = reachable_angles(ok, int(start), usable, steps)  # from every usable angle at once: a bound
        stop = out_of_bend(line_travel, bins, np.arange(stop, start + 1))
        if stop >= start or float(owed[stop:start + 1].sum() * plane.dr) <= beat:
            continue
        for g0 in usable:
            alpha0 = float(grid[g0])
            ramps = ramp_angles(config, alpha0, lowest)
            entry = entry_ramp(arm, plane, config, float(r[start]), float(z[start]), alpha0, ramps, swing,
                               float(incline(travel[start])))
            if entry is None:
                continue
            reach, stop = reachable_angles(ok, int(start), g0, steps)
            stop = out_of_bend(line_travel, bins, np.arange(stop, start + 1))
            if stop >= start:
                continue
            angles = schedule(reach, int(start), stop, g0)
            knots = q[np.arange(stop, start + 1), angles]
            candidate = TurningPass(float(owed[stop:start + 1].sum() * plane.dr), float(r[start] - r[stop]),
                                    grid[angles][::-1], np.concatenate([entry, knots[::-1]]), len(entry),
                                    r[stop:start + 1][::-1])
            if best is None or (candidate.covered, candidate.length) > (best.covered + 1e-4, best.length + 0.3):
                best = candidate
            if best.covered >= total - 1e-4:
                return best
    return best


__all__ = ["ANGLE_STEP", "TurningPass", "angle_grid", "reachable_angles", "schedule", "turn_steps", "turning_pass"]
