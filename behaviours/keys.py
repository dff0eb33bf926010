"""Blackboard keys that the executive seeds and the leaves read and write.

One place for the names so that the tree builder, the runner and the leaves agree.
Keys are absolute (``/namespace/name``); a leaf's ports default to these and may be
remapped per leaf in a mission's ``tree:`` section.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

# Written by the executive before the first tick (from the mission file).
BASE_LOCATIONS = "/mission/base_locations"  #: list[BasePose], in visiting order
BASE_LOCATION = "/mission/base_location"  #: BasePose of the base location being worked (ForEach target)
ROI = "/mission/roi"  #: (N, 2) polygon of the region of interest, site frame [m]
TARGET = "/mission/target"  #: TerrainSpec of the target landscape
TOLERANCES = "/mission/tolerances"  #: the mission's tolerances (metres)
INSPECTION = "/mission/inspection"  #: the mission's inspection settings (radians) or None
DUMP_SITE = "/mission/dump_site"  #: the dump area (model.dump_area.DumpArea) the loads fill
WORK_SHARES = "/mission/work_shares"  #: list[WorkShare], one per base location, in visiting order
CALIBRATION = "/mission/calibration"  #: the mission's calibration section (file, allow_nominal)
ZONES = "/mission/zones"  #: the site's zones (model.zones.SiteZones): exclusion zones, overhead lines, buried services

# Written by leaves while the mission runs.
ELEVATION_MAP = "/map/elevation"  #: the mapping plugin's current landscape estimate
LAST_SCAN_TIME = "/map/last_scan_time"  #: machine time of the newest LiDAR scan per sensor
LIDAR_SCANS = "/sensors/lidar_scans"  #: the LiDAR scans that arrived this tick (UpdateLandscape drains the backend)
INSPECTION_RESULT = "/inspection/result"  #: the latest inspection's error statistics
MACHINE_ESTIMATE = "/machine/estimate"  #: MachineState filtered by the joint-state estimator
MACHINE_COMMAND = "/machine/command"  #: the velocities last commanded (4,), for the estimator
CYCLE_PLAN = "/cycle/plan"  #: the CyclePlan of the dig cycle under way
CALIBRATION_SOURCE = "/calibration/source"  #: where the sensor extrinsics came from ("nominal" or a file)
EXTRINSICS = "/calibration/extrinsics"  #: the sensor extrinsics (model.calibration.extrinsics.Extrinsics) poses use
FINAL_MAP_ERROR = "/report/final_map_error"  #: ErrorStats of the map over the ROI when the task ended
#: operator confirmations so far (the operator station's RESUMEs, written by the runner): AreaClear? resumes on one
OPERATOR_CONFIRMATIONS = "/operator/confirmations"

# What the executive writes before the first tick (earthcut.executive.mission.runtime.seed_blackboard): a
# leaf's input on one of these keys always has a writer.
SEEDED = (BASE_LOCATIONS, ROI, TARGET, TOLERANCES, INSPECTION, DUMP_SITE, WORK_SHARES, CALIBRATION, ZONES)


def _types() -> dict[str, Any]:
    """The data type of each key: a port's declared type where it names the key (others: object, any value)."""
    import numpy as np  # noqa: PLC0415

    from earthcut.model.calibration.extrinsics import Extrinsics  # noqa: PLC0415
    from earthcut.model.dump_area import DumpArea  # noqa: PLC0415
    from earthcut.model.frames import BasePose  # noqa: PLC0415
    from earthcut.model.messages import LidarScan, MachineState  # noqa: PLC0415
    from earthcut.model.work_share import WorkShare  # noqa: PLC0415
    from earthcut.model.zones import SiteZones  # noqa: PLC0415

    return {BASE_LOCATIONS: list[BasePose], BASE_LOCATION: BasePose, ROI: np.ndarray, DUMP_SITE: DumpArea,
            WORK_SHARES: list[WorkShare], LIDAR_SCANS: list[LidarScan], MACHINE_ESTIMATE: MachineState,
            MACHINE_COMMAND: np.ndarray, LAST_SCAN_TIME: dict, CALIBRATION_SOURCE: str, ZONES: SiteZones,
            EXTRINSICS: Extrinsics}


def __getattr__(name: str) -> Any:
    """``TYPES`` (the data type of each key), made when first read (PEP 562): its types come from the model's
    messages, extrinsics and zones, which a check of a tree that only names the keys does not need."""
    if name == "TYPES":
        types = globals()["TYPES"] = _types()
        return types
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if TYPE_CHECKING:
    TYPES: dict[str, Any]
