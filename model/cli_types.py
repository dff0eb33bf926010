"""Numbers a command line takes, checked like mission fields: argparse types that say what was expected.

``--seed -1`` or ``--duration nan`` would otherwise reach numpy or the simulator and come
back as a traceback or a negative real-time factor; argparse turns these errors into
``earthcut run: error: argument --seed: must be at least 0, got -1`` and exit 2.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def whole(minimum: int) -> Callable[[str], int]:
    """A whole number of at least ``minimum`` (a seed, a port, a worker count)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value
    return parse


def finite(text: str) -> float:
    """A finite number (a machine time, a scale)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def within(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """A number in ``(low, high]`` (NaN is not)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not low < value <= high:  # also false for NaN
            raise argparse.ArgumentTypeError(f"must be in ({low:g}, {high:g}]{unit}, got {text}")
        return value
    return parse
