"""What the planner hands back: outcome codes, the digging profile and the five-phase cycle plan.

Every answer carries a numeric :class:`Outcome` and a sentence, so a behaviour can
branch on the code (move the base on ``TARGET_UNREACHABLE``, stop digging on
``NOTHING_TO_DIG``) and a report can quote the text.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from earthcut.model.trajectory import Trajectory

FloatArray = NDArray[np.float64]


class Outcome(enum.IntEnum):
    """Result codes of planning calls (stable: reports and behaviours branch on them)."""

    OK = 0
    NOTHING_TO_DIG = 1  #: the reachable part of the plane is within tolerance of the target
    TARGET_UNREACHABLE = 2  #: no part of the target in this plane can be reached from this base
    NO_FEASIBLE_PROFILE = 3  #: the digging-profile search found no path satisfying the constraints
    NO_COLLISION_FREE_PATH = 4  #: A* found no collision-free (and spill-free) path for a phase
    MAP_UNKNOWN = 5  #: too much of the worked part of the plane was never observed
    DUMP_UNREACHABLE = 6  #: no carry or dump pose over the dump site
    INVALID_START = 7  #: the start configuration is outside the strokes
    DUMP_AREA_FULL = 8  #: no place in the dump area takes the load within the pile's height and the area
    INVALID_INPUT = 9  #: an argument is malformed or not finite (base pose, swing, dump site, map shape)


class ProfileKind(str, enum.Enum):
    """The two digging profiles of the paper."""

    NORMAL = "normal_digging"
    TIP_GRADING = "tip_grading"


#: Phase names in order (paper section VI-A).
PHASES = ("approach", "cut", "lift", "convey", "dump")


@dataclass(frozen=True)
class Selection:
    """Which profile the current landscape calls for, and where to attack."""

    outcome: Outcome
    message: str
    kind: ProfileKind | None = None
    r_near: float = float("nan")  #: interval normal digging works [m from the swing axis]
    r_far: float = float("nan")
    grade_near: float = float("nan")  #: interval a tip-grading pass reaches [m]
    grade_far: float = float("nan")
    attack: tuple[float, float] | None = None  #: point of attack (r, z) for normal digging
    #: a point of attack per stretch above the threshold, farthest first (``attack`` is the first)
    attacks: tuple[tuple[float, float], ...] = ()
    soil_above_threshold: float = 0.0  #: volume [m^3] above the threshold line over the bucket width
    soil_above_target: float = 0.0  #: volume [m^3] above the target line over the bucket width


@dataclass(frozen=True)
class DiggingProfile:
    """Phase 2: the cut, as configurations at a fixed swing angle."""

    kind: ProfileKind
    q: FloatArray  #: (K, 4) path knots; swing constant
    tip: FloatArray  #: (K, 2) tip (r, z) in the excavation plane
    volume: float  #: expected removed volume [m^3] (swept area x bucket width)
    envelope: FloatArray  #: (n_bins,) lowest height of the cutting edge's trace per plane bin; UNTOUCHED elsewhere
    expansions: int  #: search nodes expanded
    in_band: bool  #: volume within the configured band of the aim
    aim: float  #: the volume the search aimed for [m^3]
    grading: slice = field(default_factory=lambda: slice(0, 0))  #: knots that follow the target (tip grading)
    cutting_angle: float = float("nan")  #: constant cutting angle of a tip-grading pass [rad]


@dataclass(frozen=True)
class PhasePath:
    """A collision-free path of one A* phase."""

    name: str
    q: FloatArray  #: (K, 4)
    expansions: int
    flow: float  #: total cylinder and swing-motor oil volume moved along the path [m^3]


@dataclass(frozen=True)
class DumpLanding:
    """Where a cycle's load is planned to land in the dump area, and the pile it expects there."""

    x: float  #: landing point [m, site frame]
    y: float
    release_z: float  #: the opened bucket's cutting edge, hanging straight down [m, site z]
    pile_height: float  #: predicted top of the pile there after the load, above the original ground [m]
    volume: float  #: the load it was chosen for [m^3 bank]


@dataclass(frozen=True)
class CyclePlan:
    """One dig cycle: five time-allocated phase trajectories, or an outcome saying why not."""

    outcome: Outcome
    message: str
    kind: ProfileKind | None = None
    selection: Selection | None = None
    profile: DiggingProfile | None = None
    phases: tuple[Trajectory, ...] = ()  #: approach, cut, lift, convey, dump (when ``ok``)
    paths: tuple[PhasePath, ...] = ()  #: the A* results of phases 1, 3, 4, 5
    expected_volume: float = 0.0
    timings_ms: dict[str, float] = field(default_factory=dict)
    plane: object | None = None  #: the :class:`ExcavationPlane` the cut was planned in
    landing: DumpLanding | None = None  #: where the load goes, when the dump site is an area

    @property
    def ok(self) -> bool:
        return self.outcome == Outcome.OK

    def phase(self, name: str) -> Trajectory:
        """A phase trajectory by name (``approach``, ``cut``, ``lift``, ``convey``, ``dump``)."""
        return self.phases[PHASES.index(name)]

    def trajectory(self) -> Trajectory:
        """All five phases as one trajectory (label of the first)."""
        if not self.phases:
            raise ValueError(f"no trajectory: {self.message}")
        whole = self.phases[0]
        for part in self.phases[1:]:
            whole = whole.then(part, label="dig cycle")
        return whole
