"""Shared fixtures: the default machine is loaded once per test session."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# the leaf-model cache (executive/leaf_model_cache.py) of this test process and the commands it starts: never the
# user's own, and fresh for each session (a worker's models are written by its first tree)
os.environ["EARTHCUT_CACHE_DIR"] = tempfile.mkdtemp(prefix="earthcut-test-cache-")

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


def _expected_wall_s(item: pytest.Item) -> float:
    """The wall time its module's slow runs take, as the module says (``pytest.mark.slow(wall_s=...)``), or 0."""
    marker = item.get_closest_marker("slow")
    return float(marker.kwargs.get("wall_s", 0.0)) if marker is not None else 0.0


def pytest_collection_modifyitems(config, items) -> None:
    """Modules with slow end-to-end tests first, the longest first (each module kept together, in its order).

    With the suite spread over pytest-xdist workers, the long runs then start at once and
    the short tests fill in around them, instead of one long run starting last and leaving
    the other workers idle at the end; longest first (by the ``wall_s`` a module's slow
    marker gives, measured on a 2-core VM) keeps the workers' loads even. Each such module
    runs on one worker (``--dist loadgroup``), since its expensive runs are module-scoped
    fixtures; ``--no-loadscope-reorder`` (pyproject's addopts) keeps this order, where xdist would
    otherwise hand out the groups by their number of tests.
    """
    slow_modules: dict[str, float] = {}
    for item in items:
        if item.get_closest_marker("slow"):
            name = item.module.__name__
            slow_modules[name] = max(slow_modules.get(name, 0.0), _expected_wall_s(item))
    # stable: the order within a module stays
    items.sort(key=lambda item: (item.module.__name__ not in slow_modules, -slow_modules.get(item.module.__name__, 0)))
    for item in items:  # a slow module's tests on one worker: its module-scoped run is made once, not per worker
        if item.module.__name__ in slow_modules and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
