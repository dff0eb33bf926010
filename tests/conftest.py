"""Shared fixtures: the default machine is loaded once per test session."""

from __future__ import annotations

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
    """missions/quick.yaml itself (the calibration tests calibrate its machine)."""
    return QUICK_MISSION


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
