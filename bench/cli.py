"""The command line's start-up: ``earthcut validate``, ``tree`` and ``--version`` as a user starts them.

Each command is a fresh interpreter, timed from outside (``subprocess``), beside three references
started in the same rounds: ``python -c pass``, ``python -c "import numpy, pydantic, yaml,
py_trees"`` (the libraries of a tree: ``tree`` builds one) and ``python -c "import numpy,
pydantic, yaml"`` (those of a check: ``validate`` imports no py_trees). Rounds interleave the
commands, so the ratios (``cli.validate_over_libraries``, ``cli.validate_over_check_libraries``)
hold on a host whose speed drifts; the absolute figures differ twice over between hosts.

Children run without ``PYTHONDONTWRITEBYTECODE``: the warm-up round writes the bytecode
cache as a user's first command does, and the leaf models' cache
(:mod:`earthcut.executive.leaf_model_cache`) likewise; the timed rounds read both.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

QUICK = Path(__file__).resolve().parents[1] / "missions" / "quick.yaml"
_MAIN = "import sys; from earthcut.executive.cli import main; sys.exit(main())"

#: figure name -> the interpreter's arguments
COMMANDS: dict[str, list[str]] = {
    "python": ["-c", "pass"],
    "libraries": ["-c", "import numpy, pydantic, yaml, py_trees"],
    "check_libraries": ["-c", "import numpy, pydantic, yaml"],
    "version": ["-c", _MAIN, "--version"],
    "validate": ["-c", _MAIN, "validate", str(QUICK)],
    "tree": ["-c", _MAIN, "tree", str(QUICK), "--format", "ascii"],
}


def _wall_ms(arguments: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, *arguments], env=env, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return (time.perf_counter() - start) * 1e3


def run(quick: bool = False) -> dict[str, float]:
    return measure(4 if quick else 15)


def measure(rounds: int) -> dict[str, float]:
    """Median and p99 wall time of each command over ``rounds`` interleaved rounds, and the ratios to the libraries."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    samples: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for round_ in range(rounds + 1):  # round 0: the warm-up (bytecode written, files in the page cache)
        for name, arguments in COMMANDS.items():
            wall = _wall_ms(arguments, env)
            if round_:
                samples[name].append(wall)
    figures: dict[str, float] = {}
    for name, values in samples.items():
        figures[f"cli.{name}_ms"] = float(np.median(values))
        figures[f"cli.{name}_ms_p99"] = float(np.percentile(values, 99))
    for name, reference in (("validate", "libraries"), ("tree", "libraries"), ("validate", "check_libraries")):
        ratios = np.divide(samples[name], samples[reference])  # pair by pair: each round's ratio, then the median
        figures[f"cli.{name}_over_{reference}"] = float(np.median(ratios))
    return figures
