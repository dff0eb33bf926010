"""The CAN I/O thread keeps its cycle while the tree is busy in Python: it runs with the interpreter's switch interval
at most IO_SWITCH_INTERVAL, and gives the process's own back when it stops."""

from __future__ import annotations

import sys
import threading
import time

from earthcut.backends.can.clock import MonotonicClock
from earthcut.backends.can.io import IO_SWITCH_INTERVAL, IoThread


class CountingIo:
    """Stands in for CanIo: records when each cycle ran."""

    class settings:  # noqa: N801 - the attribute CanIo has
        period = 0.01

    def __init__(self) -> None:
        self.times: list[float] = []

    def cycle(self, now: float) -> None:
        self.times.append(time.perf_counter())


def busy_python(seconds: float) -> None:
    """What a checkpoint's pickling is to the I/O thread: pure Python that never blocks."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        sum(i * i for i in range(100))


def test_the_switch_interval_is_short_while_the_thread_runs_and_restored_after():
    before = sys.getswitchinterval()
    io = CountingIo()
    thread = IoThread(io, MonotonicClock(), lambda *args: None)
    thread.start()
    try:
        assert sys.getswitchinterval() == min(before, IO_SWITCH_INTERVAL)
        time.sleep(0.05)
        start = len(io.times)
        busy_python(0.3)
        during = len(io.times) - start
    finally:
        thread.stop()
    assert sys.getswitchinterval() == before
    assert not thread.thread.is_alive()
    # the cycle went on through 0.3 s of busy Python (about 30 cycles of 10 ms; only its going on is asserted,
    # not its timing: how late each cycle was is measured on the emulator runs, docs/can-protocol.md)
    assert during >= 3


def test_a_thread_that_never_started_leaves_the_interval_alone():
    before = sys.getswitchinterval()
    IoThread(CountingIo(), MonotonicClock(), lambda *args: None).stop()
    assert sys.getswitchinterval() == before and threading.active_count() >= 1
