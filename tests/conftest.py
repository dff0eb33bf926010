"""Shared fixtures: the default machine is loaded once per test session."""

from __future__ import annotations

import json
import os
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest

from earthcut.model import Machine, load_machine


@pytest.fixture(scope="session")
def machine() -> Machine:
    return load_machine()


QUICK_MISSION = Path(__file__).resolve().parents[1] / "missions" / "quick.yaml"


@pytest.fixture(scope="session")
def quick_mission_file() -> Path:
    """missions/quick.yaml itself (a resume checks that the file it was started from is unchanged)."""
    return QUICK_MISSION


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory, quick_mission_file) -> dict:
    """The quick mission run once per test session, seed 0, uninterrupted: its report, ``_out`` its folder.

    Several slow tests judge this one run (the end-to-end checks, the resume's reference), so
    the suite pays for it once — also when pytest-xdist spreads the tests over processes:
    the first worker to ask runs it under a file lock, the others read its report.
    """
    from filelock import FileLock

    from earthcut.executive.run import run_mission

    shared = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = shared.parent  # the session's folder, above each worker's own
    out = shared / "quick_run"
    with FileLock(str(shared / "quick_run.lock")):
        if not (out / "report.json").is_file():
            run_mission(quick_mission_file, out=out, seed=0, handle_signals=False, progress_display=False)
    report = json.loads((out / "report.json").read_text())
    report["_out"] = str(out)
    return report


def pytest_collection_modifyitems(config, items) -> None:
    """Modules with slow end-to-end tests first (each module kept together, in its order).

    With the suite spread over pytest-xdist workers, the long runs then start at once and
    the short tests fill in around them, instead of one long run starting last and leaving
    the other workers idle at the end. Each such module runs on one worker (``--dist
    loadgroup``), since its expensive runs are module-scoped fixtures.
    """
    slow_modules = {item.module.__name__ for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.module.__name__ not in slow_modules)  # stable: the order within stays
    for item in items:  # a slow module's tests on one worker: its module-scoped run is made once, not per worker
        if item.module.__name__ in slow_modules and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
