"""The line a tip-grading pass pulls the cutting edge along, and its direction of travel.

A pass keeps one cutting angle to the tip's travel, so the bucket has to turn with the
line. At a sharp kink of the target (the crest of a bank face, a face's toe) the bin-wise
direction jumps by the whole kink between neighbouring knots, and the MPC's linear
interpolation between them would sweep the cutting angle far off the planned one (more
than 10 deg at the crest of a 45 deg face). The line is therefore the target raised by
the grading offset with its kinks rounded: the moving average of the target over
``half_width`` = four grading offsets each side. At a convex kink of slope change ``ds``
the average sits ``ds * half_width / 4`` below the corner, so the rounded line stays on or
above the target at a 45 deg crest (``ds = 1``); it is clipped to the target at steeper
ones. A concave kink is rounded over half that width, so it is left at most
``ds * half_width / 8`` of soil on top of the offset (1 cm at the toe of a 45 deg face) —
unless a wider ``toe`` rounding is asked for: a bucket whose bottom plate (length ``L``)
trails the edge at cutting angle ``a`` follows a concave bend only if the bend's radius is
at least about ``L cos^2 a / (2 sin a)`` (else the heel cuts into the face behind the toe:
0.4 m at 30 deg for a 0.55 m plate), and a pass coming down a face could not go on round
its toe onto the floor. Rounding over ``toe`` each side gives a radius of about
``2 toe / ds`` and leaves ``ds * toe / 4`` in the corner (5 cm at a 45 deg toe with 0.2 m,
7 cm at 55 deg).
Smooth targets are unchanged.

The average is evaluated continuously (the target interpolated between bin centres), so
its slope changes smoothly through a kink and knots placed closer than a bin there
(:func:`bend_radii`) turn the bucket a little at a time.

For a stack of planes (:mod:`.excavation_plane`) the line is worked out at chosen bins of
all of them at once, each bin as its plane alone would have it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .excavation_plane import ExcavationPlane

FloatArray = NDArray[np.float64]

#: Sub-samples per bin of the moving average.
_SAMPLES_PER_BIN = 4


def half_width(offset: float, plane: ExcavationPlane) -> float:
    """Half width of the rounding window [m]: four grading offsets, at least one bin."""
    return max(4.0 * offset, plane.dr)


def _samples(plane: ExcavationPlane, widest: ArrayLike) -> NDArray[np.intp]:
    """Sub-samples each side of a window whose half width is at most ``widest`` [m] (one count per plane of a stack).

    A width that is not finite has no count: ``ValueError`` (a guard: :func:`_widest` passes only finite ones, and
    the default window is one finite width).
    """
    count = np.ceil(np.asarray(widest, dtype=float) / plane.dr * _SAMPLES_PER_BIN)
    if not np.isfinite(count).all():
        raise ValueError("no grading window where the target line is not finite (NaN or infinite) in the plane")
    return np.maximum(count, 1.0).astype(np.intp)


def _widest(plane: ExcavationPlane, h: FloatArray) -> FloatArray:
    """The widest of the finite half widths ``h`` (radii of a plane; per plane of a stack, ``h`` with the planes
    leading); 0 (one sub-sample) for a plane with none.

    Where the target is undefined (NaN: off a LandXML surface) so is the toe window, and its line is NaN there
    whatever the count; counting only the defined part keeps the rest of the plane gradeable (counted over all of
    it, a target that ends 2 m past the ROI made the finishability check raise)."""
    finite = np.where(np.isfinite(h), h, -np.inf)
    widest = np.max(finite, axis=tuple(range(1, np.ndim(h)))) if plane.stacked else np.max(finite)
    return np.where(np.isfinite(widest), widest, 0.0)


def _mean(plane: ExcavationPlane, r: FloatArray, h: float | FloatArray,
          n: ArrayLike | None = None) -> FloatArray:
    """Moving average of the target over ``[r - h, r + h]`` (the target interpolated between bins; ``h`` one
    width or one per radius), ``n`` sub-samples each side: by default enough for the widest ``h``; for a stack one
    count per plane (planes of each count averaged together: a loop over the distinct counts, one or two)."""
    n = _samples(plane, np.max(h)) if n is None else np.asarray(n)
    if n.ndim and n.size and (n != n.flat[0]).any():
        r, h = np.broadcast_arrays(r, np.asarray(h, dtype=float))
        out = np.empty(r.shape)
        for count in np.unique(n):
            rows = np.flatnonzero(n == count)
            out[rows] = _mean(plane.take(rows), r[rows], h[rows], count)
        return out
    u = np.linspace(-1.0, 1.0, 2 * int(n.flat[0] if n.size else 1) + 1) * np.asarray(h, dtype=float)[..., None]
    return plane.at(plane.target, r[..., None] + u).mean(axis=-1)


#: The most a concave kink's rounding may leave in its corner [m] (above the grading offset).
TOE_SAG = 0.05


def toe_width(plane: ExcavationPlane, r: FloatArray, toe: float) -> FloatArray:
    """Half width of the toe rounding at radii ``r``: ``toe``, narrowed where the target's slope rises by more
    than one (a face steeper than 45 deg) so that the corner keeps at most :data:`TOE_SAG`.

    Rounding a concave kink whose slope (rise over run) increases by ``dt`` over ``toe`` each side
    leaves ``dt * toe / 4`` in the corner: 5 cm at a 45 deg toe with 0.2 m, 8.7 cm at 60 deg. Narrower
    there, the line bends tighter than a bucket at one cutting angle can follow; a pass that turns its
    angle round the toe can (:mod:`.turning_pass`), and each of its poses is checked against the face.
    """
    r = np.asarray(r, dtype=float)
    eps = 0.02
    def slope(at: FloatArray) -> FloatArray:
        return (plane.at(plane.target, at + eps) - plane.at(plane.target, at - eps)) / (2 * eps)
    rise = np.clip(slope(r + toe) - slope(r - toe), 0.0, None)  # concave: the slope rises away from the machine
    return np.minimum(toe, 4.0 * TOE_SAG / np.maximum(rise, 1e-9))


def _holding(plane: ExcavationPlane, bins: NDArray[np.intp]) -> tuple[ExcavationPlane, NDArray[np.intp]]:
    """The planes of a stack that hold some of the (flat) ``bins``, and the bins numbered in them; a plane as it is.

    The others are left out of the work, and out of the toe window's sample count (a plane off the target's
    surface, all NaN, holds no bin that is worked)."""
    if not plane.stacked:
        return plane, bins
    n = len(plane.r)
    planes, rows = np.unique(bins // n, return_inverse=True)
    return plane.take(planes), rows * n + bins % n


def _selected(plane: ExcavationPlane, r: FloatArray, bins: NDArray[np.intp] | None
              ) -> tuple[ExcavationPlane, FloatArray, tuple[NDArray[np.intp], ...] | None]:
    """The planes and radii of the (flat) ``bins`` of the lines — for a stack one plane per bin — and their index
    into the lines; the plane and all of ``r`` when ``bins`` is None."""
    if bins is None:
        return plane, r, None
    index = np.unravel_index(bins, np.shape(plane.target))
    return (plane.take(index[0]) if plane.stacked else plane), np.broadcast_to(r, np.shape(plane.target))[index], index


def _heights(plane: ExcavationPlane, offset: float, r: FloatArray, toe: float = 0.0,
             bins: NDArray[np.intp] | None = None) -> FloatArray:
    """The rounded target plus ``offset`` at radii ``r``, never below the target.

    Of the averages over the full and over half the window, the lower: at a convex kink
    (a crest) that is the wide one, at a concave kink (a toe) the narrow one, which fills
    the corner half as much. With ``toe`` > 0, concave kinks are rounded over that half
    width instead (the higher of the two averages there; at a crest the wider average is
    the lower one and changes nothing). ``bins``: only at these (flat) bins of the lines, ``r``
    being their radii, as over all of them (the toe window's sample count is the one over the plane).
    """
    h = half_width(offset, plane)
    sel, at, index = _selected(plane, r, bins)
    mean = np.minimum(_mean(sel, at, h), _mean(sel, at, 0.5 * h))
    if toe > 0.5 * h:
        width = np.maximum(toe_width(plane, r, toe), 0.5 * h)
        n = _samples(plane, _widest(plane, width))
        if index is not None:
            width, n = width[index], (n[index[0]] if plane.stacked else n)
        mean = np.maximum(mean, _mean(sel, at, width, n))
    return np.maximum(mean + offset, sel.at(sel.target, at))


def grading_line(plane: ExcavationPlane, offset: float, r: ArrayLike | None = None,
                 toe: float = 0.0, bins: ArrayLike | None = None) -> tuple[FloatArray, FloatArray]:
    """Heights of the grading line and the travel direction toward the cabin along it.

    At radii ``r`` (default: the bin centres; for a stack of planes, radii with the planes, or
    one row for all, as their leading axis); ``toe``: half width [m] concave kinks are
    rounded over (see :func:`toe_rounding`; 0: the grading offsets' half window). Returns ``(z, travel)``: ``z`` the rounded
    target plus ``offset``, never below the target; ``travel`` the absolute angle [rad]
    of motion toward the cabin along the line (from the line itself, a central
    difference a few millimetres wide, so that it is the direction the tip really moves).
    ``bins`` (instead of ``r``): only at these bins (flat indices into ``(planes, bins)`` for a
    stack), the same values as the whole line has there, for a caller that needs a few bins of many planes.
    """
    if bins is not None:
        if r is not None:
            raise ValueError("grading_line: bins are bins of the plane's own radii; give r or bins, not both")
        plane, bins = _holding(plane, np.asarray(bins, dtype=np.intp))
    r = (plane.r[None, :] if plane.stacked else plane.r) if r is None else np.asarray(r, dtype=float)
    eps = plane.dr / (2 * _SAMPLES_PER_BIN)
    z = _heights(plane, offset, r, toe, bins)
    slope = (_heights(plane, offset, r + eps, toe, bins) - _heights(plane, offset, r - eps, toe, bins)) / (2.0 * eps)
    return z, np.arctan2(-slope, -np.ones_like(slope))


def bend_radii(plane: ExcavationPlane, offset: float, r: FloatArray, max_turn: float,
               min_spacing: float = 0.0, toe: float = 0.0) -> FloatArray:
    """Radii ``r`` (ordered along the pass) with extra points where the line turns more than ``max_turn``.

    Between neighbouring radii whose travel directions differ by more than ``max_turn``
    [rad], evenly spaced points are inserted so that no step turns more than that, but none
    closer than ``min_spacing`` [m].
    """
    _, travel = grading_line(plane, offset, r, toe)
    turn = np.abs(np.diff(np.unwrap(travel)))
    a, b = r[:-1], r[1:]
    k = np.ceil(turn / max_turn).astype(np.intp) if max_turn > 0 else np.ones(len(turn), dtype=np.intp)
    if min_spacing > 0:
        k = np.minimum(k, np.maximum((np.abs(b - a) / min_spacing).astype(np.intp), 1))
    k = np.maximum(k, 1)
    # per segment the points a + (b - a) j / k, j = 1..k (the segment's end itself where k = 1)
    seg = np.repeat(np.arange(len(k)), k)
    j = np.arange(len(seg)) - np.repeat(np.cumsum(k) - k, k) + 1
    points = a[seg] + (b[seg] - a[seg]) * j / k[seg]
    points = np.where(k[seg] > 1, points, b[seg])
    return np.concatenate([r[:1], points])


def incline(travel: ArrayLike) -> FloatArray:
    """Inclination of the line [rad] (rising away from the machine positive) from its travel direction."""
    return (np.asarray(travel, dtype=float) + 2.0 * np.pi) % (2.0 * np.pi) - np.pi


def ramp_start(r: ArrayLike, z: ArrayLike, slope_angle: ArrayLike, height: float,
               beta: float) -> tuple[FloatArray, FloatArray]:
    """Where an entry ramp onto the line at ``(r, z)`` starts when the ground is ``height`` above the line.

    The ramp descends toward the cabin at ``beta`` to the line (inclined at ``slope_angle``),
    so ``beta + slope_angle`` below horizontal; it leaves a layer of that (vertical) thickness
    after ``height cos(slope_angle) / sin(beta)`` along it.
    """
    descent = np.asarray(slope_angle, dtype=float) + beta
    u = height * np.cos(slope_angle) / np.sin(beta)
    return np.asarray(r, dtype=float) + u * np.cos(descent), np.asarray(z, dtype=float) + u * np.sin(descent)

