"""The sweep's progress on a terminal: runs done of all, failed, running, elapsed and ETA (rich).

Quiet when stderr is not a terminal (a log file, CI): then nothing is shown until the summary line.
The ETA is this session's pace (runs done per wall second, however many run at once) applied to
the runs left; runs a ``--resume`` skipped count as done but not towards the pace.
"""

from __future__ import annotations

import sys
import time
from typing import Any


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


class SweepProgress:
    """``update(done, failed, running)`` as runs come in; ``note(line)`` prints above the bar."""

    def __init__(self, name: str, total: int, skipped: int = 0, live: bool | None = None):
        self.total, self.skipped = total, skipped
        self.live = sys.stderr.isatty() if live is None else live
        self.start = time.monotonic()
        self.progress: Any = None
        if not self.live:
            return
        from rich.console import Console  # noqa: PLC0415
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.progress = Progress(
            TextColumn(f"sweep {name}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[failed]} failed, {task.fields[running]} running"),
            TimeElapsedColumn(), TextColumn("ETA {task.fields[eta]}"),
            console=Console(stderr=True), transient=False)
        self.task = self.progress.add_task("runs", total=total, completed=skipped, failed=0, running=0, eta="-")
        self.progress.start()

    def eta(self, done: int) -> str:
        ran = done - self.skipped
        if ran <= 0:
            return "-"
        left = self.total - done
        return _clock((time.monotonic() - self.start) / ran * left)

    def update(self, done: int, failed: int, running: int) -> None:
        if self.progress is not None:
            self.progress.update(self.task, completed=done, failed=failed, running=running, eta=self.eta(done))

    def note(self, line: str) -> None:
        if self.progress is not None:
            self.progress.console.print(line, markup=False, highlight=False)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
            self.progress = None
