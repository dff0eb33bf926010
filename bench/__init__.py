"""Benchmarks: each module here measures one component and returns its figures.

A benchmark module defines ``run(quick: bool = False) -> dict[str, float]``
returning ``{"<component>.<figure>": value}``; ``earthcut bench [NAME...]`` runs
them (``NAME`` is the module name; with none, every module but those marked
``ON_REQUEST``) and prints the figures, ``--json`` as one JSON object. Timings use :func:`timed`, which reports the median and 99th percentile of
repeated runs — machines here are small and noisy, so compare ratios measured in
one run rather than absolute numbers across runs.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import time
from collections.abc import Callable
from typing import Any

# Identical runs were 3-4x slower at random with threaded BLAS on 2 cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")


def available() -> list[str]:
    """Names of the benchmark modules in this package."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def by_default() -> list[str]:
    """The modules ``earthcut bench`` runs when none is named: all but those that set ``ON_REQUEST = True``
    (the mission sets, tens of minutes of simulation)."""
    return [name for name in available()
            if not getattr(importlib.import_module(f"{__name__}.{name}"), "ON_REQUEST", False)]


def run(name: str, quick: bool = False) -> dict[str, float]:
    """Run one benchmark module and return its figures."""
    if name not in available():
        raise KeyError(f"no benchmark {name!r}; available: {', '.join(available())}")
    module = importlib.import_module(f"{__name__}.{name}")
    return dict(module.run(quick=quick))


def timed(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> tuple[float, float, list[float]]:
    """Median and p99 wall time of ``fn()`` in milliseconds, and all samples."""
    import numpy as np

    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1e3)
    return float(np.median(samples)), float(np.percentile(samples, 99)), samples
