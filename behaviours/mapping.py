"""Leaves around the real-time landscape estimate (the mapping plugin).

``UpdateLandscape`` runs beside the whole task (the root Parallel) and keeps the map
current; the two conditions read it to choose the dig profile and to decide when a
base location is done. They ask the mapping plugin (``error_against``), so every
estimator answers them the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.plugins.mapping.results import ErrorStats

from . import keys
from .errors import TaskError
from .leaf import Leaf, LeafConfig, Port
from .plugin_gate import PluginFault
from .nothing_more import nothing_more_to_dig
from .sensor_poses import EXTRINSICS_PORT, posed_scans
from .state import current_share, measured_state

#: "no limit" on over-excavation when only the soil left above the target matters [m]
UNBOUNDED = 1e9


class UpdateLandscape(Leaf):
    """Feeds LiDAR scans and the arm's motion to the mapping plugin; publishes the elevation map.

    Lifecycle: every tick it drains the backend's new scans (and publishes them on
    ``scans`` for leaves that record them, such as ``Inspect``) and records the measured
    configuration; every ``1 / rate_hz`` seconds of machine time it runs one filter
    update over what arrived (with the configurations swept since the last update, for
    the bucket-sweep prediction) and writes the estimate to its ``elevation`` port.
    It never finishes by itself (RUNNING) — it lives beside the task. Scans are posed from the
    calibration's extrinsics (``extrinsics``, :mod:`.sensor_poses`; the backend's nominal poses re-composed from
    each scan's configuration), then scans and states from the relocalised crawler pose (the context's correction of odometry); from
    the start of a drive until the relocalisation after it (``context.localised`` false)
    nothing is fused — scans posed from drifting odometry would smear the map — but the
    scans are still published, for ``MoveBase`` to register.
    """

    summary = "LiDAR scans -> elevation map, every tick"
    #: runs all mission long; after a resume it goes on with the scans not yet fused and its schedule
    #: (``resume_state``; the map itself is in its plugin's state)
    restarts_on_resume = True
    #: what :meth:`resume_state` keeps: the scans and configurations since the last update, and when the next is due
    RESUMED = ("_scans", "_swept", "_scan_times", "_next_update", "_driving", "updates")
    requires = ("mapping",)
    OUTPUT_PORTS = {
        "elevation": Port(keys.ELEVATION_MAP, "current elevation estimate with variances"),
        "scan_times": Port(keys.LAST_SCAN_TIME, "newest scan time per LiDAR [s]"),
        "scans": Port(keys.LIDAR_SCANS, "the scans that arrived this tick (for leaves that record them)"),
    }
    INPUT_PORTS = {"extrinsics": EXTRINSICS_PORT}

    class Config(LeafConfig):
        rate_hz: float = Field(5.0, gt=0, le=50, description="filter updates per second of machine time [Hz]")

    def initialise(self) -> None:
        self._scans: list[Any] = []
        self._swept: list[np.ndarray] = []
        self._scan_times: dict[str, float] = {}
        self._next_update: float | None = None
        self._driving = False
        self.updates = 0
        self.feedback_message = "waiting for LiDAR scans"
        resumed = self.__dict__.pop("_resumed", None)
        if resumed is not None:
            for name, value in resumed.items():
                setattr(self, name, value)
            self.feedback_message = "going on from the checkpoint"

    def resume_state(self) -> dict:
        return {name: getattr(self, name) for name in self.RESUMED}

    def load_resume_state(self, state: dict) -> None:
        """Go on with a checkpoint's pending scans and schedule from the next :meth:`initialise`."""
        self._resumed = {name: state[name] for name in self.RESUMED if name in state}

    def update(self) -> Status:
        backend = self.context.require_backend()
        state = measured_state(self)
        self._driving |= state.moving_base
        self._swept.append(np.asarray(state.q, dtype=float))
        correction = self.context.base_correction
        arrived = [correction.scan(scan) for scan in posed_scans(self, backend.lidar_scans())]
        for scan in arrived:
            self._scans.append(scan)
            self._scan_times[scan.sensor] = max(scan.time, self._scan_times.get(scan.sensor, -np.inf))
        self.write("scan_times", dict(self._scan_times))
        self.write("scans", arrived)
        if self._next_update is None:
            self._next_update = state.time
        if not self.context.localised:  # a drive, or its relocalisation, under way: hold the map as it is
            self._scans, self._swept, self._driving = [], [self._swept[-1]], True
            self.feedback_message = "map held: the crawler is moving or relocalising"
            return Status.RUNNING
        if state.time + 1e-9 < self._next_update:
            return Status.RUNNING
        swept = None if self._driving else np.array(self._swept)
        try:
            stats = self.call_plugin("mapping", "update", self._scans, swept_q=swept, time=state.time,
                                     base=state.base)
            self.write("elevation", self.call_plugin("mapping", "estimate"))
        except PluginFault as fault:  # the map can no longer be trusted: the task beside it stops
            self.feedback_message = fault.feedback()
            return Status.FAILURE
        self.updates += 1
        self.feedback_message = (f"map at {state.time:.1f} s: {stats.fused} of {stats.points} points fused, "
                                 f"{stats.rejected_body} on the machine, {stats.cells_swept} cells swept")
        self._scans, self._swept, self._driving = [], [self._swept[-1]], state.moving_base
        self._next_update += 1.0 / self.config.rate_hz
        if self._next_update <= state.time:  # fell behind (a long tick): do not try to catch up
            self._next_update = state.time + 1.0 / self.config.rate_hz
        return Status.RUNNING


def _share_or_roi(leaf: Leaf) -> tuple[Any, str]:
    """The polygon a map check covers: this base location's share of the ROI, or the whole ROI."""
    share = current_share(leaf)
    if share is not None:
        return share.polygon, f"base location {share.index + 1}'s share"
    return leaf.read("roi"), "the ROI"


class _MapCondition(Leaf):
    """A check of the map against the target over this base location's share of the ROI (the whole ROI when
    the tree works no base locations), answered by the mapping plugin."""

    condition = True
    requires = ("mapping",)
    INPUT_PORTS = {
        "target": Port(keys.TARGET, "target landscape"),
        "roi": Port(keys.ROI, "region of interest polygon"),
        "shares": Port(keys.WORK_SHARES, "each base location's share of the ROI"),
        "base": Port(keys.BASE_LOCATION, "base location being worked"),
        "tolerances": Port(keys.TOLERANCES, "the mission's tolerances (defaults of the limits)"),
    }

    class Config(LeafConfig):
        min_coverage: float = Field(0.95, gt=0, le=1, description="share of the cells the map must have seen")
        min_fraction: float | None = Field(None, gt=0, le=1, description="share of seen cells that must be within; "
                                                                        "default: the mission's tolerances.fraction")

    def _limits(self) -> tuple[float, float]:
        raise NotImplementedError

    def _mission_tolerances(self) -> Any:
        try:
            return self.read("tolerances")
        except KeyError:
            return None

    def _parameter_or_mission(self, value: float | None, field: str) -> float:
        """A leaf parameter, or where the tree leaves it out the mission's ``tolerances.<field>``."""
        if value is not None:
            return float(value)
        tolerances = self._mission_tolerances()
        if tolerances is None:
            raise LookupError(f"no {field}: neither a parameter nor the mission's tolerances")
        return float(getattr(tolerances, field))

    def _min_fraction(self) -> float:
        if self.config.min_fraction is not None:
            return self.config.min_fraction
        tolerances = self._mission_tolerances()
        return float(getattr(tolerances, "fraction", 1.0)) if tolerances is not None else 1.0

    def update(self) -> Status:
        try:
            below, above = self._limits()
        except LookupError as exc:
            self.feedback_message = str(exc)
            return Status.FAILURE
        polygon, what = _share_or_roi(self)
        if len(polygon) < 3:
            self.feedback_message = f"{what} is empty: nothing to do"
            return Status.SUCCESS
        try:
            stats = self.call_plugin("mapping", "error_against", self.read("target"), polygon, (below, above))
        except PluginFault as fault:
            self.feedback_message = fault.feedback()
            return Status.FAILURE
        fraction = self._min_fraction()
        met = stats.met(self.config.min_coverage, fraction)
        if stats.cells == 0:
            self.feedback_message = f"the map has not seen {what} yet"
        else:
            self.feedback_message = (f"{stats.fraction_within:.0%} of {what} within (need {fraction:.0%}), "
                                     f"{stats.max_above * 100:.0f} cm left at most, {stats.max_below * 100:.0f} cm "
                                     f"over-cut at most, {stats.coverage:.0%} seen")
        met = self._judge(stats, met, what)
        return Status.SUCCESS if met else Status.FAILURE

    def _judge(self, stats: ErrorStats, met: bool, what: str) -> bool:
        """The verdict given the cells' criterion (``met``); subclasses add criteria and say so in the feedback."""
        return met


class WithinTolerance(_MapCondition):
    """SUCCESS when the map says |estimate - target| < tolerance over ``min_fraction`` of the share's cells
    and, where a mean or a 95th-percentile tolerance is set, the mean (the percentile) of |error| over the
    share is within it.

    Not every cell: the map's own error on untouched ground (ranging noise, the swing
    encoder, occlusion) puts a few cells past any tight tolerance (docs/missions.md,
    ``tolerances.fraction``). The mean criterion (``tolerances.final_mean``) asks for a finish
    the per-cell bound alone does not: a share whose every cell stands 5 cm high is within 10 cm;
    the percentile criterion (``tolerances.final_p95``) one the mean does not: a strip along a toe
    left 8 cm high is within 10 cm and barely moves the mean. Both are dropped once the planner
    says it can do no more here (:mod:`.nothing_more`): another cycle would not lower them, and
    the cells' criterion still decides — unless cuts from
    here stalled on hard ground (``HARD_GROUND``, the target already raised over each spot):
    then what the planner cannot take is left, and the check succeeds saying so, for the
    report's ``hard_ground`` to account for.
    """

    summary = "map within final tolerance of the target over the share"

    class Config(_MapCondition.Config):
        tolerance: float | None = Field(None, gt=0, description="largest allowed |error| [m]; default: the "
                                                                "mission's tolerances.final")
        mean_tolerance: float | None = Field(None, gt=0, description="largest allowed mean |error| over the share "
                                                                     "[m]; default: the mission's "
                                                                     "tolerances.final_mean (none: no mean "
                                                                     "criterion)")
        p95_tolerance: float | None = Field(None, gt=0, description="largest allowed 95th percentile of |error| "
                                                                    "over the share [m]; default: the mission's "
                                                                    "tolerances.final_p95 (none: no percentile "
                                                                    "criterion)")

    def _limits(self) -> tuple[float, float]:
        tolerance = self._parameter_or_mission(self.config.tolerance, "final")
        return tolerance, tolerance

    def _soft_limit(self, parameter: float | None, field: str) -> float | None:
        """A finish criterion: the leaf's parameter, else the mission's ``tolerances.<field>``, else none."""
        if parameter is not None:
            return float(parameter)
        value = getattr(self._mission_tolerances(), field, None)
        return None if value is None else float(value)

    def _base_index(self) -> int:
        """The base location being worked (its share's, else the mission log's)."""
        share = current_share(self)
        return share.index if share is not None else self.context.log.base_index

    def _hard_ground_here(self) -> int:
        """How many hard spots (:mod:`.hard_ground`) cuts from this base location found."""
        index = self._base_index()
        return sum(spot.base_index == index for spot in self.context.log.hard_spots)

    def _nothing_more(self) -> str | None:
        return nothing_more_to_dig(self.context.log.cycles, self._base_index())

    def _judge(self, stats: ErrorStats, met: bool, what: str) -> bool:
        if not met:
            why = self._nothing_more()
            if why is None:
                return False
            self.feedback_message += f"; {why}"  # what stays out of tolerance, the planner cannot take: say so
            hard = self._hard_ground_here()
            if hard:  # the rest stands on ground the bucket cannot cut: digging on would only repeat the stalls
                self.feedback_message += f"; the bucket stalled on hard ground here {hard}x: the rest is left"
                return True
            self.feedback_message = f"{TaskError.TARGET_UNREACHABLE.tag()} {self.feedback_message}"
            return False
        unmet = []
        mean_limit = self._soft_limit(self.config.mean_tolerance, "final_mean")
        if mean_limit is not None and not stats.mean_abs <= mean_limit:
            unmet.append(f"mean |error| {stats.mean_abs * 100:.1f} cm (need {mean_limit * 100:.1f} cm)")
        p95_limit = self._soft_limit(self.config.p95_tolerance, "final_p95")
        if p95_limit is not None and not stats.p95_abs <= p95_limit:
            unmet.append(f"95 % of |error| within {stats.p95_abs * 100:.1f} cm (need {p95_limit * 100:.1f} cm)")
        if not unmet:
            return True
        finish = ", ".join(unmet)
        why = self._nothing_more()
        if why is None:
            self.feedback_message += f"; {finish}"
            return False
        self.feedback_message += f"; {finish} stands: {why}"
        return True


class WithinTipGradingThreshold(_MapCondition):
    """SUCCESS when the soil left above the target is within the tip-grading threshold over the share.

    Over-excavation does not count against it: tip grading only ever removes soil.
    """

    summary = "close enough to the target for tip grading"

    class Config(_MapCondition.Config):
        threshold: float | None = Field(None, gt=0, description="largest soil height left above the target for tip "
                                                                "grading [m]; default: the mission's "
                                                                "tolerances.tip_grading_threshold")

    def _limits(self) -> tuple[float, float]:
        return UNBOUNDED, self._parameter_or_mission(self.config.threshold, "tip_grading_threshold")
