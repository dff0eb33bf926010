"""People and vehicles that walk or drive onto the simulated site: boxes that move on a schedule in machine time.

A mission's sim backend puts them on the site (``backend: {kind: sim, obstacles: [...]}``, docs/sim.md)::

    obstacles:
      - {kind: person, start_s: 20, path: [[18, 6], [9, 3, 15], [18, 6]], speed_mps: 1.4, leave_s: 60}

Each is a box (``size``, default a person's 0.6 x 0.6 x 1.8 m or a van's 5 x 2 x 2 m) standing on the
true ground. It appears at the first point of ``path`` at ``start_s`` of machine time and goes from
point to point at ``speed_mps``; a third number on a point is a wait there [s]. After the last point
it stays, until ``leave_s`` (absent: for good), when it is taken off the site. Its long side points
the way it goes.

Both LiDARs cast their rays against these boxes beside the machine's own (``SimBackend._scan``);
their true boxes go to ``ground_truth().obstacles`` only: no plugin or leaf sees where they are.
Nothing here is random: an obstacle is where its schedule says, whatever the seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from earthcut.model.bodies import BoxSet

FloatArray = NDArray[np.float64]

#: box of each kind when ``size`` is not given: length (the way it goes), width, height [m]
DEFAULT_SIZES = {"person": (0.6, 0.6, 1.8), "vehicle": (5.0, 2.0, 2.0)}

Point = Annotated[list[float], Field(min_length=2, max_length=3,
                                     description="[x, y] in the site frame [m], or [x, y, wait_s]")]


class ObstacleSpec(BaseModel):
    """One person or vehicle on the site (the sim backend's ``obstacles:``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["person", "vehicle"]
    name: str | None = Field(None, description="shown in the truth (default: kind and number)")
    size: tuple[Annotated[float, Field(gt=0, le=30)], Annotated[float, Field(gt=0, le=30)],
                Annotated[float, Field(gt=0, le=10)]] | None = Field(
        None, description="length (along its way), width, height [m]; default by kind")
    start_s: Annotated[float, Field(ge=0)] = Field(description="machine time it appears at the first point [s]")
    path: list[Point] = Field(min_length=1, description="points it goes through, a wait [s] as a third number")
    speed_mps: Annotated[float, Field(gt=0, le=30)] = Field(1.4, description="walking or driving speed [m/s]")
    leave_s: Annotated[float, Field(gt=0)] | None = Field(None, description="taken off the site at this time [s]")

    @model_validator(mode="after")
    def _times(self) -> "ObstacleSpec":
        if self.leave_s is not None and self.leave_s <= self.start_s:
            raise ValueError(f"leave_s ({self.leave_s:g}) must be after start_s ({self.start_s:g})")
        for i, point in enumerate(self.path):
            if len(point) == 3 and point[2] < 0:
                raise ValueError(f"path[{i}]: a wait must not be negative ({point[2]:g} s)")
        return self

    def dimensions(self) -> tuple[float, float, float]:
        return tuple(self.size) if self.size is not None else DEFAULT_SIZES[self.kind]


@dataclass(frozen=True)
class Schedule:
    """Where an obstacle is over time: knot times (K,) and plan positions (K, 2), its heading per knot."""

    times: FloatArray
    xy: FloatArray
    yaw: FloatArray
    start: float
    leave: float

    @staticmethod
    def of(spec: ObstacleSpec) -> "Schedule":
        times, points, yaws = [], [], []
        t = spec.start_s
        previous = None
        heading = 0.0
        for point in spec.path:
            xy = np.array(point[:2], dtype=float)
            if previous is not None:
                step = xy - previous
                length = float(np.hypot(*step))
                if length > 0:
                    heading = math.atan2(step[1], step[0])
                t += length / spec.speed_mps
            times.append(t)
            points.append(xy)
            yaws.append(heading)
            if len(point) == 3 and point[2] > 0:
                t += point[2]
                times.append(t)
                points.append(xy)
                yaws.append(heading)
            previous = xy
        if len(spec.path) > 1 and spec.path[0][:2] != spec.path[1][:2]:
            yaws[0] = yaws[1] if len(yaws) > 1 else yaws[0]
        return Schedule(np.array(times), np.array(points), np.array(yaws), spec.start_s,
                        math.inf if spec.leave_s is None else spec.leave_s)

    def at(self, t: float) -> tuple[FloatArray, float] | None:
        """Plan position (2,) and heading at machine time ``t``, or None while not on the site."""
        if t < self.start - 1e-9 or t >= self.leave - 1e-9:
            return None
        x = float(np.interp(t, self.times, self.xy[:, 0]))
        y = float(np.interp(t, self.times, self.xy[:, 1]))
        k = int(np.clip(np.searchsorted(self.times, t, side="right"), 1, len(self.times) - 1)) \
            if len(self.times) > 1 else 0
        return np.array([x, y]), float(self.yaw[k])


class SiteObstacles:
    """The obstacles of a sim config, placed at a machine time on a ground (a callable ``height(x, y)``)."""

    def __init__(self, specs: list[ObstacleSpec] | tuple[ObstacleSpec, ...] = ()):
        self.specs = tuple(specs)
        self.schedules = tuple(Schedule.of(s) for s in self.specs)
        counts: dict[str, int] = {}
        names = []
        for spec in self.specs:
            counts[spec.kind] = counts.get(spec.kind, 0) + 1
            names.append(spec.name or f"{spec.kind} {counts[spec.kind]}")
        self.names = tuple(names)

    def __bool__(self) -> bool:
        return bool(self.specs)

    def boxes(self, t: float, height) -> BoxSet | None:
        """The boxes of the obstacles on the site at ``t`` (site frame, standing on ``height(x, y)``), or None."""
        names, centres, rotations, halves = [], [], [], []
        for name, spec, schedule in zip(self.names, self.specs, self.schedules):
            placed = schedule.at(t)
            if placed is None:
                continue
            xy, yaw = placed
            length, width, tall = spec.dimensions()
            ground = float(height(float(xy[0]), float(xy[1])))
            c, s = math.cos(yaw), math.sin(yaw)
            names.append(name)
            centres.append([xy[0], xy[1], ground + 0.5 * tall])
            rotations.append([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            halves.append([0.5 * length, 0.5 * width, 0.5 * tall])
        if not names:
            return None
        return BoxSet(tuple(names), np.array(centres), np.array(rotations), np.array(halves))

    def with_machine(self, machine: BoxSet, t: float, height) -> BoxSet:
        """The machine's boxes with the obstacles' after them (the LiDARs' ray cast; the machine's indices kept)."""
        if not self.specs:
            return machine
        others = self.boxes(t, height)
        if others is None:
            return machine
        return BoxSet(machine.names + others.names, np.concatenate([machine.centres, others.centres]),
                      np.concatenate([machine.rotations, others.rotations]),
                      np.concatenate([machine.half_extents, others.half_extents]))

    def truth(self, t: float, height) -> tuple[dict, ...]:
        """Per obstacle on the site at ``t``: name, kind, centre, rotation, half extents (for evaluation only)."""
        boxes = self.boxes(t, height)
        if boxes is None:
            return ()
        kinds = {n: s.kind for n, s in zip(self.names, self.specs)}
        return tuple({"name": n, "kind": kinds[n], "centre": boxes.centres[i].copy(),
                      "rotation": boxes.rotations[i].copy(), "half_extents": boxes.half_extents[i].copy()}
                     for i, n in enumerate(boxes.names))


def truth_boxes(truth: tuple[dict, ...]) -> BoxSet | None:
    """``ground_truth().obstacles`` as one :class:`BoxSet` (None when none is on the site)."""
    if not truth:
        return None
    return BoxSet(tuple(o["name"] for o in truth), np.array([o["centre"] for o in truth]),
                  np.array([o["rotation"] for o in truth]), np.array([o["half_extents"] for o in truth]))


__all__ = ["DEFAULT_SIZES", "ObstacleSpec", "Schedule", "SiteObstacles", "truth_boxes"]
