"""What a run needs from a loaded mission: the backend's site setup and the seeded blackboard."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from earthcut.backends.base import SiteSetup
from earthcut.behaviours import keys
from earthcut.model.grid import GridSpec
from earthcut.model.terrain import heights, rasterize
from earthcut.model.work_share import WorkShare, work_shares

from .loader import LoadedMission
from .polygon import grid_inside
from .schema import Calibration


def site_grid(mission: LoadedMission) -> GridSpec:
    """The grid of the mission's site (its area at its cell size): the backend's ground and the report's arrays."""
    site = mission.spec.site
    return GridSpec.covering(site.area.x, site.area.y, site.cell)


def site_setup(mission: LoadedMission) -> SiteSetup:
    """The ground the backend starts with, the start pose (first base location) and the dump point (the dump
    area's centre at its release height)."""
    grid = site_grid(mission)
    return SiteSetup(grid=grid, initial_heights=rasterize(mission.spec.site.ground, grid), start=mission.base_poses()[0],
                     dump_site=mission.dump_point())


def cut_volume(mission: LoadedMission, cell: float = 0.05) -> float:
    """Bank volume above the target inside the ROI [m^3] (what the dig cycles must remove)."""
    points = grid_inside(mission.roi_polygon(), cell)
    if not len(points):
        return 0.0
    spec = mission.spec
    cut = heights(spec.site.ground, points[:, 0], points[:, 1]) - heights(spec.target, points[:, 0], points[:, 1])
    return float(np.clip(cut, 0.0, None).sum() * cell * cell)


def mission_shares(mission: LoadedMission) -> list[WorkShare]:
    """Every base location's share of the ROI and its excavation planes (:mod:`earthcut.model.work_share`)."""
    return work_shares(mission.roi_polygon(), mission.base_poses(), float(mission.machine.spec.bucket.width))


def calibration_settings(mission: LoadedMission) -> Calibration:
    """The mission's calibration section with the file's path made absolute (relative to the mission file); where
    the mission names no file, the machine file's ``calibration`` (relative to the machine file), if any."""
    calibration = mission.spec.calibration
    if calibration.file is None:
        machine_file = mission.machine.calibration_path()
        return calibration if machine_file is None else calibration.model_copy(update={"file": str(machine_file)})
    path = Path(calibration.file)
    if not path.is_absolute():
        path = Path(mission.path).parent / path
    return calibration.model_copy(update={"file": str(path)})


def seed_blackboard(mission: LoadedMission) -> None:
    """Write the mission's data where the leaves' ports expect it (see :mod:`earthcut.behaviours.keys`)."""
    import py_trees  # noqa: PLC0415 - a run's: the module's volumes and shares are a check's too (validate)

    spec = mission.spec
    values = {
        keys.BASE_LOCATIONS: mission.base_poses(),
        keys.ROI: mission.roi_polygon(),
        keys.TARGET: spec.target,
        keys.TOLERANCES: spec.tolerances,
        keys.INSPECTION: spec.inspection,
        keys.DUMP_SITE: mission.dump_area(),
        keys.WORK_SHARES: mission_shares(mission),
        keys.CALIBRATION: calibration_settings(mission),
        keys.ZONES: mission.site_zones(),
    }
    for key, value in values.items():
        py_trees.blackboard.Blackboard.set(key, value)
