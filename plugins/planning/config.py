"""Settings of the DFS + A* excavation planner (the mission's ``planning:`` section).

Lengths in metres, angles in degrees in the file (radians once loaded), volumes as
fractions of the bucket's heaped capacity.
"""

from __future__ import annotations

from pydantic import ConfigDict, Field, model_validator

from earthcut.model.units import Degrees, degrees
from earthcut.plugins.base import PluginConfig


class PlannerConfig(PluginConfig):
    """Parameters of profile selection, the two digging profiles, A* and time allocation."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    # ------------------------------------------------------------------ excavation plane
    plane_step: float = Field(0.04, gt=0.005, le=0.2, description="bin width of the plane lines [m]")
    plane_length: float = Field(13.0, gt=2.0, description="farthest radius the lines are sampled to [m]")
    lateral_samples: int = Field(5, ge=1, le=21, description="samples across the bucket width per bin")
    r_min: float | None = Field(None, gt=0.0, description="nearest radius worked [m]; default: half the crawler "
                                                          "length plus 1 m")
    r_max: float | None = Field(None, gt=0.0, description="farthest radius worked [m]; default: the reach")
    reach_margin: float = Field(0.3, ge=0.0, description="kept off the workspace boundary [m]")
    max_unknown_fraction: float = Field(0.3, ge=0.0, le=1.0, description="share of the worked interval that may "
                                                                          "be unobserved before MAP_UNKNOWN")
    region_batter: degrees(ge=0, le=90) = Field(45.0, description="slope the target rises at toward the ground "
                                                                  "outside the cycle's region (a bucket cannot "
                                                                  "cut a vertical face at its edge); 0: none "
                                                                  "[deg]")
    unknown_margin: float = Field(0.3, ge=0.0, description="added to the nearest known height for unobserved "
                                                           "cells in collision checks [m]")

    # ------------------------------------------------------------------ profile selection
    grading_threshold: float = Field(0.25, gt=0.0, description="height of the tip-grading threshold line above "
                                                               "the target [m]")
    done_tolerance: float = Field(0.05, gt=0.0, description="excess over the target that counts as done [m]")
    hysteresis: float = Field(0.05, ge=0.0, description="after tip grading, normal digging again only if the "
                                                        "ground rises this far above the threshold [m]")
    min_normal_volume: float = Field(0.25, ge=0.0, le=1.0, description="soil above the threshold (fraction of "
                                                                        "capacity) a stretch of ground must hold "
                                                                        "to be dug normally; smaller ones are "
                                                                        "left to tip grading")
    sliver_volume: float = Field(0.1, ge=0.0, le=1.0, description="a normal-digging cut removing less than this "
                                                                  "(fraction of capacity) gives way to a tip-grading "
                                                                  "pass that removes more")

    # ------------------------------------------------------------------ normal digging (DFS)
    dfs_step: tuple[float, float, float] = Field((0.01, 0.02, 0.025), description="lattice step of boom, stick "
                                                                                    "and bucket cylinders [m]")
    fill_band: tuple[float, float] = Field((0.82, 1.12), description="accepted removed volume, fraction of "
                                                                     "the aim (the capacity when soil suffices)")
    low_soil_fraction: float = Field(0.5, gt=0.0, le=1.0, description="lower end of the band as a fraction of "
                                                                      "the aim when less than a bucketful remains")
    floor_margin: float = Field(0.05, ge=0.0, description="normal digging keeps the tip this far above the "
                                                          "target [m]")
    preferred_depth: float = Field(0.4, gt=0.0, description="cut depth the drag length is planned with [m]")
    max_depth: float = Field(1.0, gt=0.0, description="deepest cut below the current ground [m]")
    cutting_angle_nominal: degrees(gt=0, lt=90) = Field(40.0, description="preferred cutting angle [deg]")
    cutting_angle_margin: degrees(ge=0, lt=20) = Field(2.0, description="kept inside the machine's cutting-angle "
                                                                        "range [deg]")
    penetration_angles: tuple[Degrees, ...] = Field((35.0, 45.0, 25.0, 55.0, 15.0, 5.0, -5.0),
                                                  description="directions below horizontal tried for the first "
                                                              "move into the ground [deg]")
    arm_clearance: float = Field(0.10, ge=0.0, description="boom and stick kept above the ground while "
                                                           "cutting [m]")
    exit_clearance: float = Field(0.05, ge=0.0, description="bucket clearance above the cut ground that ends "
                                                            "the cut [m]")
    spill_margin: degrees(ge=0, lt=30) = Field(3.0, description="kept inside the spill angle while lifting and "
                                                                "conveying [deg]")
    end_hold_margin: degrees(ge=0, lt=30) = Field(10.0, description="inside the spill angle at the end of the cut, "
                                                                    "leaving the lift room to tilt [deg]")
    exit_tilt: degrees(gt=0, le=90) = Field(60.0, description="largest tilt of the bucket opening from straight "
                                                              "up while it leaves the ground during the cut "
                                                              "(the end of the cut holds within the spill angle)")
    dfs_budget: int = Field(45, ge=10, description="most nodes one DFS run expands")
    dfs_corrections: int = Field(1, ge=0, le=5, description="reruns per attack pose with the planned end of the "
                                                            "drag moved by the volume error of the last cut")
    dfs_attempts: int = Field(7, ge=1, le=10, description="attack poses tried before the best exit found is taken")
    dfs_total_budget: int = Field(400, ge=10, description="most nodes expanded over all runs of one profile")
    volume_weight: float = Field(1.0, ge=0.0, description="heuristic weight of the expected-volume error")
    power_weight: float = Field(0.15, ge=0.0, description="heuristic weight of the cylinder flow of a step")

    # ------------------------------------------------------------------ tip grading
    grading_angles: tuple[Degrees, ...] = Field((50.0, 40.0, 55.0, 30.0, 60.0, 20.0, 65.0, 15.0, 12.0),
                                              description="constant cutting angles tried, in order [deg]")
    grading_offset: float = Field(0.02, ge=0.0, le=0.1, description="tip height above the target while "
                                                                     "grading [m]")
    toe_rounding: float = Field(0.2, ge=0.0, le=1.0, description="half width over which the grading line rounds "
                                                                  "concave kinks of the target (a face's toe) [m]: "
                                                                  "the bucket's bottom plate follows a concave bend "
                                                                  "only if its radius is large enough; 0.2 m leaves "
                                                                  "up to 5 cm in the corner of a 45 deg toe")
    entry_angle: degrees(gt=0, lt=90) = Field(25.0, description="descent of the entry ramp below horizontal "
                                                                "[deg] (capped by the cutting angle)")

    # ------------------------------------------------------------------ A* (phases 1, 3, 4, 5)
    astar_step: tuple[Degrees, float, float, float] = Field((2.0, 0.04, 0.05, 0.05),
                                                          description="lattice step: swing [deg], boom, stick, "
                                                                      "bucket cylinders [m]")
    clearance: float = Field(0.15, ge=0.0, description="machine kept above the ground in phases 1, 3, 4, 5 [m]")
    funnel_rate: float = Field(0.05, gt=0.0, description="clearance regained per lattice step near an endpoint "
                                                         "that touches the ground [m]")
    time_weight: float = Field(0.2, ge=0.0, description="A* cost of a second at this fraction of the pump "
                                                        "flow, added to the oil volume moved")
    astar_budget: int = Field(4000, ge=10, description="most nodes one A* search expands")
    swing_pad: int = Field(8, ge=0, description="swing lattice steps searched beyond the start-goal range")
    lift_clearance: float = Field(0.5, ge=0.0, description="bucket clearance over the ground swept while "
                                                           "conveying [m]")
    dump_clearance: float = Field(0.8, ge=0.0, description="bucket clearance over the dump site [m] (a dump site "
                                                           "given as a point; an area has its own release height)")

    # ------------------------------------------------------------------ dump area (where each load lands)
    dump_repose: degrees(gt=5, lt=60) = Field(36.0, description="angle of repose of dumped soil, for the pile a load "
                                                                "makes (loam 36 deg) [deg]")
    dump_spacing: float = Field(0.25, gt=0.02, le=1.0, description="spacing of the landing points tried in the "
                                                                   "dump area [m]")
    dump_cell: float = Field(0.2, gt=0.02, le=0.5, description="grid the piles are modelled on [m]")
    dump_tries: int = Field(6, ge=1, description="best landing points tried for a carry and dump pose")
    dump_offsets: tuple[float, ...] = Field((0.0, -0.25, 0.25), description="radial offsets from a chosen landing "
                                                                           "point a carry pose may take [m]")
    shortcut: bool = Field(True, description="replace runs of lattice steps by straight segments where free")
    footprint_margin: float = Field(0.3, ge=0.0, le=2.0, description="around the crawler's footprint, where the "
                                                                     "collision field takes the ground as the "
                                                                     "machine stands on it (the mapper's ghost "
                                                                     "cells of the machine itself) [m]")

    # ------------------------------------------------------------------ time allocation
    pump_margin: float = Field(0.9, gt=0.0, le=1.0, description="share of the pump flow and of the hydraulic "
                                                                "power a reference segment may ask for")
    phase_pressure: tuple[float, float, float, float, float] = Field(
        (100.0, 250.0, 200.0, 160.0, 100.0), description="nominal supply pressure of phases 1-5 (approach, cut, "
                                                         "lift, convey, dump) for the power limit [bar]")
    swell: float = Field(1.25, ge=1.0, le=2.0, description="loose over bank volume of the soil (loam 1.25): a cut "
                                                         "of V bank m^3 fills V * swell of the bucket's capacity, "
                                                         "which decides where it pours out when dumped")
    acceleration_ramps: bool = Field(True, description="start and end every phase with a speed ramp the "
                                                       "actuators can follow (swing acceleration limit, valve lag)")

    @model_validator(mode="after")
    def _ordered(self) -> "PlannerConfig":
        if not 0.0 < self.fill_band[0] < 1.0 < self.fill_band[1]:
            raise ValueError("fill_band must be [low, high] with low < 1 < high")
        if any(s <= 0 for s in self.dfs_step) or any(s <= 0 for s in self.astar_step):
            raise ValueError("lattice steps must be positive")
        if any(not 0.0 < p <= 1000.0 for p in self.phase_pressure):
            raise ValueError("phase_pressure must be in (0, 1000] bar")
        return self
