"""Clocks of the CAN backend: slow motion for an emulated machine, and the emulator's time mapped to the backend's."""

from __future__ import annotations

import time

import pytest

from earthcut.backends.can.clock import MonotonicClock
from earthcut.backends.can.sensor_stream import ClockOffset


def test_scaled_clock_runs_in_slow_motion():
    clock = MonotonicClock(scale=0.5)
    t0, w0 = clock.now(), time.monotonic()
    clock.wait_until(t0 + 0.05)  # 50 ms of machine time ...
    assert time.monotonic() - w0 >= 0.1 - 1e-3  # ... take 100 ms of wall time
    assert clock.wall(0.05) == pytest.approx(0.1)
    with pytest.raises(ValueError):
        MonotonicClock(scale=0.0)


def test_clock_offset_takes_the_fastest_arrival_and_follows_drift():
    local = [100.0]
    offset = ClockOffset(lambda: local[0])
    offset.seen(10.0)  # arrived with 0 latency: offset 90
    local[0] = 100.15
    offset.seen(10.1)  # 50 ms late: not the offset
    assert offset(10.1) == pytest.approx(100.1 + 0.005)  # only a tenth of the difference
    local[0] = 100.2
    offset.seen(10.2)  # back to no latency
    assert offset(12.0) == pytest.approx(102.0)
